"""The dimension study: one stage against stages on the 4-, 5- and 6-D rolling tasks, re-learning
after the goal moves, and moved goals. One command, one report (docs/dimension.md).

Every cell is a run of one sweep (:mod:`kickctl.sweep`: the same root seed and episode count for
every cell), trained and then evaluated with its memory frozen; the re-learning run is made with
``--init-from`` (:func:`kickctl.training.prepare_init`) on the 9 m one-stage cell's episodes once
that cell has finished. Statistics come from :mod:`kickctl.compare` (mean ± standard error with n,
median, Mann-Whitney U), figures from :mod:`kickctl.plots`.

Usage::

    python benchmarks/dimension.py --jobs 2                      # the report: 20 episodes a cell
    python benchmarks/dimension.py --episodes 2 --out /tmp/dim --report /tmp/dimension.md   # smoke run

The run directories stay in ``--out`` (default ``runs/dimension-<UTC time>``): inspect them with
``kickctl compare-runs OUT/dimension``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
R = "regimens/"

#: what the study's run records beside the sweep (wall times), so that --from can write the report again
STUDY_JSON = "study.json"
#: seed the regimens were tuned on (docs/dimension.md says what); the report uses another
TUNING_SEED = 1000
REPORT_SEED = 2026


@dataclass(frozen=True)
class Row:
    """One cell of the study: a regimen, grid values, what it stands for."""

    key: str
    regimen: str
    grid: tuple[tuple[str, str], ...] = ()
    family: str = ""          # "one stage" | "staged" | "moved goal" (rows of the dimension table: a family)
    dim: int | None = None
    note: str = ""


ROWS = (
    Row("4d-one", R + "one-stage-improved.yaml", family="shipped", dim=4,
        note="one-stage-improved as shipped (60 trials per goal); also the 9 m run the re-learning starts from"),
    Row("4d-one-gb25", R + "one-stage-improved.yaml", (("stages.0.goal_budget", "25"), ("stages.0.stage_budget", "2000")),
        "one stage", 4, "one-stage-improved with the 5-D and 6-D one-stage regimens' budgets (25 trials per goal, "
                        "2000 per stage)"),
    Row("5d-one", R + "rolling-5d.yaml", (), "one stage", 5, "rolling-5d.yaml"),
    Row("6d-one", R + "rolling-6d.yaml", (), "one stage", 6, "rolling-6d.yaml"),
    Row("4d-staged", R + "paper-4stage-improved.yaml", (), "staged", 4, "paper-4stage-improved.yaml: 4 stages"),
    Row("5d-staged", R + "rolling-5d-staged.yaml", (), "staged", 5, "rolling-5d-staged.yaml: 5 stages"),
    Row("6d-staged", R + "rolling-6d-staged.yaml", (), "staged", 6, "rolling-6d-staged.yaml: 6 stages"),
    Row("stand-3m", R + "stand-kick.yaml", (), "moved goal", note="stand-kick.yaml, its goal at 3 m"),
    Row("stand-3.6m", R + "stand-kick.yaml", (("goal.distance", "3.6"),), "moved goal",
        note="stand-kick.yaml --set goal.distance=3.6"),
    Row("rolling-11m", R + "one-stage-improved.yaml", (("goal.distance", "11"),), "moved goal",
        note="one-stage-improved.yaml --set goal.distance=11, from scratch"),
)
#: the re-learning run: its name, regimen and overrides, the row it is compared with (the same goal
#: from scratch) and the row whose runs it starts from
RELEARN = ("rolling-11m-init", R + "one-stage-relearn.yaml", (("goal.distance", "11"),), "rolling-11m", "4d-one")

#: the cells whose learning curves (anytime evaluation) the report draws, and where: the 6-D pair the
#: target is about (each point one evaluation of the model after t trials; a t past an episode's last
#: trial is its final model, evaluated once)
CURVE_CELLS = ("6d-one", "6d-staged")
CURVE_AT = (25, 50, 100, 200, 400, 800, 1200, 1600, 2000)

TARGETS = {"5d_trials_ratio": 2.0, "5d_error": 0.20, "relearn_ratio": 0.5, "stand_moved": 0.06,
           "rolling_moved": 0.30}


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------

def run_study(out: Path, episodes: int, seed: int, jobs: int, log) -> dict:
    """Train and evaluate every row (one sweep), then the re-learning run; returns what was run."""
    from kickctl import sweep as sw
    from kickctl import training
    from kickctl.executors import InProcess, make_executor
    from kickctl.regimen import check_against_backend, resolve_regimen

    cells = [sw.Cell(row.key, str(ROOT / row.regimen), row.grid) for row in ROWS]
    resolved = sw.resolve_cells(cells, [], seed, None)
    built = sw.backends_for(resolved)
    ex = make_executor("local", jobs=jobs)
    existing = out / "dimension"
    resumed = (existing / sw.SWEEP_JSON).exists()
    t0 = time.perf_counter()
    try:
        sw.check_cells(cells, resolved, built)
        if resumed:  # a stopped study continues: its finished cells are kept, the rest resumed
            sweep = sw.open_sweep(existing)
            if (sweep.record["seed"], sweep.record["episodes"]) != (seed, episodes) or \
                    [c["name"] for c in sweep.record["cells"]] != [c.name for c in cells]:
                raise SystemExit(f"{existing} is another study (seed, episodes or rows differ); "
                                 "give another --out")
            runs = sw.resume_sweep(sweep) if sweep.status() != "completed" else []
        else:
            sweep, runs = sw.create_sweep(out, "dimension", cells, resolved, sets=[], seed=seed, episodes=episodes,
                                          backend=None, grid=[], executor="local", jobs=jobs, backends=built)
        if isinstance(ex, InProcess):
            ex = InProcess(built)
        with ex:
            result = sw.run_sweep(sweep, runs, executor=ex, evaluate=True, log=log)
            sweep_time = time.perf_counter() - t0
            # re-learning at 11 m on the 9 m runs, the same seed and episodes as the 11 m run from scratch
            name, regimen, grid, _, source = RELEARN
            overrides = [f"{k}={v}" for k, v in grid] + [f"seed={seed}"]
            res = resolve_regimen(ROOT / regimen, overrides)
            spec = training.BackendSpec.of(res.regimen)
            be = built.get(spec) or training.build_backend(spec)
            check_against_backend(res, be)
            t1 = time.perf_counter()
            if (sweep.path / name / "run.json").exists():
                prep = training.prepare_resume(sweep.path / name)
                run = prep.run
                if not prep.completed:
                    training.take_over(prep)
                    training.train_run(run, prep.resolved.regimen, executor=ex, backend=spec)
            else:
                init = training.prepare_init(sweep.path / source, res, be, episodes=episodes)
                run = training.create_run(res, out=sweep.path, name=name, episodes=episodes, regimen_file=regimen,
                                          overrides=overrides, backend_description=be.describe(), jobs=jobs,
                                          init=init)
                training.train_run(run, res.regimen, executor=ex, backend=spec)
            training.evaluate_jobs(ex, training.evaluation_jobs(run, res.regimen), log=log)
            init_time = time.perf_counter() - t1
    finally:
        for b in built.values():
            b.close()
    info = {"sweep": str(sweep.path), "status": result.status, "sweep_time": sweep_time, "init_time": init_time,
            "resumed": resumed}
    (sweep.path / STUDY_JSON).write_text(json.dumps(info, indent=2) + "\n")
    return info


def run_curves(sweep_dir: Path, jobs: int, log) -> None:
    """Write the learning curves (``curve.json`` at CURVE_AT) of CURVE_CELLS' episodes that lack them."""
    from kickctl.executors import make_executor
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run
    from kickctl.training import evaluate_jobs, evaluation_jobs

    todo = []
    for key in CURVE_CELLS:
        run = Run.open(sweep_dir / key)
        missing = run.lacking_curve(CURVE_AT)
        if missing:
            todo += evaluation_jobs(run, load_regimen(run.regimen_yaml), episodes=missing, at=CURVE_AT)
    if todo:
        with make_executor("local", jobs=jobs) as ex:
            evaluate_jobs(ex, todo, log=log)


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------

