"""The dimension study, one report (docs/dimension.md): one stage against stages on the 4-, 5- and 6-D
rolling tasks, re-learning after the goal moves, and moved goals, with LWR and with each task's default
learner (the GP forward model). One command.

Every cell is a run of one study (:mod:`kickctl.study`: one sweep, the same root seed and episode
count for every cell), trained and then evaluated with its memory frozen, the 6-D pair's learning
curves at CURVE_AT; a study folder that exists is reused (finished) or resumed (stopped) only when the
fingerprint of its resolved cells is this command's, and refused, naming what differs, otherwise. The
re-learning runs (:data:`RELEARNS`, one per learner) are made with ``--init-from``
(:func:`kickctl.training.prepare_init`) on their 9 m one-stage cell's episodes once that cell has
finished, and reused only if their resolved regimen is today's. Statistics come from :mod:`kickctl.comparison` (mean ± standard error with n, median,
Mann-Whitney U) and the results table, numbers are written by :mod:`kickctl.format`,
figures drawn by :mod:`kickctl.plots`.

Usage::

    kickctl study run dimension --jobs 2 --out runs/dimension --doc docs/dimension.md   # 20 episodes a cell
    kickctl study run dimension --out /tmp/dim --option episodes=2                      # smoke run

The run directories stay in ``OUT``: inspect them with ``kickctl compare-runs OUT/dimension``. Run again
on the same ``OUT``, the study is reused (only learning curves it lacks are computed) and the report
written again from it; its figures go to ``img/dimension/`` beside the report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from kickctl.format import fmt_mean, fmt_p
from kickctl.studies import TEMPLATES
from kickctl.study.common import command, regimen, render, stamp, stderr_log, summary_line, wall_seconds, write_doc

NAME = "dimension"
DOC = "dimension.md"


#: seed the regimens were tuned on (docs/dimension.md says what); the report uses another
TUNING_SEED = 1000
REPORT_SEED = 2026


#: the episode budget of the four stages with the default learner (docs/dimension.md says why it is cut)
STAGED_GP_BUDGET = 400


@dataclass(frozen=True)
class Row:
    """One cell of the study: a regimen, grid values, what it stands for."""

    key: str
    regimen: str
    grid: tuple[tuple[str, str], ...] = ()
    family: str = ""          # "one stage" | "staged" | "moved goal" (rows of the dimension table: a family)
    dim: int | None = None
    note: str = ""

    @property
    def learner(self) -> str:
        """The cell's learner, as the report's tables name it."""
        return "GP forward (default)" if self.family.endswith("(default)") else "LWR"


ROWS = (
    Row("4d-one", "one-stage-improved.yaml", family="shipped", dim=4,
        note="one-stage-improved as shipped (60 trials per goal); also the 9 m run the re-learning starts from"),
    Row("4d-one-gb25", "one-stage-improved.yaml", (("stages.0.goal_budget", "25"), ("stages.0.stage_budget", "2000")),
        "one stage", 4, "one-stage-improved with the 5-D and 6-D one-stage regimens' budgets (25 trials per goal, "
                        "2000 per stage)"),
    Row("5d-one", "rolling-5d.yaml", (), "one stage", 5, "rolling-5d.yaml"),
    Row("6d-one", "rolling-6d.yaml", (), "one stage", 6, "rolling-6d.yaml"),
    Row("4d-staged", "paper-4stage-improved.yaml", (), "staged", 4, "paper-4stage-improved.yaml: 4 stages"),
    Row("5d-staged", "rolling-5d-staged.yaml", (), "staged", 5, "rolling-5d-staged.yaml: 5 stages"),
    Row("6d-staged", "rolling-6d-staged.yaml", (), "staged", 6, "rolling-6d-staged.yaml: 6 stages"),
    Row("stand-3m", "stand-kick.yaml", (), "moved goal", note="stand-kick.yaml, its goal at 3 m"),
    Row("stand-3.6m", "stand-kick.yaml", (("goal.distance", "3.6"),), "moved goal",
        note="stand-kick.yaml --set goal.distance=3.6"),
    Row("rolling-11m", "one-stage-improved.yaml", (("goal.distance", "11"),), "moved goal",
        note="one-stage-improved.yaml --set goal.distance=11, from scratch"),
    # the same study with each task's default learner (issue 20, item 5): the GP forward model
    Row("4d-one-gp", "one-stage-gp.yaml", family="shipped (default)", dim=4,
        note="one-stage-gp, the rolling default, as shipped (60 trials per goal); also the 9 m run its re-learning "
             "starts from"),
    Row("4d-one-gp-gb25", "one-stage-gp.yaml", (("stages.0.goal_budget", "25"), ("stages.0.stage_budget", "2000")),
        "one stage (default)", 4, "one-stage-gp with the 5-D and 6-D one-stage regimens' budgets"),
    Row("5d-one-gp", "rolling-5d-gp.yaml", (), "one stage (default)", 5, "rolling-5d-gp.yaml"),
    Row("6d-one-gp", "rolling-6d-gp.yaml", (), "one stage (default)", 6, "rolling-6d-gp.yaml"),
    # its budget cut to 400 trials (the paper's figure is 346) for compute: the GPs of its later stages grow to
    # a thousand experiences and more in the episodes that do not converge, and their cost with them
    Row("4d-staged-gp", "paper-4stage-gp.yaml", (("budget", str(STAGED_GP_BUDGET)),), "staged (default)", 4,
        f"paper-4stage-gp.yaml: 4 stages, the default learner in each; budget {STAGED_GP_BUDGET} trials"),
    Row("stand-3m-gp", "stand-kick-noisy-gp.yaml", (), "moved goal (default)",
        note="stand-kick-noisy-gp.yaml (the stand default, tracker noise), its goal at 3 m"),
    Row("stand-3.6m-gp", "stand-kick-noisy-gp.yaml", (("goal.distance", "3.6"),), "moved goal (default)",
        note="stand-kick-noisy-gp.yaml --set goal.distance=3.6"),
    Row("rolling-11m-gp", "one-stage-gp.yaml", (("goal.distance", "11"),), "moved goal (default)",
        note="one-stage-gp.yaml --set goal.distance=11, from scratch"),
)


@dataclass(frozen=True)
class Relearn:
    """A re-learning run: its name, regimen and overrides, the row it is compared with (the same goal
    from scratch) and the row whose runs it starts from."""

    name: str
    regimen: str
    grid: tuple[tuple[str, str], ...]
    like: str
    source: str
    learner: str


#: the re-learning runs, LWR's (the old model aimed by the goal point) and the default learner's (the
#: carried trials as another world's experiences, docs/algorithm.md)
RELEARNS = (
    Relearn("rolling-11m-init", "one-stage-relearn.yaml", (("goal.distance", "11"),), "rolling-11m", "4d-one",
            "LWR"),
    Relearn("rolling-11m-gp-init", "one-stage-gp.yaml", (("goal.distance", "11"),), "rolling-11m-gp",
            "4d-one-gp", "GP forward (default)"),
)

#: the cells whose learning curves (anytime evaluation) the report draws, and where: the 6-D pair the
#: target is about (each point one evaluation of the model after t trials; a t past an episode's last
#: trial is its final model, evaluated once)
CURVE_CELLS = ("6d-one", "6d-staged", "6d-one-gp")
CURVE_AT = (25, 50, 100, 200, 400, 800, 1200, 1600, 2000)

TARGETS = {"5d_trials_ratio": 2.0, "5d_error": 0.20, "relearn_ratio": 0.5, "stand_moved": 0.06,
           "rolling_moved": 0.30}
#: issue 20's targets for the default learner (one stage, and re-learning)
DEFAULT_TARGETS = {"5d_trials_ratio": 2.0, "5d_error": 0.10, "6d_trials_ratio": 3.0, "6d_error": 0.15,
                   "relearn_ratio": 0.5}
#: the paper's figures for its four stages (section 6): mean trials, mean error, mean worst case (m)
PAPER = {"trials": 346, "mean_error": 0.35, "worst_error": 0.98}


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------

def study_spec(episodes: int, seed: int):
    """The study: every row a cell (named by its key), the 6-D pair's curves at CURVE_AT."""
    from kickctl.study import Cell, Study

    return Study(tuple(Cell(regimen(row.regimen), row.grid, row.key) for row in ROWS), seed=seed, episodes=episodes,
                 checkpoints={k: CURVE_AT for k in CURVE_CELLS})


