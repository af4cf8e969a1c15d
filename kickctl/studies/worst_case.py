"""The rolling default's worst case, diagnosed before and after its fix: which conditions produce it and
what it is made of (docs/worst-case.md).

It writes docs/worst-case.md::

    kickctl study run worst-case --jobs 2 --out /work/runs-23 --doc docs/worst-case.md

The fix tried is a larger weight of the posterior variance in the GP forward model's solve. It is chosen on
root seed 8081 (10 episodes a weight, by the mean worst case) and checked on root seed 9191 (20 episodes,
which chose nothing): the check study runs the weight the rolling default had before (1.0) and the chosen one
on the same seeds. Both studies are reused by fingerprint, or made. The diagnosis reads both cells of the
check study, so that the same conditions are taken apart before and after. For each episode's worst
evaluation kick it measures:

* **miss penalty**: the kick was infeasible and scored the penalty (the distance to the goal mouth's
  farthest corner), not an error of where it went;
* **unreachable**: the least error the backend itself reaches for that condition, by a search of
  ``search`` uniform kicks in the h box plus as many perturbations of the sent kick (5% of each range):
  the part of the error no learner could remove (an upper bound of the true floor: the search can miss);
* **model error**: ``||f(x0, h) - xf||``, the rebuilt model's predicted outcome of the kick it sent against
  the outcome: the model was wrong about that kick;
* **predicted miss**: ``||f(x0, h) - target||``: the model knew it would miss (it predicts it cannot do better
  in the box), which is the unreachable part as the model sees it;
* **coverage**: the normalised distance from the condition (x0, target) to the nearest stored experience,
  against the same distance for all 50 evaluation conditions of the episode.

Shares of the worst-case error: a miss penalty is all penalty; otherwise the reachable floor is the
unreachable share, and the rest is split between the model's error and its predicted miss in proportion
(the triangle inequality ``||xf - t|| <= ||f - t|| + ||xf - f||`` bounds the error by their sum).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kickctl.studies import TEMPLATES
from kickctl.studies.informative import comparison, least_worst, rows as study_rows   # the same tables and tests
from kickctl.study.common import command, regimen, render, stamp, stderr_log, summary_line, write_doc

NAME = "worst-case"
DOC = "worst-case.md"
SEARCH = 256
PERTURB = 0.05
#: The fix tried: a larger weight of the posterior variance in the solve (kicks kept where the model is sure),
#: against the model-error share. Chosen on root seed 8081 (the tuning seed of docs/informative.md), 10 episodes a
#: cell, by the mean worst case; checked on 9191, 20 episodes, which chose nothing and is used by no other report.
WEIGHTS = ("1.0", "3.0", "10.0")
FIX_TUNE_SEED, FIX_CHECK_SEED = 8081, 9191
REGIMEN = regimen("one-stage-gp.yaml")
KEY = "learner.variance_weight"


#: the shares of a worst-case error, in the order the report names them
SHARES = ("penalty", "unreachable", "model", "predicted")
SHARE_NAMES = {"penalty": "the miss penalty of infeasible kicks", "unreachable": "the reachable floor",
               "model": "the model's error about the kick it sent", "predicted": "its predicted miss"}


def fix_studies(chosen: str | None = None):
    """The fix's choice study, and (given the chosen weight) its check study: the weight the rolling default had
    before the fix (1.0) against it."""
    from kickctl.study import Cell, Study

    tune = Study(cells=tuple(Cell(REGIMEN, ((KEY, w),)) for w in WEIGHTS), seed=FIX_TUNE_SEED, episodes=10)
    if chosen is None:
        return tune
    return tune, Study(cells=(Cell(REGIMEN, ((KEY, "1.0"),)), Cell(REGIMEN, ((KEY, chosen),))), seed=FIX_CHECK_SEED,
                       episodes=20)


def diagnose_episode(reg, task, backend, records, evaluation: dict, rng: np.random.Generator, search: int) -> dict:
    """The worst kick of one evaluated episode, taken apart (see the module docstring)."""
    from kickctl.learning.model import TrainedModel

    conds = evaluation["conditions"]
    worst = max(conds, key=lambda c: c["error"])
    model = TrainedModel.from_records(reg, task, backend.h_space, records)
    plan, mem, learner = model.plans[0], model.stack.memories[0], model.stack.learners[0]
    x0, target = np.asarray(worst["x0"], float), np.asarray(worst["target"], float)
    xf_target = np.asarray([np.nan if v is None else v for v in worst["xf_target"]], float)
    gaps = [float(mem.nearest(plan.input_of(np.asarray(c["x0"], float),
                                            np.asarray([np.nan if v is None else v for v in c["xf_target"]], float)),
                              1)[0][0]) for c in conds]
    gap = float(mem.nearest(plan.input_of(x0, xf_target), 1)[0][0])
    out = {"episode": evaluation["episode"], "error": float(worst["error"]), "feasible": bool(worst["feasible"]),
           "x0": x0.tolist(), "target": target.tolist(), "gap": gap,
           "gap_rank": float(np.mean(np.asarray(gaps) <= gap)), "gap_median": float(np.median(gaps))}
    if not worst["feasible"]:
        out.update(penalty=out["error"], floor=None, model_error=None, predicted_miss=None)
        return out
    h = np.asarray(worst["h"], float)
    learner._fit_if_grown(mem)
    n, idx = learner.n_x0, model.stack.h_idx[0]
    x0_u = plan.input_of(x0, xf_target)[:n] / mem.scale[:n]
    predicted, _ = learner.model.predict(x0_u, (h[idx] - learner.offset) / learner.span)
    crossing = np.asarray(worst["crossing"], float)
    low, high = np.asarray(backend.h_space.low, float), np.asarray(backend.h_space.high, float)
    cands = np.concatenate([rng.uniform(low, high, size=(search, len(low))),
                            np.clip(h + rng.normal(size=(search, len(low))) * PERTURB * (high - low), low, high)])
    best = out["error"]
    for c in cands:
        o = backend.trial(x0, c, np.random.default_rng(0))
        if o.feasible and np.all(np.isfinite(o.xf[plan.xf_idx])):
            best = min(best, plan.error(o.xf, xf_target))
    out.update(penalty=0.0, floor=float(best), model_error=float(np.linalg.norm(predicted - crossing)),
               predicted_miss=float(np.linalg.norm(predicted - target)))
    return out


def shares(d: dict) -> dict:
    """The worst-case error of one episode split into penalty, unreachable, model error and predicted miss."""
    e = d["error"]
    if not d["feasible"]:
        return {"penalty": e, "unreachable": 0.0, "model": 0.0, "predicted": 0.0}
    floor = min(d["floor"], e)
    rest = e - floor
    m, p = d["model_error"], d["predicted_miss"]
    w = m / (m + p) if m + p > 0 else 1.0
    return {"penalty": 0.0, "unreachable": floor, "model": rest * w, "predicted": rest * (1 - w)}


def diagnose_run(run, search: int, log) -> list[dict]:
    """Every episode of a run: its worst evaluation kick taken apart (:func:`diagnose_episode`), with its shares."""
    from kickctl.backends import make_backend
    from kickctl.regimen import load_regimen
    from kickctl.tasks import task_of

    reg = load_regimen(run.regimen_yaml)
    task = task_of(reg)
    backend = make_backend("pybullet", task)
    rows = []
    try:
        for ep in range(run.episodes()):
            d = diagnose_episode(reg, task, backend, run.trials(ep), run.evaluation(ep),
                                 np.random.default_rng([20262, ep]), search)
            d["shares"] = shares(d)
            rows.append(d)
            log(f"{run.path.name} episode {ep}: worst {d['error']:.3f} m, floor {d['floor']}, "
                f"model error {d['model_error']}")
    finally:
        backend.close()
    return rows


def summarise(rows: list[dict]) -> dict:
    """The template's view of one diagnosed run: the worst kicks' table (largest first), the shares of the
    summed worst-case error, the largest share, how many worst conditions lie in the farthest tenth from the
    stored experiences, and how many worst kicks were infeasible."""
    total = {k: float(sum(r["shares"][k] for r in rows)) for k in SHARES}
    whole = sum(total.values())
    table = []
    for r in sorted(rows, key=lambda r: -r["error"]):
        f = (lambda v: "-" if v is None else f"{v:.3f}")
        table.append(f"| {r['episode']} | {r['error']:.3f} | {r['x0'][0]:.2f} | {r['x0'][1]:+.2f} | "
                     f"{r['target'][0]:+.2f}, {r['target'][1]:.2f} | {'yes' if r['feasible'] else 'no'} | "
                     f"{f(r['floor'])} | {f(r['model_error'])} | {f(r['predicted_miss'])} | {r['gap']:.3f} "
                     f"({r['gap_rank']:.0%}) |")
    largest = max(SHARES, key=lambda k: total[k])
    return {"rows": table, "shares": {k: f"{v / whole:.0%}" for k, v in total.items()},
            "metres": {k: f"{v / len(rows):.3g}" for k, v in total.items()},
            "largest": SHARE_NAMES[largest], "largest_key": largest, "episodes": len(rows),
            "mean_worst": f"{whole / len(rows):.3g}", "far": sum(r["gap_rank"] >= 0.9 for r in rows),
            "infeasible": sum(not r["feasible"] for r in rows)}


def default_weight() -> str:
    """The rolling default's variance weight as shipped (``regimens/one-stage-gp.yaml``)."""
    from kickctl.regimen import load_regimen

    return f"{load_regimen(REGIMEN).learner.variance_weight:.1f}"


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, search: int = SEARCH) -> Path:
    """Run or reuse the choosing and the checking studies under ``out``, diagnose the check's worst cases
    (``search`` uniform kicks a condition) and write the report (default ``out/worst-case.md``)."""
    from kickctl.runs import Run
    from kickctl.study import run_study

    log = log or stderr_log()
    tune = fix_studies()
    t_res = run_study(tune, out, f"vw-tune-{FIX_TUNE_SEED}", jobs=jobs, log=log)
    tune_rows, tune_tables = study_rows(tune, t_res.table(), (KEY,))
    chosen = dict(tune.cells[least_worst(tune_tables)].overrides)[KEY]
    _, check = fix_studies(chosen)
    c_res = run_study(check, out, f"vw-check-{FIX_CHECK_SEED}", jobs=jobs, log=log)
    check_rows, check_tables = study_rows(check, c_res.table(), (KEY,))
    before, after = (Run.open(c_res.path / c.name) for c in check.sweep_cells())
    diag = {"before": summarise(diagnose_run(before, search, log)),
            "after": summarise(diagnose_run(after, search, log))}
    text, status = comparison(check_tables, name="chosen weight", base="old weight")
    fix = text + {
        "better": "A larger variance weight lowers the worst case on a seed that chose nothing, for the trials shown.",
        "lower": "It points the same way on the seed that chose nothing, but the worst case's difference is not "
                 "significant at 20 episodes a cell.",
        "not": "The fix does not hold up on a seed that chose nothing."}[status]
    cmd = command(NAME, jobs=jobs, out=out, search=search if search != SEARCH else None)
    text = render(TEMPLATES / "worst-case.md.j2", cmd=cmd, now=stamp([t_res, c_res]), search=search, diag=diag,
                  before_path=before.path, after_path=after.path, shipped=default_weight(),
                  fix={"tune_seed": FIX_TUNE_SEED, "check_seed": FIX_CHECK_SEED, "tune_path": t_res.path,
                       "check_path": c_res.path, "tune_rows": tune_rows, "check_rows": check_rows,
                       "chosen": chosen, "verdict": fix})
    return write_doc(text, doc, out, DOC)