def _ms(d: dict, digits: int = 3) -> str:
    """mean ± s.e. (n) of a :func:`kickctl.compare.describe` result."""
    if not d or not d["n"]:
        return "-"
    se = f" ± {d['se']:.{digits}g}" if d["se"] is not None else ""
    return f"{d['mean']:.{digits}g}{se} (n={d['n']})"


def _p(test: dict) -> str:
    return "-" if test["p"] is None else f"{test['p']:.2g}"


def _values(stats: dict, metric: str) -> list:
    return [r[metric] for r in stats["per_episode"]]


def gather(sweep_dir: Path) -> dict:
    """Per-run statistics of every cell and the re-learning run."""
    from kickctl.compare import run_stats
    from kickctl.runs import Run

    keys = [row.key for row in ROWS] + [RELEARN[0]]
    return {k: run_stats(Run.open(sweep_dir / k)) for k in keys}


def mass_effect(masses=(0.35, 0.50)) -> float:
    """How far apart (m) balls of these masses, kicked alike, cross the 9 m goal: the largest
    distance over three incoming balls, the nominal kick (the scene's ball re-weighed)."""
    import dataclasses

    import numpy as np
    import pybullet as p

    from kickctl.backends.pybullet import PyBulletBackend
    from kickctl.tasks import ROLLING

    with PyBulletBackend(ROLLING) as b:
        h = np.array(b.h_space.nominal)
        crossings = []
        for mass in masses:
            b.ball = dataclasses.replace(b.ball, mass=mass)
            p.changeDynamics(b.scene.ball, -1, mass=mass, localInertiaDiagonal=[b.ball.inertia] * 3,
                             physicsClientId=b.scene.client)
            crossings.append([b.trial(x0, h).crossing for x0 in ((2.5, 0.0), (4.0, -0.7), (1.0, 0.7))])
    c = np.array(crossings)
    return float(np.linalg.norm(c[0] - c[-1], axis=1).max())