def _relearn(sweep_path: Path, episodes: int, seed: int, jobs: int, log) -> list[Path]:
    """The re-learning runs inside the study's folder (after their source cells finished): each made,
    resumed, or reused when its resolved regimen is today's (else FingerprintMismatch naming what differs);
    then evaluated. Returns their directories."""
    from kickctl.study import Cell, run_initialised

    return [run_initialised(sweep_path, r.name, Cell(regimen(r.regimen), r.grid, r.name), source=sweep_path / r.source,
                            seed=seed, episodes=episodes, jobs=jobs, log=log).path for r in RELEARNS]


def run_study(out: Path, episodes: int, seed: int, jobs: int, log) -> dict:
    """Train and evaluate every row (one study), with the curves, then the re-learning runs; run, resumed or
    reused by :func:`kickctl.study.run_study`'s rule. Returns what was run, its wall times as the sweep's
    and the runs' records give them (so a report written again from the same runs is the same)."""
    from kickctl.study import run_study as run

    result = run(study_spec(episodes, seed), out, "dimension", jobs=jobs, log=log)
    inits = _relearn(result.path, episodes, seed, jobs, log)
    return {"sweep": result.path, "status": result.status, "sweep_time": wall_seconds(result.path),
            "init_time": sum(wall_seconds(p) for p in inits), "resumed": bool(result.sweep.record.get("resumed")),
            "finished": stamp([result.path, *inits])}


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------

