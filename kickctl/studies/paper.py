"""Reproduce the paper's results on our simulator: one command, one report.

The report's runs are a few sweeps of :mod:`kickctl.sweeps` (one cell per row of
the report: a regimen file and the row's overrides as grid values), trained and
evaluated through one executor (``jobs``):

* root seed 0, the seed the improved regimens were tuned on: ``rolling`` (the
  as-specified four stages and the two improved rolling regimens,
  ``episodes_rolling``), ``ablation`` (the ablations and the ladder rows that add
  one change at a time, ``episodes_ablation``), ``stand`` (``episodes_stand``);
* a held-out root seed (``heldout_seed``), never used to choose a setting:
  ``heldout-rolling`` and ``heldout-stand``, the improved regimens and the
  as-specified ones they are compared with, at the same episode counts. The
  targets and the claims about the improved regimens are judged on these.

Each sweep is an ordinary sweep folder under ``OUT`` (``kickctl compare-runs
OUT/NAME``, ``kickctl sweep --resume OUT/NAME``), run by :func:`kickctl.study.run_study`:
a finished sweep of the same resolved cells (the fingerprint in its ``sweep.json``)
is reused (a report regenerated after a prose edit), a crashed or interrupted one
is resumed, anything else is refused, naming what differs. The wall times the report
gives are the ones the sweeps and their runs recorded. The stand rows are also evaluated at the paper's five points
(``evaluation-paper.json`` beside each episode's ``evaluation.json``). The
statistics come from :mod:`kickctl.comparison`, the figures from :mod:`kickctl.plots`;
this study fills in its prose, ``templates/paper.md.j2``, to make
``docs/results.md`` (figures in ``img/results/`` beside it) and prints, in the report, the ``kickctl sweep``
command lines that re-run any row by hand.

Usage::

    kickctl study run paper --jobs 2 --out runs/paper-final --doc docs/results.md   # the full report (PyBullet)
    kickctl study run paper --out /tmp/paper --option quick=true   # smoke run on the analytic backend
"""

from __future__ import annotations

import argparse
import inspect
import math
import os
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kickctl.api import UsageError
from kickctl.format import fmt_mean, fmt_median_iqr, fmt_p
from kickctl.studies import TEMPLATES
from kickctl.study.common import command, regimen, render, stamp, stderr_log, summary_line, wall_seconds, write_doc

NAME = "paper"
DOC = "results.md"

#: The paper's figures (section 4 and 6 of ../shared/paper.txt).
PAPER = {
    "rolling": {"trials": 346, "mean_error": 0.35, "worst_error": 0.98, "episodes": 100},
    "stand": {"trials": 83, "mean_error": 0.10, "worst_error": 0.18, "episodes": 7},
}
#: The issue's stretch targets.
STRETCH = {"rolling": {"trials": 200, "mean_error": 0.25}, "stand": {"trials": 50, "mean_error": 0.07}}
#: Issue 20's targets for each task's default regimen (held-out seed, 20 episodes; stand
#: demonstrations counted), judged on the 30 random evaluation targets.
DEFAULT_TARGETS = {"one-stage-gp": {"trials_total": 40, "mean_error": 0.05, "worst_error": 0.25},
                   "stand-kick-noisy-gp": {"trials_total": 12, "mean_error": 0.015, "worst_error": 0.04}}

#: The root seed the improved regimens were tuned on (the regimens' own ``seed``).
TUNING_SEED = 0
#: The four stages with the GP in every stage stop here (the paper's figure is 346): at the full 2000 an
#: episode that does not converge costs about an hour (docs/dimension.md), far more than the rest.
STAGED_GP_BUDGET = 400
#: The held-out root seed of this report, chosen on 2026-12-22 before any run on it.
#: kickctl.study.common.HELDOUT_SEED (20261216), this report's held-out seed until then, checked the
#: default learner's settings (the peers study ran them there, and the rolling default's
#: variance weight was confirmed on it), so it is not held out for the default learner's rows.
REPORT_HELDOUT_SEED = 20261222
#: quick: sweep-wide overrides that keep the analytic smoke run short whatever converges.
QUICK_SETS = ("budget=150", "stages.0.goal_budget=20")


@dataclass(frozen=True)
class Variant:
    """One row of the report: a regimen file (with overrides) and its role."""

    key: str
    regimen: str
    task: str
    role: str                  # "as specified" | "improved" | "ablation" | "ladder" (one change at a time)
    count: str                 # which --episodes-* option sets its episodes (and so its seed-0 sweep)
    note: str = ""
    sets: tuple[str, ...] = field(default_factory=tuple)
    #: overrides for the analytic backend (--quick), whose h components have other names
    analytic_sets: tuple[str, ...] = field(default_factory=tuple)


VARIANTS = (
    Variant("paper-4stage", "regimens/paper-4stage.yaml", "rolling", "as specified", "rolling",
            "the paper's four stages as specified"),
    Variant("ladder-h", "regimens/paper-4stage.yaml", "rolling", "ladder", "ablation",
            "paper-4stage, stages 2-4 correct only h [yaw, loft, speed] / [loft, speed] / [yaw]",
            sets=("stages.1.h=[yaw,loft,speed]", "stages.2.h=[loft,speed]", "stages.3.h=[yaw]"),
            analytic_sets=("stages.1.h=[yaw,loft,swing_speed]", "stages.2.h=[loft,swing_speed]")),
    Variant("ladder-h-x0", "regimens/paper-4stage.yaml", "rolling", "ladder", "ablation",
            "ladder-h, and stages 3-4 also see x0 (speed, angle)",
            sets=("stages.1.h=[yaw,loft,speed]", "stages.2.h=[loft,speed]", "stages.3.h=[yaw]",
                  "stages.2.x0=[speed,angle]", "stages.3.x0=[speed,angle]"),
            analytic_sets=("stages.1.h=[yaw,loft,swing_speed]", "stages.2.h=[loft,swing_speed]")),
    Variant("ladder-4-walk", "regimens/paper-4stage-improved.yaml", "rolling", "ladder", "ablation",
            "ladder-h-x0 with walk step, mu 0.005 and tolerances 0.2 / 0.3 m (improved without spread goals "
            "and min_neighbors)",
            sets=tuple(f"stages.{i}.goal_sampling=uniform" for i in range(4)) + ("learner.min_neighbors=null",),
            analytic_sets=("stages.1.h=[yaw,loft,swing_speed]", "stages.2.h=[loft,swing_speed]")),
    Variant("paper-4stage-improved", "regimens/paper-4stage-improved.yaml", "rolling", "improved", "rolling",
            "stages correct the h components that move their outcome; later stages see x0; walk step; "
            "spread goals; fits of >= 10 neighbours",
            analytic_sets=("stages.1.h=[yaw,loft,swing_speed]", "stages.2.h=[loft,swing_speed]")),
    Variant("no-decomposition", "regimens/no-decomposition.yaml", "rolling", "ablation", "ablation",
            "one 4-D stage"),
    Variant("ladder-one-walk", "regimens/one-stage-improved.yaml", "rolling", "ladder", "ablation",
            "no-decomposition with walk step, tolerance 0.3 m and prowess 10 only",
            sets=("stages.0.goal_sampling=uniform", "learner.min_neighbors=null")),
    Variant("ladder-one-spread", "regimens/one-stage-improved.yaml", "rolling", "ladder", "ablation",
            "ladder-one-walk with spread goals", sets=("learner.min_neighbors=null",)),
    Variant("one-stage-improved", "regimens/one-stage-improved.yaml", "rolling", "improved", "rolling",
            "no-decomposition with a walk step, more prowess, spread goals and fits of >= 10 neighbours "
            "(the stretch row)"),
    Variant("zero-beat", "regimens/zero-beat.yaml", "rolling", "ablation", "ablation",
            "zero-beat learning in every stage"),
    Variant("no-randomness", "regimens/no-randomness.yaml", "rolling", "ablation", "ablation",
            "eta = mu = 0 in every stage"),
    Variant("stand-kick", "regimens/stand-kick.yaml", "stand", "as specified", "stand",
            "no tracker noise"),
    Variant("stand-kick-noisy", "regimens/stand-kick-noisy.yaml", "stand", "as specified", "stand",
            "emulated motion tracker (jitter, marker swaps)"),
    Variant("ladder-stand-walk", "regimens/stand-kick-noisy.yaml", "stand", "ladder", "stand",
            "stand-kick-noisy with walk step 0.05 only", sets=("stages.0.walk_step=0.05",)),
    Variant("ladder-stand-demos", "regimens/stand-kick-noisy-improved.yaml", "stand", "ladder", "stand",
            "ladder-stand-walk and loft-spanning demonstrations (stand-kick-noisy-improved at prowess 5)",
            sets=("stages.0.prowess=5",), analytic_sets=("demonstrations={source: backend}",)),
    Variant("stand-kick-noisy-improved", "regimens/stand-kick-noisy-improved.yaml", "stand", "improved", "stand",
            "loft-spanning demonstrations, walk step 0.05, prowess 8",
            analytic_sets=("demonstrations={source: backend}",)),
    # each task's default learner (the GP forward model): the rows of issue 20's targets
    Variant("one-stage-gp", "regimens/one-stage-gp.yaml", "rolling", "default", "rolling",
            "the rolling task's default: one-stage-improved's one 4-D stage, learned by the GP forward model "
            "(4 starts, variance weight 10)"),
    Variant("paper-4stage-gp", "regimens/paper-4stage-gp.yaml", "rolling", "default learner", "ablation",
            f"paper-4stage-improved's four stages with the GP forward model in every stage; budget "
            f"{STAGED_GP_BUDGET} trials (as in docs/dimension.md)",
            sets=(f"budget={STAGED_GP_BUDGET}",),
            analytic_sets=("stages.1.h=[yaw,loft,swing_speed]", "stages.2.h=[loft,swing_speed]")),
    Variant("stand-kick-noisy-gp", "regimens/stand-kick-noisy-gp.yaml", "stand", "default", "stand",
            "the stand task's default: stand-kick-noisy-improved learned by the GP forward model",
            analytic_sets=("demonstrations={source: backend}",)),
)


