"""Transfer with ``--init-from``: from simulation to the (emulated) cell, and from a moved goal (docs/transfer.md).

It writes docs/transfer.md from the runs it makes (a finished study or run is reused, a stopped one
resumed, both only when the fingerprint of the resolved regimen matches: :mod:`kickctl.study`)::

    kickctl study run transfer --jobs 2 --out /work/runs-22 --doc docs/transfer.md

Two transfers, each learned with the task's default learner (the Gaussian-process forward model, whose
first stage takes the carried trials as experiences of another world) and with LWR (whose first stage
aims the carried model), and each against learning from scratch in the new world:

* **simulation -> cell** (stand task, tracker noise): the source runs on the PyBullet backend; the new
  world is the hardware backend driving an emulated cell (``kickctl bridge --emulate``: the PyBullet
  stand scene behind the bridge protocol, seen by the emulated motion tracker and its flight fit,
  within the cell's acceleration and jerk limits), started by this study on loopback;
* **9 m -> 11 m** (rolling task, one stage): the goal moved 2 m back.

Every episode ``i`` of an initialised run starts from episode ``i`` of its source run (same root seed).
Root seed 2031 chose nothing: the transfer's design (the source input, :data:`kickctl.learning.gp.SOURCE_FLAG`,
and the refit schedule) was fixed before any of these runs, and this seed is used by no other report.
The prose is ``templates/transfer.md.j2``.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from kickctl.comparison import rank_test
from kickctl.format import fmt_mean, fmt_p
from kickctl.studies import TEMPLATES
from kickctl.study import Cell, ResultTable, Study, run_initialised, run_study
from kickctl.study.common import command, regimen, render, stamp, stderr_log, summary_line, write_doc

NAME = "transfer"
DOC = "transfer.md"
SEED = 2031
EPISODES = 20
#: the loopback port of the emulated cell this script serves
PORT = 47391
BRIDGE = f"backend_options.bridge=tcp://127.0.0.1:{PORT}"
#: (key, title, unit, metres -> unit, target's trials ratio, learners: (run name, label, regimen of the
#:  source and of the new world, the new world's overrides, the initialised run's regimen))
TRANSFERS = (
    ("sim-to-cell", "Simulation to the cell (stand task, tracker noise)", "cm", 100.0, 0.5, (
        ("gp", "GP forward (default)", "stand-kick-noisy-gp.yaml", (("backend", "hardware"),), None),
        ("gp-sure", "GP forward, `stop: predicted-error`", "stand-kick-noisy-gp-sure.yaml",
         (("backend", "hardware"),), None),
        ("lwr", "LWR", "stand-kick-noisy-improved.yaml", (("backend", "hardware"),), None))),
    ("moved-goal", "9 m to 11 m (rolling task, one stage)", "m", 1.0, 0.5, (
        ("gp", "GP forward (default)", "one-stage-gp.yaml", (("goal.distance", "11"),), None),
        ("gp-sure", "GP forward, `stop: predicted-error`", "one-stage-gp-sure.yaml", (("goal.distance", "11"),),
         None),
        ("lwr", "LWR", "one-stage-improved.yaml", (("goal.distance", "11"),), "one-stage-relearn.yaml"))),
)


def run_transfer(key: str, learners, out: Path, seed: int, episodes: int, jobs: int, log
                 ) -> tuple[dict[str, dict], list[Path]]:
    """The three runs of each learner: the source, the new world from scratch, the new world initialised.
    Returns, per learner label, the three run paths; and the folders made or reused (sweeps and runs)."""
    hardware = key == "sim-to-cell"
    sources = Study(tuple(Cell(regimen(reg), (), f"{slug}-source") for slug, _, reg, _, _ in learners), seed=seed,
                    episodes=episodes)
    src = run_study(sources, out, f"{key}-source-{seed}", jobs=jobs, log=log)
    log(f"{key} sources: {src.how} {src.path}")
    scratch = Study(tuple(Cell(regimen(reg), () if hardware else ov, f"{slug}-scratch") for slug, _, reg, ov, _ in learners),
                    seed=seed, episodes=episodes, backend="hardware" if hardware else None,
                    sets=(BRIDGE,) if hardware else ())
    new = run_study(scratch, out, f"{key}-scratch-{seed}", jobs=1 if hardware else jobs, log=log)
    log(f"{key} from scratch: {new.how} {new.path}")
    paths = {}
    for slug, lab, reg, ov, init_reg in learners:
        name = f"{slug}-init"
        extra = ((("backend_options.bridge", f"tcp://127.0.0.1:{PORT}"),) if hardware else ())
        run = run_initialised(out / f"{key}-init-{seed}", name, Cell(regimen(init_reg or reg), ov + extra, name),
                              source=src.path / f"{slug}-source", seed=seed, episodes=episodes, jobs=jobs,
                              log=log)
        log(f"{key} {lab} initialised: {run.path}")
        paths[lab] = {"source": src.path / f"{slug}-source", "scratch": new.path / f"{slug}-scratch",
                      "init": run.path, "init_regimen": init_reg or reg, "slug": slug}
    return paths, [src.path, new.path] + [p["init"] for p in paths.values()]


#: the own trials after which :func:`correlations` also reads the model (early in an episode)
EARLY = 10


def correlations(run_path: Path) -> list[dict]:
    """Per episode of an initialised run whose first stage is a GP: how alike its model finds the two
    worlds after its first :data:`EARLY` trials and at the end, per output (the correlation
    ``exp(-SOURCE_FLAG^2 / (2 l^2))`` of its source input's fitted length scale ``l``), with the
    episode's trials."""
    import math

    import numpy as np

    from kickctl.backends import make_backend
    from kickctl.evaluation import carried_of, rebuild_model
    from kickctl.learning.gp import SOURCE_FLAG
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run
    from kickctl.tasks import task_of

    run = Run.open(run_path)
    reg = load_regimen(run.regimen_yaml)
    task = task_of(reg)
    out = []
    with make_backend("pybullet", task) as be:  # the h space the runs' carried trials share
        for i in range(run.episodes()):
            records = run.trials(i)
            prior = carried_of(run, i).prior(reg, be.h_space)
            row = {"episode": i, "trials": len(records)}
            for key, t in (("early", min(EARLY, len(records))), ("rho", len(records))):
                model = rebuild_model(reg, task, be.h_space, records, trials=t, prior=prior)
                plan = model.plans[0]
                learner = model.stack.learners[0]
                learner._fit_if_grown(model.stack.memories[0])
                lengths = [float(np.atleast_1d(k.k1.k2.length_scale)[plan.n_x0]) for k in learner.model.kernels]
                row[key] = {task.xf_names[j]: math.exp(-SOURCE_FLAG**2 / (2 * ell**2))
                            for j, ell in zip(plan.xf_idx, lengths)}
            out.append(row)
    return out


def _longest(run_path: Path) -> dict:
    """The run's longest episode: its trials, and how many of its goals took the stage's whole goal budget."""
    import collections

    from kickctl.regimen import load_regimen
    from kickctl.runs import Run

    run = Run.open(run_path)
    budget = load_regimen(run.regimen_yaml).stages[0].goal_budget
    logs = [run.trials(j) for j in range(run.episodes())]
    i = max(range(len(logs)), key=lambda j: len(logs[j]))
    per_goal = collections.Counter((r.stage, r.goal) for r in logs[i])
    return {"episode": i, "trials": len(logs[i]), "goal_budget": budget,
            "at_budget": sum(n >= budget for n in per_goal.values()), "goals": len(per_goal)}


def _prowess(run_path: Path) -> int | None:
    """The first stage's prowess in the run's regimen (None when it stops by another rule)."""
    from kickctl.regimen import load_regimen

    stage = load_regimen(Path(run_path) / "regimen.yaml").stages[0]
    return stage.prowess if stage.stop.kind == "prowess" else None


def _correlation_lines(rows: list[dict]) -> dict:
    """What the template says of :func:`correlations`: per output the median correlation at the end, and the
    episodes where some output's was below 0.5 after the first :data:`EARLY` trials (the worlds found apart
    early) against the others."""
    names = list(rows[0]["rho"])
    apart = [r for r in rows if min(r["early"].values()) < 0.5]
    alike = [r for r in rows if r not in apart]
    mean = lambda rs: f"{sum(r['trials'] for r in rs) / len(rs):.4g}" if rs else "-"  # noqa: E731
    longest = sorted(rows, key=lambda r: -r["trials"])[:3]
    return {"median": ", ".join(f"{n} {statistics.median(r['rho'][n] for r in rows):.3f}" for n in names),
            "early_median": ", ".join(f"{n} {statistics.median(r['early'][n] for r in rows):.3f}" for n in names),
            "apart": len(apart), "n": len(rows), "early": EARLY, "apart_outputs": ", ".join(
                f"{n} in {sum(r['early'][n] < 0.5 for r in rows)}" for n in names),
            "apart_median": f"{statistics.median(r['trials'] for r in apart):.4g}" if apart else "-",
            "alike_median": f"{statistics.median(r['trials'] for r in alike):.4g}" if alike else "-",
            "unexplained": "; ".join(f"episode {r['episode']} ({r['trials']} trials): least correlation "
                                     f"{min(r['early'].values()):.2f} after {EARLY} trials, {min(r['rho'].values()):.2f} "
                                     "at the end" for r in longest if r not in apart) or "none",
            "apart_trials": mean(apart), "alike_trials": mean(alike),
            "per_episode": "; ".join(
                f"{r['episode']}: " + ", ".join(f"{n} {r['early'][n]:.2f} -> {r['rho'][n]:.2f}" for n in names)
                + f" ({r['trials']} trials)" for r in rows)}


def section(key: str, title: str, unit: str, scale: float, target: float, paths: dict[str, dict]) -> dict:
    """One transfer's numbers for the template: a row per learner and world, paired per-seed trial ratios."""
    rows, learners = [], []
    for lab, p in paths.items():
        tabs = {w: ResultTable.from_runs([p[w]]) for w in ("source", "scratch", "init")}
        for w, what in (("source", "source world"), ("scratch", "new world, from scratch"),
                        ("init", "new world, `--init-from` the source")):
            t = tabs[w]
            rows.append(f"| {lab} | {what} | {sum(bool(v) for v in t.column('converged'))}/{len(t)} | "
                        f"{fmt_mean(t.describe('trials_total'), 3, se_digits=2, median=True)} | "
                        f"{fmt_mean(t.describe('mean_error'), 3, se_digits=2, median=True, scale=scale)} | "
                        f"{fmt_mean(t.describe('worst_error'), 3, se_digits=2, median=True, scale=scale)} |")
        a, b = tabs["scratch"], tabs["init"]
        ta, tb = a.values("trials_total"), b.values("trials_total")
        ratio = sum(tb) / sum(ta)
        per_seed = [f"{x}/{y}" for x, y in zip(tb, ta)]
        first8 = list(zip(tb[:8], ta[:8]))
        k = len(first8)
        p_error = rank_test(a.values("mean_error"), b.values("mean_error"))["p"]
        learners.append({
            "label": lab, "init_regimen": p["init_regimen"], "slug": p["slug"],
            "trials": {w: f"{tabs[w].describe('trials_total')['mean']:.3g}" for w in tabs},
            "error": {w: f"{tabs[w].describe('mean_error')['mean'] * scale:.3g}" for w in tabs},
            "worst": {w: f"{tabs[w].describe('worst_error')['mean'] * scale:.3g}" for w in tabs},
            "max_init": max(tb), "max_scratch": max(ta),
            "ratio": f"{ratio:.2f}", "met": ratio <= target,
            "no_more": sum(x <= y for x, y in zip(tb, ta)), "n": len(ta),
            "no_more8": sum(x <= y for x, y in first8), "k": k, "ratio8": f"{sum(x for x, _ in first8) / sum(y for _, y in first8):.2f}",
            "per_seed": ", ".join(per_seed),
            "p_trials": fmt_p(rank_test(ta, tb)),
            "p_error": fmt_p({"p": p_error}),
            "p_worst": fmt_p(rank_test(a.values("worst_error"), b.values("worst_error"))),
            "error_ratio": f"{b.describe('mean_error')['mean'] / a.describe('mean_error')['mean']:.2f}",
            "paths": {w: str(p[w]) for w in ("source", "scratch", "init")},
            "median_trials": {w: f"{statistics.median(tabs[w].values('trials_total')):.3g}" for w in tabs},
            "prowess": (prowess := _prowess(p["init"])), "at_floor": sum(x == prowess for x in tb),
            "longest": _longest(p["init"]),
            # "at the same accuracy": the initialised runs' mean error no larger, or no difference a rank test shows
            "no_worse": (b.describe("mean_error")["mean"] <= a.describe("mean_error")["mean"]
                         or (p_error or 1.0) > 0.05),
        })
        if p["slug"].startswith("gp"):
            learners[-1]["correlations"] = _correlation_lines(correlations(p["init"]))
    return {"key": key, "title": title, "unit": unit, "rows": rows, "learners": learners, "target": target,
            "by": {l["slug"]: l for l in learners}}


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, seed: int = SEED,
        episodes: int = EPISODES) -> Path:
    """Serve the emulated cell on loopback, run or reuse both transfers under ``out`` and write the report
    (default ``out/transfer.md``). A run or sweep made for other cells: FingerprintMismatch, nothing touched."""
    from kickctl.backends.hardware.emulator import NOISY_TRACKER, EmulatedCell, PyBulletWorld

    log = log or stderr_log()
    out = Path(out)
    sections, made = [], []
    with EmulatedCell(PyBulletWorld, port=PORT, tracker=NOISY_TRACKER, seed=0):
        for key, title, unit, scale, target, learners in TRANSFERS:
            paths, folders = run_transfer(key, learners, out, seed, episodes, jobs, log)
            made += folders
            sections.append(section(key, title, unit, scale, target, paths))
    cmd = command(NAME, jobs=jobs, out=out, seed=seed if seed != SEED else None,
                  episodes=episodes if episodes != EPISODES else None)
    return write_doc(render(TEMPLATES / "transfer.md.j2", cmd=cmd, now=stamp(made), seed=seed, episodes=episodes,
                            sections=sections, by={s["key"]: s for s in sections}), doc, out, DOC)