def _values(stats: dict, metric: str) -> list:
    return [r[metric] for r in stats["per_episode"]]


def gather(sweep_dir: Path) -> dict:
    """Per-run statistics of every cell and the re-learning run."""
    from kickctl.comparison import run_stats
    from kickctl.runs import Run

    keys = [row.key for row in ROWS] + [r.name for r in RELEARNS]
    return {k: run_stats(Run.open(sweep_dir / k)) for k in keys}


#: the one-stage cells whose trials the report follows goal by goal (LWR's and the default's, 4-D to 6-D)
SPENDING_CELLS = ("4d-one-gb25", "5d-one", "6d-one", "4d-one-gp-gb25", "5d-one-gp", "6d-one-gp")


def spending_rows(sweep_dir: Path) -> list[str]:
    """The table of where the one-stage cells' trials went (mean over episodes)."""
    from kickctl.comparison import trial_spending
    from kickctl.runs import Run

    lines = []
    for key in SPENDING_CELLS:
        run = Run.open(sweep_dir / key)
        per = [trial_spending(run.trials(i)) for i in range(run.episodes())]
        mean = {k: sum(p[k] for p in per) / len(per) for k in per[0]}
        lines.append(f"| `{key}` | {mean['trials']:.4g} | {mean['demos']:.3g} | {mean['fresh']:.3g} | "
                     f"{mean['first_ok'] / max(mean['fresh'], 1e-12):.0%} | {mean['reached_more']:.4g} | "
                     f"{mean['given_up']:.4g} | {mean['given_up'] / mean['trials']:.0%} |")
    return lines


#: the staged pair whose earlier stages' kick (the base a later stage corrects) the report measures
BASE_CELLS = ("4d-staged", "4d-staged-gp")


def base_spread(records, low, high) -> dict[str, float]:
    """Per stage after the first: over the stage's goals with more than one trial, the median of the
    largest spread (max - min) of the earlier stages' kick, ``h - h_stage``, among its trials, each
    component in units of its box width. Within one goal the conditions the earlier stages see move
    only by the practice draws (``mu``), so a smooth stack moves its base little."""
    import numpy as np

    width = np.asarray(high, float) - np.asarray(low, float)
    by: dict = {}
    for r in records:
        if r.stage > 0 and r.kind != "demo":
            by.setdefault((r.stage_name, r.goal), []).append(np.asarray(r.h, float) - np.asarray(r.h_stage, float))
    out: dict[str, list] = {}
    for (stage, _), bases in by.items():
        if len(bases) > 1:
            b = np.array(bases)
            out.setdefault(stage, []).append(float(np.max((b.max(0) - b.min(0)) / width)))
    return {k: float(np.median(v)) for k, v in out.items()}