#: The rows run again on the held-out seed: the improved regimens, the as-specified ones beside them and
#: the default learner's.
HELDOUT = ("paper-4stage", "paper-4stage-improved", "one-stage-improved", "stand-kick-noisy",
           "stand-kick-noisy-improved", "one-stage-gp", "paper-4stage-gp", "stand-kick-noisy-gp")


# ---------------------------------------------------------------------------
# the sweeps
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepPlan:
    """One sweep of the report: its folder name under --out, root seed, episodes and rows."""

    name: str
    seed: int
    episodes: int
    rows: tuple[Variant, ...]
    heldout: bool


def sweep_plans(args) -> list[SweepPlan]:
    """The report's sweeps (those with a row left after ``--only``), in the order they run: each task's
    seed-0 sweep and then its held-out one (what the targets are judged on), the ablations last."""
    counts = {"rolling": args.episodes_rolling, "ablation": args.episodes_ablation, "stand": args.episodes_stand}
    chosen = [v for v in VARIANTS if not args.only or v.key in args.only]
    plans = []
    for count in ("rolling", "stand", "ablation"):
        plans.append(SweepPlan(count, TUNING_SEED, counts[count], tuple(v for v in chosen if v.count == count), False))
        if count != "ablation":
            plans.append(SweepPlan(f"heldout-{count}", args.heldout_seed,
                                   args.episodes_heldout if count == "rolling" else counts[count],
                                   tuple(v for v in chosen if v.task == count and v.key in HELDOUT), True))
    return [p for p in plans if p.rows]


def _pairs_of(items) -> dict[str, str]:
    """``["k=v", ...]`` -> ``{k: v}`` (YAML text; a later item wins)."""
    out: dict[str, str] = {}
    for item in items:
        key, _, text = item.partition("=")
        out[key.strip()] = text
    return out


def sweep_sets(args) -> list[str]:
    """The overrides every cell of every sweep gets (only quick and backend have any)."""
    sets = list(QUICK_SETS) if args.quick else []
    if args.backend is not None and args.backend != "pybullet":
        sets.append("backend_options={}")   # tracker_noise is a PyBullet option
    return sets


def plan_cells(plan: SweepPlan, args):
    """One :class:`kickctl.study.Cell` per row: its regimen file and its overrides."""
    from kickctl.study import Cell

    cells = []
    for v in plan.rows:
        grid = _pairs_of(v.sets + (v.analytic_sets if args.backend == "analytic" else ()))
        cells.append(Cell(regimen(v.regimen), tuple(grid.items()), v.key))
    return cells


def plan_study(plan: SweepPlan, args):
    """The plan as a :class:`kickctl.study.Study`: its cells, root seed, episodes, the sweep-wide sets."""
    from kickctl.study import Study

    return Study(tuple(plan_cells(plan, args)), seed=plan.seed, episodes=plan.episodes, backend=args.backend,
                 sets=tuple(sweep_sets(args)))


def timing(sweep) -> dict:
    """A sweep's wall times as its records give them: ``trained_by`` (cell -> seconds from the sweep's
    start to its run's end), ``train_wall`` (the last of them), ``eval_wall`` (the rest of the sweep's
    wall time: the evaluations after the training) and the sweep's ``jobs``; resumes included."""
    import datetime as dt

    from kickctl.runs import Run

    start = dt.datetime.fromisoformat(sweep.record["start"])
    trained_by = {}
    for c in sweep.record["cells"]:
        end = Run.open(sweep.path / c["run"]).info().get("end")
        if end:
            trained_by[c["name"]] = (dt.datetime.fromisoformat(end) - start).total_seconds()
    t_train = max(trained_by.values(), default=math.nan)
    return {"train_wall": t_train, "eval_wall": wall_seconds(sweep.path) - t_train, "trained_by": trained_by,
            "jobs": sweep.record.get("jobs", 1)}


def run_plan(plan: SweepPlan, args, log=None) -> dict:
    """Make sure the sweep of ``plan`` is finished under ``args.out``: run it, resume it, or reuse it by
    :func:`kickctl.study.run_study`'s rule (a folder made for other cells: FingerprintMismatch, nothing
    touched), then evaluate its stand cells at the paper's five points (those not yet evaluated).

    Returns ``{"sweep": Sweep, "how": "ran" | "resumed" | "reused", "paper": timing(sweep)}``.
    """
    from kickctl.executors import make_executor
    from kickctl.runs import RunError
    from kickctl.study import run_study
    from kickctl.training import StopFlag

    log = log or (lambda msg: None)
    study = plan_study(plan, args)
    path = args.out / plan.name
    name_of = {str(path / c.name): c.name for c in study.sweep_cells()}

    def progress(kind, key, payload) -> None:
        if kind == "finished":
            log(f"{plan.name}: {name_of[key[0]]} episode {key[1]:03d} {payload.get('status')} "
                f"({payload.get('trials_total')} trials)")

    with StopFlag() as stop:
        result = run_study(study, args.out, plan.name, jobs=args.jobs, progress=progress, should_stop=stop)
        if stop():
            raise RunError(f"stopped; resume with the same command (or kickctl sweep --resume {path})")
        with make_executor("local", jobs=args.jobs) as ex:
            points_evaluation(result.sweep, ex)
    if result.status not in ("completed", "failed"):
        raise RunError(f"{path}: the sweep ended {result.status}")
    return {"sweep": result.sweep, "how": result.how, "paper": timing(result.sweep)}