def frozen_at_11(sweep_dir: Path) -> dict:
    """The 9 m one-stage models evaluated, frozen, with the goal at 11 m (no re-learning)."""
    from kickctl.backends import make_backend
    from kickctl.compare import describe
    from kickctl.evaluation import evaluate_model, rebuild_model
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run
    from kickctl.tasks import task_of

    src = Run.open(sweep_dir / RELEARN[-1])
    reg = load_regimen(src.regimen_yaml)
    task = task_of(reg)
    errors = []
    with make_backend(reg.backend, task.with_goal(distance=11.0), **reg.backend_options) as be:
        for i in range(src.episodes()):
            model = rebuild_model(reg, task, be.h_space, src.trials(i))
            if model.usable:
                errors.append(evaluate_model(model, be)["mean_error"])
    return describe(errors)


def stage_rows(stats: dict) -> list[str]:
    lines = ["| regimen | stage | trials: mean ± s.e. (n) | median | share of the episode's trials |",
             "|---|---|---|---|---|"]
    for key in ("4d-staged", "5d-staged", "6d-staged"):
        s = stats[key]
        total = s["metrics"]["trials_total"]["mean"] or math.nan
        for st, d in s["trials_by_stage"].items():
            lines.append(f"| `{key}` | {st} | {_ms(d)} | {d['median']:.4g} | "
                         f"{(d['mean'] or 0) / total:.0%} |" if d["n"] else f"| `{key}` | {st} | - | - | - |")
    return lines