def base_rows(sweep_dir: Path) -> tuple[list[str], dict]:
    """The staged pair's base spread per stage: the table rows (mean ± s.e. over episodes of each episode's
    median) and {cell: {stage: describe}}."""
    from kickctl.backends import make_backend
    from kickctl.comparison import describe
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run
    from kickctl.tasks import task_of

    lines, stats = [], {}
    for key in BASE_CELLS:
        run = Run.open(sweep_dir / key)
        reg = load_regimen(run.regimen_yaml)
        with make_backend(reg.backend, task_of(reg), **reg.backend_options) as be:
            low, high = be.h_space.low, be.h_space.high
        per = [base_spread(run.trials(i), low, high) for i in range(run.episodes())]
        for stage in [s.name for s in reg.stages[1:]]:
            d = stats.setdefault(key, {})[stage] = describe([p.get(stage) for p in per])
            lines.append(f"| `{key}` | {stage} | {fmt_mean(d, n=True)} | {d['median']:.3g} |" if d["n"] else
                         f"| `{key}` | {stage} | - (no goal with two trials) | - |")
    return lines, stats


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
    """Each re-learning source's 9 m one-stage models evaluated, frozen, with the goal at 11 m (no
    re-learning): {source cell: describe of the mean errors}."""
    return {r.source: _frozen_at_11(sweep_dir, r.source) for r in RELEARNS}


def _frozen_at_11(sweep_dir: Path, source: str) -> dict:
    from kickctl.backends import make_backend
    from kickctl.comparison import describe
    from kickctl.evaluation import evaluate_model, rebuild_model
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run
    from kickctl.tasks import task_of

    src = Run.open(sweep_dir / source)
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
    """The staged regimens' trials per stage: one table row each."""
    lines = []
    for key in ("4d-staged", "5d-staged", "6d-staged", "4d-staged-gp"):
        s = stats[key]
        total = s["metrics"]["trials_total"]["mean"] or math.nan
        for st, d in s["trials_by_stage"].items():
            lines.append(f"| `{key}` | {st} | {fmt_mean(d, n=True)} | {d['median']:.4g} | "
                         f"{(d['mean'] or 0) / total:.0%} |" if d["n"] else f"| `{key}` | {st} | - | - | - |")
    return lines


def curve_lines(sweep_dir: Path, m: dict, figure_dir: Path) -> dict:
    """The 6-D pair's learning curves: a figure, the error at given trials, and the trials each needs
    to reach one stage's final mean error (the target's "same mean error"); the template's ``curve``."""
    import numpy as np

    from kickctl.comparison import censored_rank_test, describe, trials_to_level
    from kickctl.plots import curves_figure
    from kickctl.runs import Run

    runs = {k: Run.open(sweep_dir / k) for k in CURVE_CELLS}
    curves = {k: [c["points"] for i in range(r.episodes()) if (c := r.curve(i))] for k, r in runs.items()}
    level = m["6d-one"]["mean_error"]["mean"]
    curves_figure(list(runs.values()), figure_dir / "curves-6d.png", labels=list(CURVE_CELLS),
                  levels=(level,), title="6-D rolling task: evaluation mean error after t trials")
    table = ["| cell | " + " | ".join(f"t = {t}" for t in CURVE_AT) + " |", "|---|" + "---|" * len(CURVE_AT)]
    for k in CURVE_CELLS:
        cells = []
        for t in CURVE_AT:
            vals = [p["mean_error"] for pts in curves[k] for p in pts if p["trials"] == t and p["mean_error"] is not None]
            d = describe(vals)
            cells.append("-" if not d["n"] else f"{d['median']:.3g}")
        table.append(f"| `{k}` | " + " | ".join(cells) + " |")
    above = max(CURVE_AT) + 1
    reach = {k: [trials_to_level(pts, level) for pts in curves[k]] for k in CURVE_CELLS}
    rows = []
    for k in CURVE_CELLS:
        got = [t for t in reach[k] if t is not None]
        rows.append(f"| `{k}` | {len(got)}/{len(reach[k])} | {np.median(got):.4g} |" if got else
                    f"| `{k}` | 0/{len(reach[k])} | - |")
    test = censored_rank_test(reach["6d-staged"], reach["6d-one"], above)
    default = censored_rank_test(reach["6d-one-gp"], reach["6d-one"], above)
    return {"level": f"{level:.3g}", "table": table, "reach": rows, "p": fmt_p(test), "p_default": fmt_p(default)}


def trial_tables(sweep_dir: Path) -> dict:
    """The tables the report reads from the cells' trial logs: where one stage's trials go, and the staged
    pair's base spread (the template's ``default.spending_rows`` and ``default.base_rows``)."""
    rows, base = base_rows(sweep_dir)
    return {"spending_rows": spending_rows(sweep_dir), "base_rows": rows, "base": base}