#: The paper's hardware evaluation (section 4.2): "kick the ball to the middle and each corner of
#: the goal". Our corners are taken STAND_CORNER_MARGIN inside the mouth: a ball whose centre
#: crossed at the mouth's very edge would be half outside it (radius 0.11 m), or under the ground.
STAND_CORNER_MARGIN = 0.2
#: Where the stand cells keep their 5-point evaluation, beside ``evaluation.json``.
POINTS_FILE = "evaluation-paper.json"


def stand_paper_points(task) -> list[tuple[float, float]]:
    """Middle and the four corners of the stand task's goal, STAND_CORNER_MARGIN inside."""
    g, m = task.goal, STAND_CORNER_MARGIN
    return [(0.0, g.height / 2)] + [(sy * (g.width / 2 - m), z) for z in (g.height - m, m) for sy in (1, -1)]


def points_evaluation(sweep, executor) -> int:
    """Evaluate every stand cell's episodes at the paper's five points (one kick each), through
    ``executor``; each written to the episode's :data:`POINTS_FILE`. Returns how many were evaluated."""
    from kickctl.io import jsonable
    from kickctl.regimen import EvaluationSpec, load_regimen
    from kickctl.runs import write_json_atomic
    from kickctl.tasks import task_of
    from kickctl.training import evaluation_jobs

    jobs = []
    for c in sweep.record["cells"]:
        run = sweep.cell_run(c)
        reg = load_regimen(run.regimen_yaml)
        if reg.task != "stand":
            continue
        spec = EvaluationSpec(mode="points", points=tuple(stand_paper_points(task_of(reg))), conditions=5,
                              seed=reg.evaluation.seed, tolerance=reg.evaluation.tolerance)
        todo = [i for i in range(run.episodes()) if not (run.episode_dir(i) / POINTS_FILE).is_file()]
        jobs += evaluation_jobs(run, reg.model_copy(update={"evaluation": spec}), episodes=todo)
    by_key = {job.key: job for job in jobs}
    done = []

    def write(key, res) -> None:  # as each ends: an interrupted report keeps those done
        if isinstance(res, dict):
            job = by_key[key]
            write_json_atomic(Path(job.run) / "episodes" / f"{job.episode:03d}" / POINTS_FILE, jsonable(res))
            done.append(key)

    if jobs:
        executor.evaluate(jobs, on_result=write)
    return len(done)


def sweep_commands(plan: SweepPlan, args) -> list[str]:
    """``kickctl sweep`` command lines that re-run the plan's rows by hand (same trials, cell for cell).

    The rows without overrides share one command; a row with overrides has its own, its
    overrides as single-valued ``--grid`` items.
    """
    cells = plan_cells(plan, args)
    tail = [f"--set {shlex.quote(s)}" for s in sweep_sets(args)] + [f"--episodes {plan.episodes}",
                                                                     f"--seed {plan.seed}"]
    if args.backend is not None:
        tail.append(f"--backend {args.backend}")
    tail += [f"--jobs {args.jobs}", "--out runs/by-hand"]
    plain = [c for c in cells if not c.overrides]
    groups = ([(plan.name, plain)] if plain else []) + [(f"{plan.name}-{c.name}", [c]) for c in cells if c.overrides]
    lines = []
    for name, group in groups:
        regs = [f"regimens/{Path(c.regimen).name}" for c in group]
        grid = [f"--grid {shlex.quote(f'{k}={v}')}" for c in group for k, v in c.overrides]
        lines.append(" ".join(["kickctl sweep", *regs, *grid, *tail, f"--name {name}"]))
    return lines


# ---------------------------------------------------------------------------
# gathering
# ---------------------------------------------------------------------------

def gather(v: Variant, plan: SweepPlan, sweep) -> dict:
    """Statistics of one row's run (kickctl.comparison) plus what the report's evidence needs."""
    from kickctl.comparison import evaluation_stats, run_stats, stage_stats
    from kickctl.regimen import load_regimen
    from kickctl.runs import Run

    cell = next(c for c in sweep.record["cells"] if c["name"] == v.key)
    run = Run.open(sweep.path / cell["run"])
    ev = evaluation_stats(run)
    pe = evaluation_stats(run, POINTS_FILE) if v.task == "stand" else None
    walls = [(run.episode_summary(i) or {}).get("wall_time") for i in range(run.episodes())]
    return {"variant": v, "plan": plan, "run": run, "regimen": load_regimen(run.regimen_yaml),
            "stats": run_stats(run), "stages": stage_stats(run), "kicks": ev["kicks"],
            "paper_eval": pe if pe and pe["episodes"] else None, "worker_time": float(sum(w for w in walls if w is not None))}


# ---------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------

def _sig(x: dict) -> str:
    return "-" if x.get("p") is None else ("yes" if x["p"] < 0.05 else "no")


def _minutes(seconds) -> str:
    return "-" if seconds is None or not math.isfinite(seconds) else f"{seconds / 60:.1f} min"


