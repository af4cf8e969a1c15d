"""The rolling default's worst case, diagnosed: which conditions produce it and what it is made of
(docs/worst-case.md).

Run by hand; it writes docs/worst-case.md::

    python benchmarks/worst_case.py --out /work/runs-20

The runs are the check study of docs/informative.md (``benchmarks/informative.py``: the rolling default
``one-stage-gp.yaml``, 20 episodes on PyBullet, root seed 9091, which chose nothing), reused by fingerprint
or made; the diagnosis reads its default cell. For each episode's worst evaluation kick it measures:

* **miss penalty**: the kick was infeasible and scored the penalty (the distance to the goal mouth's
  farthest corner), not an error of where it went;
* **unreachable**: the least error the backend itself reaches for that condition, by a search of
  ``--search`` uniform kicks in the h box plus as many perturbations of the sent kick (5% of each range):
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

import argparse
import datetime as dt
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from informative import held_study  # noqa: E402  (the study whose runs are diagnosed)
from report_common import ROOT, render, stderr_log  # noqa: E402

SEARCH = 256
PERTURB = 0.05


def diagnose_episode(reg, task, backend, records, evaluation: dict, rng: np.random.Generator, search: int) -> dict:
    """The worst kick of one evaluated episode, taken apart (see the module docstring)."""
    from kickctl.learning.episode import TrainedModel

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


def main() -> None:
    from kickctl.backends import make_backend
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run
    from kickctl.study import run_study
    from kickctl.tasks import task_of

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "runs")
    ap.add_argument("--search", type=int, default=SEARCH)
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "worst-case.md")
    a = ap.parse_args()
    log = stderr_log()
    study = held_study(("informative", 32))
    res = run_study(study, a.out, f"informative-check-{study.seed}", jobs=a.jobs, log=log)
    log(f"runs: {res.how} {res.path}")
    run = Run.open(res.path / study.sweep_cells()[0].name)
    reg = load_regimen(run.regimen_yaml)
    task = task_of(reg)
    backend = make_backend("pybullet", task)
    rows = []
    try:
        for ep in range(run.episodes()):
            evaluation = json.loads((run.path / "episodes" / f"{ep:03d}" / "evaluation.json").read_text())
            d = diagnose_episode(reg, task, backend, run.trials(ep), evaluation,
                                 np.random.default_rng([20262, ep]), a.search)
            d["shares"] = shares(d)
            rows.append(d)
            log(f"episode {ep}: worst {d['error']:.3f} m, floor {d['floor']}, model error {d['model_error']}")
    finally:
        backend.close()
    total = {k: float(sum(r["shares"][k] for r in rows)) for k in ("penalty", "unreachable", "model", "predicted")}
    whole = sum(total.values())
    table = []
    for r in sorted(rows, key=lambda r: -r["error"]):
        f = (lambda v: "-" if v is None else f"{v:.3f}")
        table.append(f"| {r['episode']} | {r['error']:.3f} | {r['x0'][0]:.2f} | {r['x0'][1]:+.2f} | "
                     f"{r['target'][0]:+.2f}, {r['target'][1]:.2f} | {'yes' if r['feasible'] else 'no'} | "
                     f"{f(r['floor'])} | {f(r['model_error'])} | {f(r['predicted_miss'])} | {r['gap']:.3f} "
                     f"({r['gap_rank']:.0%}) |")
    far = sum(r["gap_rank"] >= 0.9 for r in rows)
    now = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = f"python benchmarks/worst_case.py --jobs {a.jobs} --out {a.out} --search {a.search}"
    a.doc.write_text(render("worst-case.md.j2", cmd=cmd, now=now, run=run.path, seed=study.seed,
                            episodes=len(rows), search=a.search, rows=table,
                            shares={k: f"{v / whole:.0%}" for k, v in total.items()},
                            mean_worst=f"{np.mean([r['error'] for r in rows]):.3g}",
                            far=far, infeasible=sum(not r["feasible"] for r in rows)))
    print(f"wrote {a.doc}")


if __name__ == "__main__":
    main()