def write_report(info: dict, stats: dict, frozen: dict, tables: dict, path: Path, *, episodes: int, seed: int,
                 jobs: int, figure_dir: Path, cmd: str, mass: float) -> str:
    """docs/dimension.md: templates/dimension.md.j2 filled in."""
    from kickctl.backends import make_backend
    from kickctl.comparison import rank_test
    from kickctl.plots import scaling_figure

    m = {k: s["metrics"] for k, s in stats.items()}
    dimension_rows = []
    for row in ROWS:
        if row.dim is None:
            continue
        s = stats[row.key]
        mm = s["metrics"]
        dimension_rows.append(
            f"| `{row.key}` | {row.learner} | {row.note} | {row.dim} | {s['episodes']} | "
            f"{s['converged']}/{s['episodes']} | "
            f"{fmt_mean(mm['trials_total'], 4, n=True)} | {mm['trials_total']['median']:.4g} | {fmt_mean(mm['mean_error'], n=True)} | "
            f"{mm['mean_error']['median']:.3g} | {fmt_mean(mm['worst_error'], n=True)} |")
    series = []
    for fam in ("one stage", "staged", "one stage (default)", "staged (default)"):
        for row in ROWS:
            if row.family == fam:
                series.append({"series": fam, "x": row.dim, **{k: m[row.key][k] for k in
                                                               ("trials_total", "mean_error", "worst_error")}})
    scaling_figure(series, figure_dir / "scaling.png", x_label="task dimension (x0 + goal point)",
                   metrics={"trials_total": "trials to learn", "mean_error": "eval mean error (m)",
                            "worst_error": "eval worst-case error (m)"})
    growth_rows = []
    for fam, keys in (("one stage", ("4d-one-gb25", "5d-one", "6d-one")),
                      ("staged", ("4d-staged", "5d-staged", "6d-staged")),
                      ("one stage, default learner", ("4d-one-gp-gb25", "5d-one-gp", "6d-one-gp"))):
        t = [m[k]["trials_total"]["mean"] for k in keys]
        e = [m[k]["mean_error"]["mean"] for k in keys]
        growth_rows.append(f"| {fam} | {t[1] / t[0]:.2f} | {t[2] / t[1]:.2f} | {t[2] / t[0]:.2f} | "
                           + ", ".join(f"{x:.3g}" for x in e) + " |")
    pair_rows, tests = [], {}
    for d, a, b in ((4, "4d-one-gb25", "4d-staged"), (5, "5d-one", "5d-staged"), (6, "6d-one", "6d-staged")):
        tt = rank_test(_values(stats[a], "trials_total"), _values(stats[b], "trials_total"))
        te = rank_test(_values(stats[a], "mean_error"), _values(stats[b], "mean_error"))
        tests[d] = (tt, te)
        pair_rows.append(f"| {d} | `{a}` | `{b}` | {m[a]['trials_total']['mean']:.4g} / "
                         f"{m[b]['trials_total']['mean']:.4g} | {fmt_p(tt)} | {m[a]['mean_error']['mean']:.3g} / "
                         f"{m[b]['mean_error']['mean']:.3g} | {fmt_p(te)} |")

    # the paper's claim
    a6, b6 = m["6d-one"], m["6d-staged"]
    fewer = b6["trials_total"]["mean"] < a6["trials_total"]["mean"]
    as_good = b6["mean_error"]["mean"] <= a6["mean_error"]["mean"]
    tt6, te6 = tests[6]
    if fewer and as_good:
        verdict = (f"**holds at 6-D**: the six stages learned in fewer trials ({b6['trials_total']['mean']:.4g} "
                   f"against {a6['trials_total']['mean']:.4g}, p = {fmt_p(tt6)}) to a mean error no larger "
                   f"({b6['mean_error']['mean']:.3g} m against {a6['mean_error']['mean']:.3g} m, p = {fmt_p(te6)}).")
    elif fewer:
        verdict = (f"**not shown at 6-D**: the six stages stop after fewer trials ({b6['trials_total']['mean']:.4g} "
                   f"against {a6['trials_total']['mean']:.4g}, p = {fmt_p(tt6)}) but at a larger mean error "
                   f"({b6['mean_error']['mean']:.3g} m against {a6['mean_error']['mean']:.3g} m, p = {fmt_p(te6)}), so "
                   "they did not reach the same error in fewer trials.")
    else:
        verdict = (f"**does not hold at 6-D**: the six stages needed no fewer trials ({b6['trials_total']['mean']:.4g} "
                   f"against {a6['trials_total']['mean']:.4g}, p = {fmt_p(tt6)}) and reached a mean error of "
                   f"{b6['mean_error']['mean']:.3g} m against one stage's {a6['mean_error']['mean']:.3g} m "
                   f"(p = {fmt_p(te6)}).")
    one_growth = m["6d-one"]["trials_total"]["mean"] / m["4d-one-gb25"]["trials_total"]["mean"]
    st_growth = m["6d-staged"]["trials_total"]["mean"] / m["4d-staged"]["trials_total"]["mean"]

    # re-learning, one section per learner
    relearn = []
    for r in RELEARNS:
        a, b = m[r.name], m[r.like]
        tt = rank_test(_values(stats[r.name], "trials_total"), _values(stats[r.like], "trials_total"))
        te = rank_test(_values(stats[r.name], "mean_error"), _values(stats[r.like], "mean_error"))
        rows = []
        for k in (r.name, r.like):
            s = stats[k]
            rows.append(f"| `{k}` | {s['episodes']} | {s['converged']}/{s['episodes']} | "
                        f"{fmt_mean(m[k]['trials_total'], 4, n=True)} | {m[k]['trials_total']['median']:.4g} | "
                        f"{fmt_mean(m[k]['mean_error'], n=True)} | {m[k]['mean_error']['median']:.3g} | "
                        f"{fmt_mean(m[k]['worst_error'], n=True)} |")
        ratio = a["trials_total"]["mean"] / b["trials_total"]["mean"]
        relearn.append({
            "name": r.name, "regimen": r.regimen, "source": r.source, "like": r.like, "learner": r.learner,
            "rows": rows, "source_trials": f"{m[r.source]['trials_total']['mean']:.4g}", "ratio": ratio,
            "ratio_text": f"{ratio:.2f}", "p_trials": fmt_p(tt), "p_error": fmt_p(te), "te": te,
            "error": a["mean_error"]["mean"], "like_error": b["mean_error"]["mean"],
            "error_text": f"{a['mean_error']['mean']:.3g}", "like_error_text": f"{b['mean_error']['mean']:.3g}",
            "median": f"{a['trials_total']['median']:.4g}", "like_median": f"{b['trials_total']['median']:.4g}",
            "frozen": fmt_mean(frozen[r.source], n=True)})
    moved_rows = []
    for k, goal in (("stand-3m", "stand, 3 m (shipped)"), ("stand-3.6m", "stand, 3.6 m"),
                    ("4d-one", "rolling, 9 m (shipped)"), ("rolling-11m", "rolling, 11 m"),
                    ("stand-3m-gp", "stand with tracker noise, 3 m (shipped)"),
                    ("stand-3.6m-gp", "stand with tracker noise, 3.6 m"),
                    ("4d-one-gp", "rolling, 9 m (shipped)"), ("rolling-11m-gp", "rolling, 11 m")):
        s = stats[k]
        learner = next(row.learner for row in ROWS if row.key == k)
        moved_rows.append(f"| `{k}` | {learner} | {goal} | {s['episodes']} | {s['converged']}/{s['episodes']} | "
                          f"{fmt_mean(m[k]['trials_total'], 4, n=True)} | {fmt_mean(m[k]['mean_error'], n=True)} | {fmt_mean(m[k]['worst_error'], n=True)} |")

    # targets: the LWR study's own (the issue that asked for it), then issue 20's for the default learner
    def met(ok: bool) -> str:
        return "met" if ok else "**not met**"

    def ratio_row(what: str, a: str, b: str, bound: float) -> str:
        r = m[a]["trials_total"]["mean"] / m[b]["trials_total"]["mean"]
        return f"| {what} | <= {bound:g} | {r:.2f} | {met(r <= bound)} |"

    def error_row(what: str, key: str, bound: float, metric: str = "mean_error") -> str:
        e = m[key][metric]["mean"]
        return f"| {what} | <= {bound:g} m | {e:.3g} m | {met(e <= bound)} |"

    def relearn_rows(r: dict, bound: float) -> list[str]:
        return [f"| {r['learner']}: re-learning at 11 m, trials / from scratch | <= {bound:g} | {r['ratio_text']} | "
                f"{met(r['ratio'] <= bound)} |",
                f"| {r['learner']}: re-learning at 11 m, the same accuracy (mean error no larger than from scratch, "
                f"or not shown to differ) | <= {r['like_error_text']} m | {r['error_text']} m (p = {r['p_error']}) | "
                f"{met(r['error'] <= r['like_error'] or (r['te']['p'] or 0) > 0.05)} |"]

    paper4 = m["4d-staged-gp"]
    target_rows = [
        f"| LWR, 6-D: the best staged regimen needs fewer trials than one stage to reach the same mean error | "
        f"fewer trials, error no larger | {b6['trials_total']['mean']:.4g} vs {a6['trials_total']['mean']:.4g} "
        f"trials, {b6['mean_error']['mean']:.3g} vs {a6['mean_error']['mean']:.3g} m | {met(fewer and as_good)} |",
        ratio_row("LWR, one stage, 5-D trials / 4-D trials (shipped one-stage-improved)", "5d-one", "4d-one",
                  TARGETS["5d_trials_ratio"]),
        ratio_row("LWR, one stage, 5-D trials / 4-D trials (the same 25 trials per goal)", "5d-one", "4d-one-gb25",
                  TARGETS["5d_trials_ratio"]),
        error_row("LWR, one stage, 5-D mean error", "5d-one", TARGETS["5d_error"]),
        *relearn_rows(relearn[0], TARGETS["relearn_ratio"]),
        error_row("LWR, stand at 3.6 m, mean error", "stand-3.6m", TARGETS["stand_moved"]),
        error_row("LWR, rolling at 11 m, one stage, mean error", "rolling-11m", TARGETS["rolling_moved"]),
        ratio_row("default, one stage, 5-D trials / 4-D trials (shipped one-stage-gp)", "5d-one-gp", "4d-one-gp",
                  DEFAULT_TARGETS["5d_trials_ratio"]),
        ratio_row("default, one stage, 5-D trials / 4-D trials (the same 25 trials per goal)", "5d-one-gp",
                  "4d-one-gp-gb25", DEFAULT_TARGETS["5d_trials_ratio"]),
        error_row("default, one stage, 5-D mean error", "5d-one-gp", DEFAULT_TARGETS["5d_error"]),
        ratio_row("default, one stage, 6-D trials / 4-D trials (shipped one-stage-gp)", "6d-one-gp", "4d-one-gp",
                  DEFAULT_TARGETS["6d_trials_ratio"]),
        ratio_row("default, one stage, 6-D trials / 4-D trials (the same 25 trials per goal)", "6d-one-gp",
                  "4d-one-gp-gb25", DEFAULT_TARGETS["6d_trials_ratio"]),
        error_row("default, one stage, 6-D mean error", "6d-one-gp", DEFAULT_TARGETS["6d_error"]),
        f"| default in every stage of the paper's four: trials (the paper's figure) | <= {PAPER['trials']:g} | "
        f"{paper4['trials_total']['mean']:.4g} | {met(paper4['trials_total']['mean'] <= PAPER['trials'])} |",
        error_row("default in every stage of the paper's four: mean error (the paper's figure)", "4d-staged-gp",
                  PAPER["mean_error"]),
        error_row("default in every stage of the paper's four: mean worst case (the paper's figure)", "4d-staged-gp",
                  PAPER["worst_error"], "worst_error"),
        *relearn_rows(relearn[1], DEFAULT_TARGETS["relearn_ratio"]),
        error_row("default, stand at 3.6 m, mean error", "stand-3.6m-gp", TARGETS["stand_moved"]),
        error_row("default, rolling at 11 m, one stage, mean error", "rolling-11m-gp", TARGETS["rolling_moved"])]

    # the default learner against LWR, one stage, dimension by dimension (the same seeds)
    learner_rows = []
    for d, a, b in ((4, "4d-one-gb25", "4d-one-gp-gb25"), (5, "5d-one", "5d-one-gp"), (6, "6d-one", "6d-one-gp")):
        tt = rank_test(_values(stats[a], "trials_total"), _values(stats[b], "trials_total"))
        te = rank_test(_values(stats[a], "mean_error"), _values(stats[b], "mean_error"))
        tw = rank_test(_values(stats[a], "worst_error"), _values(stats[b], "worst_error"))
        learner_rows.append(
            f"| {d} | `{a}` | `{b}` | {m[a]['trials_total']['mean']:.4g} / {m[b]['trials_total']['mean']:.4g} | "
            f"{fmt_p(tt)} | {m[a]['mean_error']['mean']:.3g} / {m[b]['mean_error']['mean']:.3g} | {fmt_p(te)} | "
            f"{m[a]['worst_error']['mean']:.3g} / {m[b]['worst_error']['mean']:.3g} | {fmt_p(tw)} |")
    stalled = max(stats["4d-staged-gp"]["trials_by_stage"].items(), key=lambda kv: kv[1]["mean"] or 0)
    default = {
        "learner_rows": learner_rows, "spending_rows": tables["spending_rows"], "base_rows": tables["base_rows"],
        "r5": f"{m['5d-one-gp']['trials_total']['mean'] / m['4d-one-gp']['trials_total']['mean']:.2f}",
        "r6": f"{m['6d-one-gp']['trials_total']['mean'] / m['4d-one-gp']['trials_total']['mean']:.2f}",
        "e5": f"{m['5d-one-gp']['mean_error']['mean']:.3g}", "e6": f"{m['6d-one-gp']['mean_error']['mean']:.3g}",
        "paper_trials": f"{paper4['trials_total']['mean']:.4g}", "paper_error": f"{paper4['mean_error']['mean']:.3g}",
        "paper_worst": f"{paper4['worst_error']['mean']:.3g}",
        "paper_converged": f"{stats['4d-staged-gp']['converged']}/{stats['4d-staged-gp']['episodes']}",
        "staged_budget": STAGED_GP_BUDGET,
        "stalled_stage": stalled[0], "stalled_trials": fmt_mean(stalled[1], 4, n=True),
        "stalled_share": f"{(stalled[1]['mean'] or 0) / paper4['trials_total']['mean']:.0%}",
        "base_default": fmt_mean(tables["base"]["4d-staged-gp"][stalled[0]], n=True),
        "base_lwr": fmt_mean(tables["base"]["4d-staged"][stalled[0]], n=True)}
    with make_backend("pybullet", "rolling") as be:   # the rolling scene's reach, by the contract
        reach = be.reach
    text = render(
        TEMPLATES / "dimension.md.j2", cmd=cmd, now=info["finished"], jobs=jobs, sweep=info["sweep"], episodes=episodes, seed=seed,
        tuning_seed=TUNING_SEED, mass_cm=f"{mass * 100:.0f}", mass_share=f"{mass / 0.3:.0%}",
        reach_from=f"{reach.distance[0]:g}", reach_to=f"{reach.distance[1]:g}", reach_note=reach.note,
        dimension_rows=dimension_rows, growth_rows=growth_rows, pair_rows=pair_rows, stage_rows=stage_rows(stats),
        verdict=verdict, one_growth=f"{one_growth:.2f}", staged_growth=f"{st_growth:.2f}",
        curve_at=",".join(str(t) for t in CURVE_AT), curve=curve_lines(info["sweep"], m, figure_dir),
        relearn=relearn, default=default, paper=PAPER,
        moved_rows=moved_rows, target_rows=target_rows, resumed=bool(info.get("resumed")),
        sweep_minutes=f"{info.get('sweep_time', 0) / 60:.1f}", init_minutes=f"{info.get('init_time', 0) / 60:.1f}")
    return text


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, seed: int = REPORT_SEED,
        episodes: int = 20) -> Path:
    """Run or reuse the study under ``out`` (``out/dimension``) and write the report (default
    ``out/dimension.md``), its figures in ``img/dimension/`` beside it."""
    log = log or stderr_log()
    doc = Path(doc) if doc is not None else Path(out) / DOC
    figures = doc.parent / "img" / "dimension"
    figures.mkdir(parents=True, exist_ok=True)
    info = run_study(Path(out), episodes, seed, jobs, log)
    stats = gather(info["sweep"])
    cmd = command(NAME, jobs=jobs, out=out, seed=seed if seed != REPORT_SEED else None,
                  episodes=episodes if episodes != 20 else None)
    text = write_report(info, stats, frozen_at_11(info["sweep"]), trial_tables(info["sweep"]), doc, episodes=episodes,
                        seed=seed, jobs=jobs, figure_dir=figures, cmd=cmd, mass=mass_effect())
    return write_doc(text, doc, out, DOC)