def main_table(results: list[dict]) -> list[str]:
    lines = ["| regimen | role | episodes | converged | trials to learn: mean ± s.e. | median [IQR] | "
             "per stage: mean (median) | demonstrations | eval mean error (m) | eval worst-case error (m) | "
             "eval success rate | training: worker time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s = r["stats"]
        m = s["metrics"]
        per_stage = "; ".join(f"{k} {d['mean']:.0f} ({d['median']:.0f})" for k, d in s["trials_by_stage"].items()
                              if d["n"])
        lines.append(
            f"| `{r['variant'].key}` | {r['variant'].role} | {s['episodes']} | {s['converged']}/{s['episodes']} | "
            f"{fmt_mean(m['trials_total'], 1, fixed=True)} | {fmt_median_iqr(m['trials_total'])} | {per_stage} | "
            f"{fmt_mean(m['demonstrations'], 2)} | {fmt_mean(m['mean_error'], 3)} | {fmt_mean(m['worst_error'], 3)} | "
            f"{fmt_mean(m['success_rate'], 2)} | {r['worker_time']:.0f} |")
    return lines


def _get(results, key):
    return next((r for r in results if r["variant"].key == key), None)


def _val(r, metric):
    return r["stats"]["metrics"][metric]["mean"] if r else None


def target_lines(heldout: list[dict], sweeps: dict[str, dict]) -> list[str]:
    """The issue's targets (:data:`PAPER`, :data:`STRETCH`), judged on the held-out rows; the sweep-time
    target on each rolling sweep."""
    def row(label, value, op, bound, unit="", unlearned=0, episodes=0):
        if value is None or not math.isfinite(value):
            return f"| {label} | {op} {bound:g}{unit} | - | not run |"
        ok = value <= bound if op == "<=" else value < bound
        if unlearned:   # an episode cut at the budget did not learn: the mean is a lower bound, never "met"
            ok = False
            label += f" ({unlearned} of {episodes} episodes stopped at the budget unlearned: the mean is a lower bound)"
        return f"| {label} | {op} {bound:g}{unit} | {value:.3g}{unit} | {'met' if ok else '**not met**'} |"

    def judged(prefix, key, bounds, task, points=True, strict=None):
        r = _get(heldout, key)
        pe = (r or {}).get("paper_eval") if points else None
        stand = task == "stand"
        strict = stand if strict is None else strict
        op_error = "<" if strict else "<="   # the paper: "under 10 cm" (stand), "0.35 m" (rolling)
        names = {"trials_total": "trials", "mean_error": "mean error", "worst_error": "mean worst case"}
        out, points = [], []
        for metric, bound in bounds:
            op, unit, where = ("<=", "", "") if metric == "trials_total" else (
                op_error, " m", " (30 random targets)" if stand else "")
            cut = r["stats"]["episodes"] - r["stats"]["converged"] if r and metric == "trials_total" else 0
            out.append(row(f"{prefix}`{key}` {names[metric]}{where}", _val(r, metric), op, bound, unit,
                           cut, r["stats"]["episodes"] if r else 0))
            if stand and points and metric != "trials_total":
                points.append(row(f"{prefix}`{key}` {names[metric]} (paper's 5 points)",
                                  pe["metrics"][metric]["mean"] if pe else None, op, bound, unit))
        return out + points

    lines = ["| target | bound | measured (mean over held-out episodes) | |", "|---|---|---|---|"]
    for task, keys in (("rolling", ("paper-4stage", "paper-4stage-improved", "one-stage-improved", "one-stage-gp",
                                    "paper-4stage-gp")),
                       ("stand", ("stand-kick-noisy", "stand-kick-noisy-improved", "stand-kick-noisy-gp"))):
        bounds = [(m, PAPER[task]["trials" if m == "trials_total" else m])
                  for m in ("trials_total", "mean_error", "worst_error")]
        for key in keys:
            lines += judged("", key, bounds, task)
    # issue 6: "the whole 100-episode rolling-task sweep runs in under 20 minutes" on this machine:
    # each rolling sweep (the as-specified and both improved regimens), trained and evaluated
    for name in ("rolling", "heldout-rolling"):
        if (s := sweeps.get(name)) is not None:
            rec = s["sweep"].record
            t = s["paper"].get("train_wall", math.nan) + s["paper"].get("eval_wall", math.nan)
            lines.append(row(f"sweep `{name}` ({len(rec['cells'])} regimen(s) x {rec['episodes']} episodes), "
                             "train + evaluate (wall)", t / 60, "<", 20, " min"))
    for task, keys in (("rolling", ("paper-4stage-improved", "one-stage-improved", "one-stage-gp")),
                       ("stand", ("stand-kick-noisy-improved", "stand-kick-noisy-gp"))):
        for key in keys:
            lines += judged("stretch: ", key, [("trials_total", STRETCH[task]["trials"]),
                                               ("mean_error", STRETCH[task]["mean_error"])], task)
    for key, bounds in DEFAULT_TARGETS.items():   # issue 20: "<= 1.5 cm", so not strict
        v = next(v for v in VARIANTS if v.key == key)
        lines += judged("default: ", key, list(bounds.items()), v.task, points=False, strict=False)
    return lines


def stand_paper_lines(results: list[dict]) -> list[str]:
    """The stand task judged as the paper judged it: the middle and four corners of the goal."""
    rows = [r for r in results if r.get("paper_eval")]
    if not rows:
        return []
    lines = ["| regimen | seed | episodes | mean error (m) | worst-case error (m) | success rate | "
             "infeasible per episode |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        pe = r["paper_eval"]["metrics"]
        lines.append(f"| `{r['variant'].key}` | {r['plan'].seed} | {pe['mean_error']['n']} | "
                     f"{fmt_mean(pe['mean_error'], 2)} | {fmt_mean(pe['worst_error'], 2)} | {fmt_mean(pe['success_rate'], 2)} | "
                     f"{fmt_mean(pe['n_infeasible'], 2)} |")
    return lines


#: Neighbouring rows of the seed-0 table (the ladder: one change at a time) and the ablations.
TUNED_PAIRS = [
    ("paper-4stage", "no-decomposition", "decomposition vs one 4-D stage"),
    ("paper-4stage", "no-randomness", "randomness (eta, mu) vs none"),
    ("paper-4stage", "zero-beat", "directed random vs zero-beat"),
    ("paper-4stage", "paper-4stage-improved", "as specified vs improved"),
    ("paper-4stage", "ladder-h", "all h vs each stage's own h"),
    ("ladder-h", "ladder-h-x0", "stages 3-4 blind to x0 vs seeing it"),
    ("ladder-h-x0", "ladder-4-walk", "ladder-h-x0 vs walk step, mu, tolerances"),
    ("ladder-4-walk", "paper-4stage-improved", "four stages: uniform vs spread goals + >= 10 neighbours"),
    ("no-decomposition", "ladder-one-walk", "one stage: walk step, tolerance, prowess 10"),
    ("ladder-one-walk", "ladder-one-spread", "one stage: spread goals"),
    ("ladder-one-spread", "one-stage-improved", "one stage: fits of >= 10 neighbours"),
    ("paper-4stage-improved", "one-stage-improved", "improved: four stages vs one"),
    ("no-decomposition", "one-stage-improved", "one stage: as shipped vs improved"),
    ("stand-kick", "stand-kick-noisy", "stand: tracker noise off vs on"),
    ("stand-kick-noisy", "ladder-stand-walk", "stand, noisy: walk step"),
    ("ladder-stand-walk", "ladder-stand-demos", "stand, noisy: loft-spanning demonstrations"),
    ("ladder-stand-demos", "stand-kick-noisy-improved", "stand, noisy: prowess 5 vs 8"),
    ("stand-kick-noisy", "stand-kick-noisy-improved", "stand, noisy: as specified vs improved"),
] + [
    ("one-stage-improved", "one-stage-gp", "one stage: LWR (improved) vs the default GP"),
    ("paper-4stage-improved", "paper-4stage-gp", f"four stages: LWR (improved) vs GP (budget {STAGED_GP_BUDGET})"),
    ("paper-4stage-gp", "one-stage-gp", "GP: four stages vs one"),
    ("stand-kick-noisy-improved", "stand-kick-noisy-gp", "stand, noisy: LWR (improved) vs the default GP"),
]
#: The same comparisons of the improved regimens and of the default learner on the held-out seed.
HELDOUT_PAIRS = [
    ("paper-4stage", "paper-4stage-improved", "as specified vs improved"),
    ("paper-4stage-improved", "one-stage-improved", "improved: four stages vs one"),
    ("paper-4stage", "one-stage-improved", "as specified vs one stage improved"),
    ("stand-kick-noisy", "stand-kick-noisy-improved", "stand, noisy: as specified vs improved"),
] + TUNED_PAIRS[-4:]


def _test_row(ra: dict, rb: dict, what: str, a: str, b: str) -> str:
    from kickctl.comparison import pair_test

    tests = pair_test(ra["stats"]["per_episode"], rb["stats"]["per_episode"])
    t, e = tests["trials_total"], tests["mean_error"]
    return (f"| {what} | `{a}` | `{b}` | {_val(ra, 'trials_total'):.0f} / {_val(rb, 'trials_total'):.0f} | "
            f"{ra['stats']['converged']}/{ra['stats']['episodes']} / "
            f"{rb['stats']['converged']}/{rb['stats']['episodes']} | {fmt_p(t)} | "
            f"{_val(ra, 'mean_error'):.3g} / {_val(rb, 'mean_error'):.3g} | {fmt_p(e)} | {_sig(t)}, {_sig(e)} |")


_TEST_HEAD = ["| comparison | a | b | trials a / b (mean) | converged a / b | p (trials) | "
              "mean error a / b (m) | p (mean error) | significant at 0.05: trials, error |",
              "|---|---|---|---|---|---|---|---|---|"]


def tests_lines(results: list[dict], pairs) -> list[str]:
    """Rank tests of the ``(a, b, what)`` pairs whose rows both ran (nothing when none did)."""
    rows = [_test_row(_get(results, a), _get(results, b), what, a, b) for a, b, what in pairs
            if _get(results, a) is not None and _get(results, b) is not None]
    return _TEST_HEAD + rows if rows else ["(no pair of these rows ran)"]


def seed_lines(tuned: list[dict], heldout: list[dict]) -> list[str]:
    """Each held-out row against the same regimen on the tuning seed: does the tuning carry over?"""
    rows = [_test_row(rt, rh, f"`{rh['variant'].key}`: seed {rt['plan'].seed} vs held-out seed "
                                f"{rh['plan'].seed}", rh["variant"].key, rh["variant"].key)
            for rh in heldout if (rt := _get(tuned, rh["variant"].key)) is not None]
    return _TEST_HEAD + rows if rows else ["(no row ran on both seeds)"]


def claims_lines(tuned: list[dict], heldout: list[dict]) -> list[str]:
    """The paper's two claims the ablations test (seed 0, where the ablations ran), and the comparison
    of the improved regimens judged on the held-out seed."""
    def conv(r):
        return f"{r['stats']['converged']}/{r['stats']['episodes']} converged"

    from kickctl.comparison import pair_test

    def p(a, b, metric="trials_total"):
        return fmt_p(pair_test(a["stats"]["per_episode"], b["stats"]["per_episode"])[metric])

    lines = []
    spec, nd = _get(tuned, "paper-4stage"), _get(tuned, "no-decomposition")
    imp, one = _get(heldout, "paper-4stage-improved"), _get(heldout, "one-stage-improved")
    if spec and nd:
        holds = _val(spec, "trials_total") < _val(nd, "trials_total")
        lines.append(
            f"* *Decomposition needs fewer trials than one 4-D stage*: **{'holds' if holds else 'does not hold'} "
            f"on our scene**. As specified (seed {spec['plan'].seed}), four stages took "
            f"{_val(spec, 'trials_total'):.0f} trials on average ({conv(spec)}, mean error "
            f"{_val(spec, 'mean_error'):.2f} m) against {_val(nd, 'trials_total'):.0f} for one 4-D stage "
            f"({conv(nd)}, mean error {_val(nd, 'mean_error'):.2f} m; Mann-Whitney p = {p(spec, nd)} on trials).")
        if imp and one:
            holds2 = _val(imp, "trials_total") < _val(one, "trials_total")
            lines.append(
                f"  Improved, on the held-out seed {imp['plan'].seed}, the two compare "
                f"{'the same way' if holds2 == holds else 'the other way'} "
                f"({'four stages fewer' if holds2 else 'one stage fewer'}): "
                f"{_val(imp, 'trials_total'):.0f} trials and {_val(imp, 'mean_error'):.2f} m for four stages, "
                f"{_val(one, 'trials_total'):.0f} trials and {_val(one, 'mean_error'):.2f} m for one "
                f"(p = {p(imp, one)} on trials, {p(imp, one, 'mean_error')} on mean error). "
                "Why, as far as these runs show: one stage starts from the backend's five demonstrations, "
                "which already span speed at angle 0, and learns the whole map at the tolerance it is judged "
                "on; the four stages each stop at prowess 1-5 on a projection and pass on what they did not "
                "learn (the per-stage table below: the height and width stages spend most trials, and give up "
                "goals the projections make unreachable).")
    nr, zb = _get(tuned, "no-randomness"), _get(tuned, "zero-beat")
    if spec and nr:
        better = (spec["stats"]["converged"] / spec["stats"]["episodes"] > nr["stats"]["converged"] / nr["stats"]["episodes"]
                  or _val(spec, "trials_total") < _val(nr, "trials_total"))
        zb_better = zb is not None and _val(zb, "trials_total") < _val(spec, "trials_total")
        verdict = ("does not hold" if not better else
                   "holds against eta = mu = 0, but zero-beat learning converges in fewer trials than both" if zb_better
                   else "holds")
        lines.append(
            f"* *Randomness helps convergence*: **{verdict} on our scene**. "
            f"With eta = mu = 0.02: {conv(spec)}, {_val(spec, 'trials_total'):.0f} trials; with eta = mu = 0: "
            f"{conv(nr)}, {_val(nr, 'trials_total'):.0f} trials (p = {p(spec, nr)})."
            + (f" Zero-beat learning (no practice points at all): {conv(zb)}, {_val(zb, 'trials_total'):.0f} "
               f"trials, mean error {_val(zb, 'mean_error'):.2f} m (p = {p(spec, zb)} against directed random)."
               if zb else "")
            + " As specified, every rolling variant spends most of its budget in the height and width stages, so "
              "these comparisons are between regimens that mostly do not converge; read them with the "
              "converged counts.")
    return lines


#: Each default-learner row and the LWR row it replaces (same regimen otherwise).
DEFAULT_AGAINST = (("one-stage-gp", "one-stage-improved"), ("paper-4stage-gp", "paper-4stage-improved"),
                   ("stand-kick-noisy-gp", "stand-kick-noisy-improved"))


def default_lines(tuned: list[dict], heldout: list[dict]) -> list[str]:
    """The default learner against the LWR regimen it replaces, on each seed: trials, errors, p-values
    and the paper's figures, one bullet per row and seed that ran."""
    from kickctl.comparison import pair_test, rank_test

    lines = []
    for gp_key, lwr_key in DEFAULT_AGAINST:
        for results in (heldout, tuned):
            g, lw = _get(results, gp_key), _get(results, lwr_key)
            if g is None or lw is None:
                continue
            a, b = lw["stats"]["per_episode"], g["stats"]["per_episode"]
            tests = pair_test(a, b) | {"worst_error": rank_test([r["worst_error"] for r in a],
                                                                [r["worst_error"] for r in b])}
            task = g["variant"].task
            unit, scale = (" cm", 100) if task == "stand" else (" m", 1)

            def err(r, metric):
                return f"{scale * _val(r, metric):.3g}{unit}"

            fewer = _val(g, "trials_total") < _val(lw, "trials_total")
            smaller = _val(g, "mean_error") < _val(lw, "mean_error")
            ref = PAPER[task]
            n_g, n_l = g["stats"]["episodes"], lw["stats"]["episodes"]
            paper_met = (g["stats"]["converged"] == n_g and _val(g, "trials_total") <= ref["trials"]
                         and _val(g, "mean_error") <= ref["mean_error"] and _val(g, "worst_error") <= ref["worst_error"])
            count = f"{n_g} episodes each" if n_g == n_l else f"{n_g} against {n_l} episodes"
            cut = (f"; an unconverged episode counts its {g['regimen'].budget}-trial budget, so its trials are "
                   "a lower bound" if g["stats"]["converged"] < n_g else "")
            lines.append(
                f"* `{gp_key}` against `{lwr_key}`, seed {g['plan'].seed} ({count}): "
                f"**{_val(g, 'trials_total'):.1f} against {_val(lw, 'trials_total'):.1f} trials** "
                f"({'fewer' if fewer else 'more'}, p = {fmt_p(tests['trials_total'])}; converged "
                f"{g['stats']['converged']}/{n_g} against "
                f"{lw['stats']['converged']}/{n_l}{cut}), **mean error {err(g, 'mean_error')} against "
                f"{err(lw, 'mean_error')}** ({'smaller' if smaller else 'larger'}, p = {fmt_p(tests['mean_error'])}), "
                f"mean worst case {err(g, 'worst_error')} against {err(lw, 'worst_error')} "
                f"(p = {fmt_p(tests['worst_error'])}). Against the paper's {ref['trials']} trials, "
                f"{scale * ref['mean_error']:g}{unit} and {scale * ref['worst_error']:g}{unit}: "
                f"{'all three met' if paper_met else '**not all met**'}.")
    return lines


def spending_lines(tuned: list[dict], heldout: list[dict]) -> list[str]:
    """Where the one-stage rows' trials went, goal by goal (:func:`kickctl.comparison.trial_spending`, mean
    over episodes), beside the least any episode of the row can take: its demonstrations and
    ``prowess`` fresh goals in a row, each reached at the first attempt."""
    from kickctl.comparison import trial_spending

    keys = [k for pair in DEFAULT_AGAINST for k in pair[::-1]]
    lines = ["| regimen | seed | trials | least possible (demonstrations + prowess) | demonstrations | fresh goals | "
             "first attempts within tolerance | more trials at goals reached | trials at goals never reached |",
             "|---|---|---|---|---|---|---|---|---|"]
    for results in (heldout, tuned):
        for key in keys:
            r = _get(results, key)
            if r is None:
                continue
            run = r["run"]
            stages = r["regimen"].stages
            if len(stages) != 1:
                continue
            per = [trial_spending(run.trials(i)) for i in range(run.episodes())]
            mean = {k: float(np.mean([x[k] for x in per])) for k in per[0]}
            lines.append(f"| `{key}` | {r['plan'].seed} | {mean['trials']:.1f} | "
                         f"{mean['demos'] + stages[0].prowess:.0f} | {mean['demos']:.3g} | {mean['fresh']:.3g} | "
                         f"{mean['first_ok'] / max(mean['fresh'], 1e-12):.0%} | {mean['reached_more']:.3g} | "
                         f"{mean['given_up']:.3g} ({mean['given_up'] / mean['trials']:.0%}) |")
    return lines if len(lines) > 2 else []


def stage_evidence(results: list[dict]) -> list[str]:
    lines = ["| regimen | seed | stage | trials: mean (median) | share of the episode's trials | "
             "goals given up per episode | limit cycles per episode |", "|---|---|---|---|---|---|---|"]
    for r in results:
        tot = r["stats"]["metrics"]["trials_total"]["mean"] or 1
        for name, d in r["stages"].items():
            t = d["trials"]
            if not t["n"]:
                continue
            lines.append(f"| `{r['variant'].key}` | {r['plan'].seed} | {name} | {t['mean']:.0f} ({t['median']:.0f}) | "
                         f"{t['mean'] / tot:.0%} | {fmt_mean(d['goals_failed'], 3)} | {fmt_mean(d['limit_cycles'], 3)} |")
    return lines


def sweep_lines(plans: list[SweepPlan], sweeps: dict[str, dict], results: list[dict], args) -> list[str]:
    """What ran: one line per sweep (seed, cells, wall times, trials per second) and the commands."""
    lines = ["| sweep | root seed | cells x episodes | status | resumed | training wall | evaluation wall | "
             "training trials | trials/s | cells trained by (min after the start) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for plan in plans:
        s = sweeps[plan.name]
        rec, pp = s["sweep"].record, s["paper"]
        n = sum(sum(x["trials_total"] or 0 for x in r["stats"]["per_episode"]) for r in results if r["plan"] is plan)
        tw = pp.get("train_wall", math.nan)
        rate = (f"{n / tw:.0f} ({1000 * tw * pp.get('jobs', 1) / n:.1f} ms per trial per worker)"
                if n and tw and math.isfinite(tw) and tw > 0 else "-")
        by = ", ".join(f"{k} {v / 60:.1f}" for k, v in sorted(pp.get("trained_by", {}).items(), key=lambda kv: kv[1]))
        resumed = len(rec.get("resumed", []))
        lines.append(f"| `{plan.name}` | {plan.seed} | {len(rec['cells'])} x {rec['episodes']} | {s['sweep'].status()} | "
                     f"{f'{resumed} time(s)' if resumed else 'no'} | "
                     f"{_minutes(tw)} | {_minutes(pp.get('eval_wall'))} | {n} | {rate} | {by or '-'} |")
    lines += ["", "Each row re-runs by hand with the same trials (from the repository's root; compare with "
              "`kickctl compare-runs runs/by-hand/NAME`):", "", "```"]
    for plan in plans:
        lines += sweep_commands(plan, args)
    lines += ["```"]
    return lines


def kick_bins(results: list[dict]) -> list[str]:
    """Where the evaluation error is: by incoming angle and speed (rolling) and by target height."""
    lines = []
    for r in results:
        task = r["variant"].task
        kicks = [c for c in r["kicks"]]
        if not kicks:
            continue
        err = np.array([c["error"] if c.get("error") is not None else np.nan for c in kicks], float)
        feas = np.array([bool(c.get("feasible")) for c in kicks])
        z = np.array([c["target"][1] for c in kicks])
        y = np.array([c["target"][0] for c in kicks])
        cells = []
        if task == "rolling":
            ang = np.array([c["x0"][1] for c in kicks])
            spd = np.array([c["x0"][0] for c in kicks])
            groups = [("angle < -0.26 (from behind)", ang < -0.26), ("abs(angle) <= 0.26", np.abs(ang) <= 0.26),
                      ("angle > 0.26 (from the goal side)", ang > 0.26), ("speed < 2", spd < 2),
                      ("speed > 3", spd > 3), ("z < 0.5", z < 0.5), ("z > 1.9", z > 1.9),
                      ("abs(y) > 3", np.abs(y) > 3)]
        else:
            groups = [("z < 0.15", z < 0.15), ("0.15 <= z <= 0.85", (z >= 0.15) & (z <= 0.85)),
                      ("z > 0.85", z > 0.85), ("abs(y) > 0.8", np.abs(y) > 0.8)]
        groups = [("all", np.ones(len(kicks), bool))] + groups
        for label, m in groups:
            if m.sum() == 0:
                continue
            e = err[m & feas]
            cells.append((label, int(m.sum()), float(np.nanmedian(e)) if e.size else math.nan,
                          float(np.nanmean(e)) if e.size else math.nan, float(1 - feas[m].mean())))
        lines.append(f"`{r['variant'].key}` ({len(kicks)} evaluation kicks over {r['stats']['episodes']} episodes):")
        lines.append("")
        lines.append("| kicks where | n | median error (m) | mean error (m) | infeasible |")
        lines.append("|---|---|---|---|---|")
        for label, n, med, mean, inf in cells:
            lines.append(f"| {label} | {n} | {med:.3f} | {mean:.3f} | {inf:.1%} |")
        lines.append("")
    return lines


def sensitivity(backend_name: str | None, task_name: str = "rolling") -> list[str]:
    """Central differences of the goal-plane crossing in each h component around the nominal kick.

    Shows which h components move which outcome (and which move none): the evidence behind each
    stage's ``h:`` in the improved regimen. A component whose +step and -step both move z the same
    way sits at an extremum (its local linear fit is flat, so regressing on it learns noise).
    """
    from kickctl.backends import make_backend

    be = make_backend(backend_name or "pybullet", task_name)
    try:
        hs = be.h_space
        h0 = np.array(hs.nominal, float)
        span = hs.high - hs.low
        lines = [f"Crossing change (m) for a step of ±1% of each h component's range around the nominal kick "
                 f"({be.name} backend, {task_name} task); the lateral y then height z:", "",
                 "| x0 (speed, angle) | " + " | ".join(f"{n} +1%: dy, dz | {n} -1%: dy, dz" for n in hs.names) + " |",
                 "|---|" + "---|---|" * hs.dim]
        x0s = [(2.5, 0.0), (1.5, 0.4), (3.5, -0.4)] if task_name == "rolling" else [()]
        for x0 in x0s:
            x = np.array(x0, float)
            base = be.trial(x, h0).crossing
            cells = []
            for j in range(hs.dim):
                for sgn in (1, -1):
                    h = h0.copy()
                    h[j] += sgn * 0.01 * span[j]
                    o = be.trial(x, hs.clip(h))
                    d = o.crossing - base
                    cells.append(f"{d[0]:+.3f}, {d[1]:+.3f}" if o.feasible else str(o.reason))
            lines.append(f"| {x0} | " + " | ".join(cells) + " |")
        return lines
    finally:
        be.close()


def _evaluation_text() -> str:
    from kickctl.regimen import load_regimen

    parts = []
    for name, path in (("rolling", "regimens/paper-4stage.yaml"), ("stand", "regimens/stand-kick.yaml")):
        ev = load_regimen(regimen(path)).evaluation
        parts.append(f"{name}: {ev.conditions} {ev.mode} conditions over the x0 range and the goal mouth "
                     f"kept {ev.margin:g} m inside its edges, success within {ev.tolerance:g} m, "
                     f"seed {ev.seed}")
    return "; ".join(parts)


def profile_lines(backend_name: str | None, trials: int = 400) -> list[str]:
    """Where one training episode's time goes: cProfile of paper-4stage (as specified) for ``trials``
    trials, split into physics steps, the rest of the contact phase, the flight and the learner."""
    import cProfile
    import pstats

    from kickctl.backends import make_backend
    from kickctl.regimen import load_regimen
    from kickctl.training.episode import train_episode

    reg = load_regimen(regimen("paper-4stage.yaml"), [f"budget={trials}"])
    be = make_backend(backend_name or reg.backend, reg.task)
    try:
        prof = cProfile.Profile()
        prof.enable()
        res = train_episode(reg, be, np.random.SeedSequence(reg.seed).spawn(1)[0])
        prof.disable()
    finally:
        be.close()
    st = pstats.Stats(prof).stats   # {(file, line, name): (cc, nc, tottime, cumtime, callers)}

    def cum(name: str, file_part: str = "") -> tuple[float, int]:
        hits = [(v[3], v[1]) for k, v in st.items() if k[2] == name and file_part in k[0]]
        return (sum(h[0] for h in hits), sum(h[1] for h in hits)) if hits else (0.0, 0)

    total = cum("train_episode", "episode.py")[0]
    trial = cum("trial", "backend.py")[0] or cum("trial", "analytic.py")[0]
    step, n_steps = cum("<built-in method pybullet.stepSimulation>")
    flight = cum("fly_bounce_roll", "flight.py")[0]
    execute = cum("execute", "pybullet/trial.py")[0]
    learner = cum("predict", "memory.py")[0]
    n = res.trials_total
    if total <= 0 or n == 0:
        return []
    rows = [("the whole episode", total), ("backend trials", trial),
            ("  physics steps (stepSimulation)", step),
            ("  contact phase, Python around the steps (torque control, state reads)", max(execute - step - flight, 0.0)
             if execute else 0.0),
            ("  flight after the ball leaves the foot (RK4, flight.fly_bounce_roll)", flight),
            ("learner (memory.predict: neighbours, PRESS, local fits)", learner)]
    lines = [f"cProfile of one as-specified `paper-4stage` episode of {n} trials on the {be.name} backend "
             f"(profiling slows Python code more than C code, so read shares, not absolute times); "
             f"{n_steps / n:.0f} physics steps per trial:", "",
             "| where | ms per trial | share of the episode |", "|---|---|---|"]
    for label, t in rows:
        lines.append(f"| {label} | {1000 * t / n:.2f} | {t / total:.0%} |")
    return lines


def figures_of(tuned: list[dict], heldout: list[dict], img: Path) -> dict[str, str]:
    """The report's figures (kickctl.plots), by caption key."""
    from kickctl.plots import box_figure, goals_figure, kicks_figure, learned_figure

    figures: dict[str, str] = {}

    def boxes(rows, task, name, title):
        refs = {"trials_total": PAPER[task]["trials"], "mean_error": PAPER[task]["mean_error"],
                "worst_error": PAPER[task]["worst_error"]}
        figures[name] = str(box_figure([r["run"] for r in rows], img / f"{name}.png",
                                       names=[r["variant"].key for r in rows], references=refs,
                                       reference_label="paper", title=title))

    for task, prefix in (("rolling", "rolling"), ("stand", "stand")):
        rows = [r for r in tuned if r["variant"].task == task]
        if rows:
            boxes(rows, task, f"{prefix}-box", f"{task} task, seed {rows[0]['plan'].seed}")
            figures[f"{prefix}-curves"] = str(learned_figure(
                [r["run"] for r in rows], img / f"{prefix}-curves.png", names=[r["variant"].key for r in rows],
                reference=PAPER[task]["trials"], reference_label="paper's mean", title=f"{task} task"))
        rows = [r for r in heldout if r["variant"].task == task]
        if rows:
            boxes(rows, task, f"heldout-{prefix}-box", f"{task} task, held-out seed {rows[0]['plan'].seed}")
    for key in ("paper-4stage-improved", "paper-4stage", "one-stage-improved", "one-stage-gp",
                "stand-kick-noisy-improved", "stand-kick-noisy-gp"):
        r = _get(tuned, key)
        if r is not None and (p := kicks_figure(r["run"], img / f"{key}-goal.png", name=key)) is not None:
            figures[f"{key}-goal"] = str(p)
    r = _get(tuned, "paper-4stage-improved")
    if r is not None and (p := goals_figure(r["run"], 0, img / "paper-4stage-improved-training.png")):
        figures["paper-4stage-improved-training"] = str(p)
    return figures


CAPTIONS = (
    ("rolling-box", "Rolling task, seed 0: trials to learn and evaluation errors per episode (red: the paper's mean)."),
    ("heldout-rolling-box", "The same for the held-out seed's rolling rows."),
    ("rolling-curves", "Rolling task, seed 0: fraction of episodes that have learned every stage by trial t."),
    ("paper-4stage-improved-goal", "Rolling task, improved regimen (seed 0): Figure-1-style view of the last stage "
                                   "(evaluation goals and where the ball crossed the goal plane, every episode)."),
    ("paper-4stage-goal", "The same for the as-specified regimen."),
    ("one-stage-improved-goal", "The same for the one-stage improved regimen."),
    ("one-stage-gp-goal", "The same for the rolling task's default (one stage, the GP forward model)."),
    ("paper-4stage-improved-training", "The paper's Figure 1 proper: the last stage's training goals (x) and "
                                       "the kicks at them (o), episode 0 of the improved four-stage regimen."),
    ("stand-box", "Stand task, seed 0: trials and errors per episode."),
    ("heldout-stand-box", "The same for the held-out seed's stand rows."),
    ("stand-curves", "Stand task, seed 0: learning curves."),
    ("stand-kick-noisy-improved-goal", "Stand task with tracker noise, improved regimen (seed 0): goals and crossings."),
    ("stand-kick-noisy-gp-goal", "The same for the stand task's default (the GP forward model)."),
)


def write_report(tuned: list[dict], heldout: list[dict], plans: list[SweepPlan], sweeps: dict[str, dict], args,
                 figures: dict[str, str], started: str, report: Path, sens: list[str]) -> str:
    """docs/results.md's text: templates/paper.md.j2 filled in."""
    rel = lambda p: os.path.relpath(p, report.parent)  # noqa: E731
    cmd = args.cmd
    results = tuned + heldout
    walls = [s["paper"].get("train_wall", math.nan) + s["paper"].get("eval_wall", math.nan) for s in sweeps.values()]
    stand_pts = stand_paper_lines(results)
    pts = ""
    if stand_pts:
        from kickctl.tasks import get_task

        pts = ", ".join(f"({y:g}, {z:g})" for y, z in stand_paper_points(get_task("stand")))
    imp = _get(tuned, "paper-4stage-improved")
    small = ""
    if imp and imp["stats"]["episodes"] > 8:
        rows = imp["stats"]["per_episode"]
        first = rows[:8]
        small = (f"* Small samples mislead: the first 8 episodes of `paper-4stage-improved` (the ones the "
                 f"experiments saw) took {np.mean([x['trials_total'] for x in first]):.0f} trials on average "
                 f"with mean error {np.mean([x['mean_error'] for x in first if x['mean_error'] is not None]):.2f} m; "
                 f"all {len(rows)} took {_val(imp, 'trials_total'):.0f} and {_val(imp, 'mean_error'):.2f} m. "
                 "The four-stage regimen's trial counts have a long tail (the IQR column), from goals the "
                 "height and width stages give up at their goal budget.")
    text = render(
        TEMPLATES / "paper.md.j2", cmd=cmd.strip(), started=started, backend=args.backend or "each regimen’s own, pybullet",
        cores=os.cpu_count(), n_sweeps=len(plans), out=args.out, n_cells=sum(len(p.rows) for p in plans),
        jobs=args.jobs, wall=_minutes(sum(walls)),
        only=", ".join(f"`{k}`" for k in args.only) if args.only else "",
        left=", ".join(f"`{v.key}`" for v in VARIANTS if v.key not in (args.only or ())) or "none",
        tuning_seed=TUNING_SEED, heldout_seed=args.heldout_seed,
        episodes=", ".join(f"`{r['variant'].key}` {r['stats']['episodes']}" for r in tuned),
        episodes_rolling=args.episodes_rolling, episodes_ablation=args.episodes_ablation,
        episodes_stand=args.episodes_stand, episodes_heldout=args.episodes_heldout, evaluation=_evaluation_text(),
        tuned_table=main_table(tuned), heldout_table=main_table(heldout) if heldout else [],
        rows="; ".join(f"`{r['variant'].key}` ({Path(r['variant'].regimen).name}) {r['variant'].note}" for r in tuned),
        paper_trials=PAPER["rolling"]["trials"], stand_points=stand_pts, corner_margin=STAND_CORNER_MARGIN,
        points=pts, targets=target_lines(heldout, sweeps), tuned_tests=tests_lines(tuned, TUNED_PAIRS),
        heldout_tests=tests_lines(heldout, HELDOUT_PAIRS) if heldout else [],
        seed_tests=seed_lines(tuned, heldout) if heldout else [], what_ran=sweep_lines(plans, sweeps, results, args),
        figures=[(rel(figures[key]), cap) for key, cap in CAPTIONS if key in figures],
        claims=claims_lines(tuned, heldout), defaults=default_lines(tuned, heldout),
        spending=spending_lines(tuned, heldout),
        staged_gp_budget=STAGED_GP_BUDGET, stages=stage_evidence(results), sensitivity=sens,
        kick_bins=kick_bins(tuned), small_samples=small)
    return text


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------

def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


#: ``quick``: the smoke run's sizes (analytic backend unless one is given, 2 episodes a regimen).
QUICK = {"episodes_rolling": 2, "episodes_ablation": 2, "episodes_stand": 2, "episodes_heldout": 2}


def arguments(out: Path, *, jobs: int = 2, **options) -> argparse.Namespace:
    """The options of a run of the report, as the functions of this module read them: ``options`` (the
    keyword arguments of :func:`run`) over their defaults, ``quick`` applied, and ``cmd``, the ``kickctl
    study run`` command that makes the same report. Unknown options or rows: UsageError."""
    defaults = {k: p.default for k, p in inspect.signature(run).parameters.items()
                if p.kind is inspect.Parameter.KEYWORD_ONLY and k not in ("jobs", "doc", "log")}
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise UsageError(f"paper: no option {', '.join(unknown)} (expected some of {', '.join(defaults)})")
    args = argparse.Namespace(**{**defaults, **options}, jobs=jobs, out=Path(out))
    args.only = list(args.only) if args.only else None
    args.cmd = command(NAME, jobs=jobs, out=out, **{k: v for k, v in vars(args).items()
                                                     if k in defaults and v != defaults[k]})
    unknown = sorted(set(args.only or ()) - {v.key for v in VARIANTS})
    if unknown:
        raise UsageError(f"only: no such variant {', '.join(unknown)} (expected some of "
                         f"{', '.join(v.key for v in VARIANTS)})")
    if args.quick:
        args.backend = args.backend or "analytic"
        for key, n in QUICK.items():
            setattr(args, key, min(getattr(args, key), n))
    return args


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, episodes_rolling: int = 100,
        episodes_ablation: int = 10, episodes_heldout: int = 20, episodes_stand: int = 20,
        heldout_seed: int = REPORT_HELDOUT_SEED, backend: str | None = None, only: list[str] | None = None,
        quick: bool = False) -> Path:
    """Run or reuse the report's sweeps under ``out`` and write the report (default ``out/results.md``, its
    figures in ``img/results/`` beside it). ``only``: just these rows (:data:`VARIANTS` keys); ``quick``: the
    smoke run (:data:`QUICK`, :data:`QUICK_SETS`, the analytic backend unless ``backend`` says)."""
    args = arguments(out, jobs=jobs, episodes_rolling=episodes_rolling, episodes_ablation=episodes_ablation,
                     episodes_heldout=episodes_heldout, episodes_stand=episodes_stand, heldout_seed=heldout_seed,
                     backend=backend, only=only, quick=quick)
    doc = Path(doc) if doc is not None else Path(out) / DOC
    img = doc.parent / "img" / "results"
    args.out.mkdir(parents=True, exist_ok=True)
    img.mkdir(parents=True, exist_ok=True)
    log = log or stderr_log()

    plans = sweep_plans(args)
    sweeps, tuned, heldout = {}, [], []
    for plan in plans:
        log(f"sweep {plan.name}: {len(plan.rows)} cell(s) x {plan.episodes} episode(s), seed {plan.seed}")
        sweeps[plan.name] = s = run_plan(plan, args, log)
        log(f"sweep {plan.name}: {s['how']}")
        (heldout if plan.heldout else tuned).extend(gather(v, plan, s["sweep"]) for v in plan.rows)
    order = {v.key: i for i, v in enumerate(VARIANTS)}
    tuned.sort(key=lambda r: order[r["variant"].key])
    heldout.sort(key=lambda r: order[r["variant"].key])
    figures = figures_of(tuned, heldout, img)
    roll = any(r["variant"].task == "rolling" for r in tuned + heldout)
    sens = sensitivity(args.backend) if roll else []
    try:
        prof = profile_lines(args.backend, 60 if args.quick else 400) if roll else []
    except Exception as e:  # a profile is never worth losing the report over
        prof = [f"(profile failed: {type(e).__name__}: {e})"]
    sens = sens + ([""] + ["### Where a trial's time goes", ""] + prof if prof else [])
    started = stamp(s["sweep"] for s in sweeps.values())
    return write_doc(write_report(tuned, heldout, plans, sweeps, args, figures, started, doc, sens), doc, out, DOC)