def curve_lines(sweep_dir: Path, m: dict, figure_dir: Path) -> list[str]:
    """The 6-D pair's learning curves: a figure, the error at given trials, and the trials each needs
    to reach one stage's final mean error (the target's "same mean error")."""
    import numpy as np

    from kickctl.compare import censored_rank_test, describe, trials_to_level
    from kickctl.plots import curves_figure
    from kickctl.runs import Run

    runs = {k: Run.open(sweep_dir / k) for k in CURVE_CELLS}
    curves = {k: [c["points"] for i in range(r.episodes()) if (c := r.curve(i))] for k, r in runs.items()}
    level = m["6d-one"]["mean_error"]["mean"]
    curves_figure(list(runs.values()), figure_dir / "curves-6d.png", labels=list(CURVE_CELLS),
                  levels=(level,), title="6-D rolling task: evaluation mean error after t trials")
    L = ["### The 6-D pair along the way: learning curves", "",
         "Every episode's model after its first t trials (demonstrations count), rebuilt from its log and evaluated "
         "under the regimen's evaluation conditions (`kickctl evaluate RUN --at "
         + ",".join(str(t) for t in CURVE_AT) + "`: `curve.json`); a t past an episode's last trial is its final "
         "model.", "",
         "![6-D learning curves](img/dimension/curves-6d.png)", "",
         "*Median and interquartile band over episodes of the evaluation mean error after t trials; dashed: one "
         f"stage's final mean error, {level:.3g} m.*", "",
         "| cell | " + " | ".join(f"t = {t}" for t in CURVE_AT) + " |", "|---|" + "---|" * len(CURVE_AT)]
    for k in CURVE_CELLS:
        cells = []
        for t in CURVE_AT:
            vals = [p["mean_error"] for pts in curves[k] for p in pts if p["trials"] == t and p["mean_error"] is not None]
            d = describe(vals)
            cells.append("-" if not d["n"] else f"{d['median']:.3g}")
        L.append(f"| `{k}` | " + " | ".join(cells) + " |")
    L += ["", "*Median over episodes of the evaluation mean error (m) after t trials.*", ""]
    above = max(CURVE_AT) + 1
    reach = {k: [trials_to_level(pts, level) for pts in curves[k]] for k in CURVE_CELLS}
    L += [f"Trials to reach a mean evaluation error of {level:.3g} m (one stage's final mean): the first checkpoint "
          "at or below it, per episode.", "", "| cell | reached | median trials of those that did |", "|---|---|---|"]
    for k in CURVE_CELLS:
        got = [t for t in reach[k] if t is not None]
        L.append(f"| `{k}` | {len(got)}/{len(reach[k])} | {np.median(got):.4g} |" if got else
                 f"| `{k}` | 0/{len(reach[k])} | - |")
    test = censored_rank_test(reach["6d-staged"], reach["6d-one"], above)
    L += ["", f"Staged against one stage (an episode that never reached it ranked above every one that did): "
          f"p = {_p(test)} (Mann-Whitney U, two-sided).", ""]
    return L


