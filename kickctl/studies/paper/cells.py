"""The paper study's cells: the report's rows (:data:`VARIANTS`), the sweeps that hold them, and what is
gathered from each row's run, with the paper's figures and the targets they are judged against."""

from __future__ import annotations

import math
import shlex
from dataclasses import dataclass, field
from pathlib import Path

from kickctl.study.common import regimen, wall_seconds

__all__ = ["PAPER", "STRETCH", "DEFAULT_TARGETS", "TUNING_SEED", "STAGED_GP_BUDGET", "REPORT_HELDOUT_SEED",
           "QUICK_SETS", "Variant", "VARIANTS", "HELDOUT", "SweepPlan", "sweep_plans", "sweep_sets", "plan_cells",
           "plan_study", "timing", "run_plan", "STAND_CORNER_MARGIN", "POINTS_FILE", "stand_paper_points",
           "points_evaluation", "sweep_commands", "gather"]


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