def write_report(info: dict, stats: dict, frozen: dict, path: Path, *, episodes: int, seed: int, jobs: int,
                 figure_dir: Path, cmd: str, mass: float) -> None:
    from kickctl.backends.pybullet.backend import REACH
    from kickctl.compare import rank_test
    from kickctl.plots import scaling_figure

    m = {k: s["metrics"] for k, s in stats.items()}
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    L = ["# The dimension study: one stage against stages, as the rolling task gains dimensions", "",
         f"Generated by `{cmd}` ({now}; PyBullet backend; {jobs} worker(s) on a 2-core machine shared with "
         f"other jobs, so wall times are noisy). Run directories: `{info['sweep']}` (`kickctl compare-runs "
         f"{info['sweep']}`). Every cell ran {episodes} episodes on root seed {seed} "
         f"(`SeedSequence({seed}).spawn({episodes})`, the same episode seeds in every cell); the regimens were "
         f"tuned on seed {TUNING_SEED} (what was tuned: see the end). Every number below comes from these runs.",
         "",
         "Trials to learn count every executed trial of an episode, demonstrations included; an episode that does "
         "not converge counts what it spent (its budget). Evaluation: each regimen's `evaluation` block (50 random "
         "conditions over the x0 ranges and the goal mouth kept one ball radius inside its edges, seed 12345), "
         "memory frozen; an infeasible kick scores the distance to the goal mouth's farthest corner. "
         "Mean ± standard error (n), medians; p: two-sided Mann-Whitney U (`kickctl.compare.rank_test`).", ""]

    # -- the tasks -------------------------------------------------------------------------
    L += ["## The tasks", "",
          "| task | x0 | xf | goal |", "|---|---|---|---|",
          "| `rolling` | speed 1-4 m/s, angle ±45° | y, z (and the launch velocity, for stages 1-2) | 9 m |",
          "| `rolling-5d` | speed, angle, **distance 6-12 m** | the same | its plane at the distance |",
          "| `rolling-6d` | speed, angle, distance, **spot -0.5..0.5 m** | the same | its plane at distance + "
          "spot sin(angle), moved spot cos(angle) sideways in the kicker's frame |", "",
          "The sixth component is where along the ball's path the robot takes it (`spot`: it stands there), "
          f"not the ball's mass: in this scene a 0.35 kg and a 0.50 kg ball kicked alike cross the 9 m goal "
          f"within {mass * 100:.0f} cm of each other (measured now, three incoming balls: the lighter ball leaves "
          f"faster and loses more to drag), {mass / 0.3:.0%} of the 0.3 m tolerance, so the mass would add an input the "
          "learner must span but may ignore; the spot moves the goal in the kicker's frame by up to 0.5 m "
          "sideways and 0.35 m in depth, and must be learned.", "",
          f"Reach: the PyBullet rolling scene supports goal planes {REACH['rolling'].distance[0]:g}-"
          f"{REACH['rolling'].distance[1]:g} m away (`python -m kickctl.backends.pybullet.calibrate --reach`; "
          f"{REACH['rolling'].note}). Those misses floor the worst-case errors of every regimen alike, and the "
          "5-D and 6-D tasks ask for far more of them than the 4-D one at 9 m.", ""]

    # -- dimension table ---------------------------------------------------------------------
    L += ["## Trials and errors against dimension", "",
          "| cell | regimen | dimension | episodes | converged | trials to learn | median | eval mean error (m) "
          "| median | eval worst-case error (m) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in ROWS:
        if row.dim is None:
            continue
        s = stats[row.key]
        mm = s["metrics"]
        L.append(f"| `{row.key}` | {row.note} | {row.dim} | {s['episodes']} | {s['converged']}/{s['episodes']} | "
                 f"{_ms(mm['trials_total'], 4)} | {mm['trials_total']['median']:.4g} | {_ms(mm['mean_error'])} | "
                 f"{mm['mean_error']['median']:.3g} | {_ms(mm['worst_error'])} |")
    L += ["", "![Trials to learn and evaluation errors against the task's dimension.](img/dimension/scaling.png)", "",
          "*Trials to learn, mean and worst-case evaluation error against the task's dimension (mean ± s.e. "
          "over episodes).*", ""]
    series = []
    for fam in ("one stage", "staged"):
        for row in ROWS:
            if row.family == fam:
                series.append({"series": fam, "x": row.dim, **{k: m[row.key][k] for k in
                                                               ("trials_total", "mean_error", "worst_error")}})
    scaling_figure(series, figure_dir / "scaling.png", x_label="task dimension (x0 + goal point)",
                   metrics={"trials_total": "trials to learn", "mean_error": "eval mean error (m)",
                            "worst_error": "eval worst-case error (m)"})

    # growth per added dimension
    L += ["### Growth per added dimension", "",
          "| family | trials 5-D / 4-D | trials 6-D / 5-D | trials 6-D / 4-D | mean error 4-D, 5-D, 6-D (m) |",
          "|---|---|---|---|---|"]
    for fam, keys in (("one stage", ("4d-one-gb25", "5d-one", "6d-one")), ("staged", ("4d-staged", "5d-staged",
                                                                                       "6d-staged"))):
        t = [m[k]["trials_total"]["mean"] for k in keys]
        e = [m[k]["mean_error"]["mean"] for k in keys]
        L.append(f"| {fam} | {t[1] / t[0]:.2f} | {t[2] / t[1]:.2f} | {t[2] / t[0]:.2f} | "
                 + ", ".join(f"{x:.3g}" for x in e) + " |")
    L.append("")

    # one stage against staged, per dimension
    L += ["### One stage against stages, the same seeds", "",
          "| dimension | one stage | staged | trials one / staged (mean) | p (trials) | mean error one / staged (m) "
          "| p (mean error) |", "|---|---|---|---|---|---|---|"]
    tests = {}
    for d, a, b in ((4, "4d-one-gb25", "4d-staged"), (5, "5d-one", "5d-staged"), (6, "6d-one", "6d-staged")):
        tt = rank_test(_values(stats[a], "trials_total"), _values(stats[b], "trials_total"))
        te = rank_test(_values(stats[a], "mean_error"), _values(stats[b], "mean_error"))
        tests[d] = (tt, te)
        L.append(f"| {d} | `{a}` | `{b}` | {m[a]['trials_total']['mean']:.4g} / {m[b]['trials_total']['mean']:.4g} | "
                 f"{_p(tt)} | {m[a]['mean_error']['mean']:.3g} / {m[b]['mean_error']['mean']:.3g} | {_p(te)} |")
    L += [""] + stage_rows(stats) + [""]

    # the paper's claim
    a6, b6 = m["6d-one"], m["6d-staged"]
    fewer = b6["trials_total"]["mean"] < a6["trials_total"]["mean"]
    as_good = b6["mean_error"]["mean"] <= a6["mean_error"]["mean"]
    tt6, te6 = tests[6]
    if fewer and as_good:
        verdict = (f"**holds at 6-D**: the six stages learned in fewer trials ({b6['trials_total']['mean']:.4g} "
                   f"against {a6['trials_total']['mean']:.4g}, p = {_p(tt6)}) to a mean error no larger "
                   f"({b6['mean_error']['mean']:.3g} m against {a6['mean_error']['mean']:.3g} m, p = {_p(te6)}).")
    elif fewer:
        verdict = (f"**not shown at 6-D**: the six stages stop after fewer trials ({b6['trials_total']['mean']:.4g} "
                   f"against {a6['trials_total']['mean']:.4g}, p = {_p(tt6)}) but at a larger mean error "
                   f"({b6['mean_error']['mean']:.3g} m against {a6['mean_error']['mean']:.3g} m, p = {_p(te6)}), so "
                   "they did not reach the same error in fewer trials.")
    else:
        verdict = (f"**does not hold at 6-D**: the six stages needed no fewer trials ({b6['trials_total']['mean']:.4g} "
                   f"against {a6['trials_total']['mean']:.4g}, p = {_p(tt6)}) and reached a mean error of "
                   f"{b6['mean_error']['mean']:.3g} m against one stage's {a6['mean_error']['mean']:.3g} m "
                   f"(p = {_p(te6)}).")
    one_growth = m["6d-one"]["trials_total"]["mean"] / m["4d-one-gb25"]["trials_total"]["mean"]
    st_growth = m["6d-staged"]["trials_total"]["mean"] / m["4d-staged"]["trials_total"]["mean"]
    L += ["### The paper's claim", "",
          "Section 3.1: decomposing the task into low-dimensional stages makes the trials grow linearly in the number "
          "of stages instead of exponentially in the dimension. Where it matters is the highest dimension: "
          f"the claim {verdict} From 4-D to 6-D one stage's trials grew {one_growth:.2f}-fold, the stages' "
          f"{st_growth:.2f}-fold (two stages more: linear growth would be 6/4 = 1.5-fold).", "",
          ] + curve_lines(info["sweep"], m, figure_dir)

    # -- re-learning ------------------------------------------------------------------------------
    name, regimen, grid, like, source = RELEARN
    a, b = m[name], m[like]
    tt = rank_test(_values(stats[name], "trials_total"), _values(stats[like], "trials_total"))
    te = rank_test(_values(stats[name], "mean_error"), _values(stats[like], "mean_error"))
    ratio = a["trials_total"]["mean"] / b["trials_total"]["mean"]
    L += ["## Re-learning after the goal moves from 9 m to 11 m", "",
          f"`{name}`: `kickctl train {regimen} --set goal.distance=11 --init-from {source}`, every episode "
          f"starting from the model of the 9 m run's matching episode (`{source}`, one-stage-improved, "
          f"{m[source]['trials_total']['mean']:.4g} trials on average, not counted here); its one stage aims that "
          "model by the goal point (y, z), goals drawn uniformly, tolerance, prowess and evaluation "
          f"one-stage-improved's. `{like}`: one-stage-improved at 11 m from scratch (the backend's five "
          "demonstrations, made for 9 m). Same seeds.", "",
          "| run | episodes | converged | trials to learn | median | eval mean error (m) | median | worst-case (m) |",
          "|---|---|---|---|---|---|---|---|"]
    for k in (name, like):
        s = stats[k]
        L.append(f"| `{k}` | {s['episodes']} | {s['converged']}/{s['episodes']} | {_ms(m[k]['trials_total'], 4)} | "
                 f"{m[k]['trials_total']['median']:.4g} | {_ms(m[k]['mean_error'])} | "
                 f"{m[k]['mean_error']['median']:.3g} | {_ms(m[k]['worst_error'])} |")
    L += ["", f"Re-learning took {ratio:.2f} of the trials of learning from scratch (p = {_p(tt)}), at a mean error of "
          f"{a['mean_error']['mean']:.3g} m against {b['mean_error']['mean']:.3g} m (p = {_p(te)}). The 9 m models "
          f"themselves, frozen and kicking at the 11 m goal without re-learning, miss by {_ms(frozen)} m on average: "
          "what a memory learned at 9 m means at 11 m.", "",
          "Why the carried memory is a prior and not part of the new memory: an experience says which kick reached "
          "which point of the 9 m goal; at 11 m the same kick lands elsewhere (lower), so carried and new "
          "experiences would contradict each other at the same input, and the old ones would stay in every "
          "neighbourhood for good. Frozen as a prior, the 9 m model says how to kick for a point, and the first "
          "stage learns which point to ask it for (an offset of the goal point, a map as smooth as the flight; "
          "each trial stored as the aim that reaches the point it reached); its first trials are the prior's "
          "kicks, so it needs no demonstrations of its own. docs/algorithm.md says why it aims the prior instead "
          "of correcting its kicks.", ""]

    # -- moved goals -------------------------------------------------------------------------------
    L += ["## Moved goals", "",
          "| run | goal | episodes | converged | trials to learn | eval mean error (m) | worst-case (m) |",
          "|---|---|---|---|---|---|---|"]
    for k, goal in (("stand-3m", "stand, 3 m (shipped)"), ("stand-3.6m", "stand, 3.6 m"),
                    ("4d-one", "rolling, 9 m (shipped)"), ("rolling-11m", "rolling, 11 m")):
        s = stats[k]
        L.append(f"| `{k}` | {goal} | {s['episodes']} | {s['converged']}/{s['episodes']} | "
                 f"{_ms(m[k]['trials_total'], 4)} | {_ms(m[k]['mean_error'])} | {_ms(m[k]['worst_error'])} |")
    L.append("")

    # -- targets -----------------------------------------------------------------------------------------
    def met(ok: bool) -> str:
        return "met" if ok else "**not met**"

    r5 = m["5d-one"]["trials_total"]["mean"] / m["4d-one"]["trials_total"]["mean"]
    r5b = m["5d-one"]["trials_total"]["mean"] / m["4d-one-gb25"]["trials_total"]["mean"]
    e5 = m["5d-one"]["mean_error"]["mean"]
    L += ["## Targets", "", "| target | bound | measured | |", "|---|---|---|---|",
          f"| 6-D: the best staged regimen needs fewer trials than one stage to reach the same mean error | "
          f"fewer trials, error no larger | {b6['trials_total']['mean']:.4g} vs {a6['trials_total']['mean']:.4g} "
          f"trials, {b6['mean_error']['mean']:.3g} vs {a6['mean_error']['mean']:.3g} m | {met(fewer and as_good)} |",
          f"| one stage, 5-D trials / 4-D trials (shipped one-stage-improved) | <= {TARGETS['5d_trials_ratio']:g} | "
          f"{r5:.2f} | {met(r5 <= TARGETS['5d_trials_ratio'])} |",
          f"| one stage, 5-D trials / 4-D trials (the same 25 trials per goal) | <= {TARGETS['5d_trials_ratio']:g} | "
          f"{r5b:.2f} | {met(r5b <= TARGETS['5d_trials_ratio'])} |",
          f"| one stage, 5-D mean error | <= {TARGETS['5d_error']:g} m | {e5:.3g} m | {met(e5 <= TARGETS['5d_error'])} |",
          f"| re-learning at 11 m: trials / from scratch | <= {TARGETS['relearn_ratio']:g} | {ratio:.2f} | "
          f"{met(ratio <= TARGETS['relearn_ratio'])} |",
          f"| re-learning at 11 m: the same accuracy (mean error no larger than from scratch) | <= "
          f"{b['mean_error']['mean']:.3g} m | {a['mean_error']['mean']:.3g} m (p = {_p(te)}) | "
          f"{met(a['mean_error']['mean'] <= b['mean_error']['mean'] or (te['p'] or 0) > 0.05)} |",
          f"| stand at 3.6 m, mean error | <= {TARGETS['stand_moved']:g} m | "
          f"{m['stand-3.6m']['mean_error']['mean']:.3g} m | {met(m['stand-3.6m']['mean_error']['mean'] <= TARGETS['stand_moved'])} |",
          f"| rolling at 11 m, one stage, mean error | <= {TARGETS['rolling_moved']:g} m | "
          f"{m['rolling-11m']['mean_error']['mean']:.3g} m | "
          f"{met(m['rolling-11m']['mean_error']['mean'] <= TARGETS['rolling_moved'])} |", ""]

    L += ["## How the regimens were chosen", "",
          f"On seed {TUNING_SEED}, a few episodes per variant of `rolling-5d.yaml` (not reported here: the runs of "
          "this report are on another seed). one-stage-improved with the distance added spent much of its budget "
          "at goal points out of reach, where the learner asks for the fastest, flattest kick, the planner refuses "
          "it at the joint limits, and nothing is stored; of the variants tried (fewer trials per goal, uniform "
          "instead of spread goals, lower prowess, fewer low training targets, more neighbours), 25 trials per goal "
          "instead of 60 with local fits of at least 12 neighbours (twice the terms of an affine fit in 5-D, as "
          "one-stage-improved's 10 is in 4-D) did best. `rolling-6d.yaml` takes the same settings with 14 "
          "neighbours; both may spend the episode's 2000 trials in their one stage, as the staged regimens may in "
          "theirs. The staged regimens are paper-4stage-improved unchanged, with one stage per added component "
          "that sees it and the goal point; that stage stores its corrections relative to the earlier stages' "
          "kick for the point the ball reached (`base_at: achieved`: stages 3 and 4 see z and y too), without "
          "which the distance stage converged in no episode of the tuning seed. They were not tuned further. "
          "`one-stage-relearn.yaml`: from a 9 m run on the tuning seed, correcting the 9 m model's kicks instead "
          "of aiming it needed more trials than learning from scratch; aiming it by (speed, angle, y, z), or with "
          "spread goals, needed more than aiming it by (y, z) with uniform goals.", "",
          ("The study was resumed after an interruption, so its wall time is not told (the sweep's cells ran in "
           "more than one call)." if info.get("resumed") else
           f"Wall time (noisy, shared machine): the sweep {info['sweep_time'] / 60:.1f} min, the re-learning run "
           f"{info['init_time'] / 60:.1f} min."), ""]
    path.write_text("\n".join(L) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=REPORT_SEED)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--report", type=Path, default=ROOT / "docs" / "dimension.md")
    ap.add_argument("--from", dest="done", type=Path, default=None,
                    help="write the report from a study already run (OUT/dimension), running nothing but the "
                         "learning curves it lacks")
    args = ap.parse_args(argv)
    out = args.out or ROOT / "runs" / f"dimension-{_dt.datetime.now(_dt.timezone.utc):%Y%m%d-%H%M%S}"
    figures = args.report.parent / "img" / "dimension"
    figures.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    if args.done is not None:
        info = json.loads((args.done / STUDY_JSON).read_text())
    else:
        info = run_study(out, args.episodes, args.seed, args.jobs, log)
    info["sweep"] = Path(info["sweep"])
    run_curves(info["sweep"], args.jobs, log)
    stats = gather(info["sweep"])
    cmd = "python benchmarks/dimension.py" + "".join(
        f" --{k} {v}" for k, v in (("episodes", args.episodes), ("seed", args.seed), ("jobs", args.jobs))
        if v != ap.get_default(k))
    write_report(info, stats, frozen_at_11(info["sweep"]), args.report, episodes=args.episodes, seed=args.seed,
                 jobs=args.jobs, figure_dir=figures, cmd=cmd, mass=mass_effect())
    log(f"report {args.report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
