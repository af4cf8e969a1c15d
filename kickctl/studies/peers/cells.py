"""The peers study's cells: the tasks and methods compared, the cells and studies that run them (the
held-out defaults among them), what is gathered from each, and the candidate options the tuning runs."""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kickctl.study.common import flow as _flow, regimen

__all__ = ["CHECKPOINTS", "CREPS_CHECKPOINTS", "TABLE_AT", "EPISODES", "CREPS_EPISODES", "CREPS_BUDGET",
           "GPREPS_EPISODES", "BOTORCH_EPISODES", "REPORT_SEED", "TUNING_SEED", "HELDOUT_TASKS", "TaskDef", "TASKS",
           "DEMO_ALLOWANCE", "GP_INVERSE", "GP_FORWARD", "CREPS", "BOTORCH", "GPREPS", "GP_FORWARD_VW10",
           "DEFAULT_ROLLING_STAGE", "TUNED",
           "Method", "METHODS", "creps_stages", "gpreps_stages", "tuned", "cell_grid", "run_cells", "study_of",
           "cells_for", "gather", "at_checkpoint", "creps_at", "last_trial", "censored_median", "to_levels",
           "heldout_cells", "TUNE"]


#: Trial counts of the learning curves (demonstrations included), and those C-REPS adds.
CHECKPOINTS = (10, 15, 25, 35, 50, 75, 100, 150, 200, 300, 400)
CREPS_CHECKPOINTS = CHECKPOINTS + (600, 1000, 1500, 2000, 3000, 4000, 5000)
#: The checkpoints of the tables.
TABLE_AT = (25, 50, 100, 200, 400)
#: Episodes of a 20-episode cell and of a C-REPS cell; a C-REPS episode's budget.
EPISODES, CREPS_EPISODES, CREPS_BUDGET = 20, 10, 5000
#: Episodes of a GPREPS and of a BoTorch cell (each a study of its own, on the first seeds of the others').
#: GPREPS refits its forward model and runs two policy updates on 500 artificial rollouts after every real
#: one, about 0.35 s a trial on PyBullet here, and its episodes run the whole 400-trial budget: 20 episodes of
#: both tasks would be 1.5 hours of both cores. BoTorch's acquisition optimisation costs 0.5-0.8 s per trial
#: and as much per evaluation condition at every checkpoint (4 episodes of both tasks took 8 minutes of the 2 cores).
GPREPS_EPISODES, BOTORCH_EPISODES = 10, 4
#: The report's root seed (used to choose no setting) and the tuning runs' root seed.
REPORT_SEED, TUNING_SEED = 2027, 1000
#: The default regimens are checked on kickctl.study.common.HELDOUT_SEED, docs/results.md's held-out root seed
#: (it chose no setting, and neither the learner nor its options were picked on it), so its LWR rows are comparable.
#: The tasks whose default is checked on HELDOUT_SEED (those whose default regimen is not their LWR one).
HELDOUT_TASKS = ("rolling-1", "stand")


@dataclass(frozen=True)
class TaskDef:
    """One task of the report: our best regimen for it and the error levels to reach."""

    key: str
    label: str
    regimen: str
    levels: tuple[float, float]  # m
    #: overrides for the analytic backend (--quick), which has no tracker noise and other h names
    analytic_sets: tuple[tuple[str, str], ...] = ()
    #: the regimen kickctl ships as this task's default: ``regimen`` with the learner the report's
    #: evidence picked (section "The default learner per task" checks that it is that cell's regimen)
    default: str = ""
    #: the method (a METHODS key) whose cell ``default`` is
    default_method: str = "gp-forward"


TASKS = (
    TaskDef("stand", "stand task, tracker noise", "regimens/stand-kick-noisy-improved.yaml", (0.05, 0.03),
            (("backend_options", "{}"), ("demonstrations", "{source: backend}")),
            default="regimens/stand-kick-noisy-gp.yaml"),
    TaskDef("rolling-1", "rolling task, one stage", "regimens/one-stage-improved.yaml", (0.30, 0.15),
            default="regimens/one-stage-gp.yaml", default_method="gp-forward-vw10"),
    TaskDef("rolling-4", "rolling task, four stages", "regimens/paper-4stage-improved.yaml", (0.30, 0.15),
            (("stages.1.h", "[yaw, loft, swing_speed]"), ("stages.2.h", "[loft, swing_speed]")),
            default="regimens/paper-4stage-improved.yaml", default_method="lwr"),
)
#: Trials kept for the demonstrations when a C-REPS episode's batches are shared out.
DEMO_ALLOWANCE = 100

#: The peers' options, chosen by kickctl/studies/peers_tuning.py on root seed TUNING_SEED (docs/peers-tuning.md).
GP_INVERSE = {"kind": "gp-inverse"}
GP_FORWARD = {"kind": "gp-forward", "starts": 4}
CREPS = {"epsilon": 0.5, "batch": 100, "std": 0.05}
#: Issue 21's peers: BoTorch with the acquisition docs/peers-tuning.md chose on root seed 2100 (the schema's
#: default, qUCB with beta 0.2), GPREPS with the schema's defaults (not tuned: docs/peers-tuning.md)
BOTORCH = {"kind": "botorch", "acquisition": "qucb"}
GPREPS: dict = {}
#: The variance weight docs/worst-case.md chose by the mean worst case on root seed 8081 (checked on 9191) when
#: first run, 2026-12-22 (rerun on 2026-12-25 it picks 3.0): the one docs/peers.md compares
GP_FORWARD_VW10 = {"kind": "gp-forward", "starts": 4, "variance_weight": 10.0, "length_prior": "lognormal"}
#: The rolling default's first-stage settings besides its learner (issue 36, docs/every-kick.md: chosen on
#: root seeds 3600-3602 with the log-normal length prior above)
DEFAULT_ROLLING_STAGE = (("goal_budget", "20"),)
#: Per task, each peer's candidate (of TUNE) with the best score in docs/peers-tuning.md (root seed
#: TUNING_SEED, 3 episodes per candidate): the report runs every peer at its best.
TUNED = {
    # (the stand's gp-forward with issue 36's log-normal length prior, docs/every-kick.md, as its default has)
    "stand": {"gp-inverse": {"kind": "gp-inverse"},
              "gp-forward": {"kind": "gp-forward", "starts": 4, "variance_weight": 1.0, "length_prior": "lognormal"},
              "creps": {"epsilon": 1.0, "batch": 100, "std": 0.15}},
    "rolling-1": {"gp-inverse": {"kind": "gp-inverse", "outputs": "shared"},
                  "gp-forward": {"kind": "gp-forward", "starts": 4, "variance_weight": 1.0},
                  "creps": {"epsilon": 0.5, "batch": 100, "std": 0.15}},
    # (rolling-4's gp-inverse: the third candidate, by 0.002 over the first, when rerun on 2026-12-25)
    "rolling-4": {"gp-inverse": {"kind": "gp-inverse", "n_restarts_optimizer": 0, "refit_growth": 1.1},
                  "gp-forward": {"kind": "gp-forward", "starts": 4, "variance_weight": 1.0},
                  "creps": {"epsilon": 0.5, "batch": 100, "std": 0.15}},
}


@dataclass(frozen=True)
class Method:
    """One method: how a task's regimen is changed for it (``kickctl.sweeps`` grid items)."""

    key: str
    label: str
    learner: dict | None = None     # the regimen's learner replaced by this one
    creps: dict | None = None       # every stage's strategy made creps with these options
    note: str = ""
    gpreps: dict | None = None      # every stage's strategy made gpreps with these options
    #: overrides of the first stage's fields (``--set stages.0.KEY=VALUE``): a default regimen's own
    stage: tuple[tuple[str, str], ...] = ()
    #: the task keys it runs on (None: every task)
    tasks: tuple[str, ...] | None = None

    def runs_on(self, task: "TaskDef") -> bool:
        return self.tasks is None or task.key in self.tasks


METHODS = (
    Method("lwr", "LWR", note="the regimen as it is"),
    Method("gp-inverse", "GP inverse", learner=GP_INVERSE),
    Method("gp-forward", "GP forward", learner=GP_FORWARD),
    Method("creps", "C-REPS", creps=CREPS),
    # issue 21's peers, on the two tasks its targets name: BoTorch's acquisition optimisation costs about
    # half a second per trial and per evaluation condition, and the four-stage task would multiply it by four
    Method("botorch", "BoTorch (contextual BO)", learner=BOTORCH, tasks=("stand", "rolling-1")),
    Method("gpreps", "GPREPS", gpreps=GPREPS, tasks=("stand", "rolling-1")),
    # the GP forward model with the variance weight docs/worst-case.md first chose (GP_FORWARD_VW10)
    Method("gp-forward-vw10", "GP forward, variance weight 10 (the default)", learner=GP_FORWARD_VW10,
           tasks=("rolling-1",), stage=DEFAULT_ROLLING_STAGE),
)


def creps_stages(task: TaskDef, options: dict, budget: int, analytic: bool = False) -> list[dict]:
    """The task regimen's stages with ``strategy: creps``: each keeps its name, projections, h
    components, conditions, tolerance and demonstrations (the goal loops' fields go: they do not
    apply), and the stages share the budget's batches equally, DEMO_ALLOWANCE trials kept for the
    demonstrations."""
    reg = _task_regimen(task, analytic)
    batches = (budget - DEMO_ALLOWANCE) // (options["batch"] * len(reg.stages))
    return [{**d, "strategy": "creps", "creps": {**options, "batches": batches}} for d in _policy_stages(reg)]


def gpreps_stages(task: TaskDef, options: dict, budget: int, analytic: bool = False) -> list[dict]:
    """The task regimen's stages with ``strategy: gpreps`` (kept as :func:`creps_stages` keeps them):
    the stages share the budget's real rollouts equally, after the first stage's demonstrations, so an
    episode ends by itself at the budget."""
    reg = _task_regimen(task, analytic)
    rollouts = (budget - _demo_count(task, analytic)) // len(reg.stages)
    return [{**d, "strategy": "gpreps", "gpreps": {**options, "rollouts": rollouts}} for d in _policy_stages(reg)]


@functools.lru_cache(maxsize=None)
def _demo_count(task: TaskDef, analytic: bool) -> int:
    """How many demonstrations the task regimen's first stage runs on its backend (made once per task:
    every cell grid, the compute table and the default-regimen check ask)."""
    from kickctl.backends import make_backend
    from kickctl.training.demonstrations import plan_demonstrations

    reg = _task_regimen(task, analytic)
    backend = make_backend("analytic" if analytic else reg.backend, reg.task, **({} if analytic else reg.backend_options))
    try:
        return len(plan_demonstrations(reg, backend, np.random.SeedSequence(0)))
    finally:
        backend.close()


def _task_regimen(task: TaskDef, analytic: bool):
    from kickctl.regimen import load_regimen

    return load_regimen(regimen(task.regimen), [f"{k}={v}" for k, v in task.analytic_sets] if analytic else [])


def _policy_stages(reg) -> list[dict]:
    """Each stage's name, projections, h components, conditions, tolerance and demonstrations."""
    out = []
    for st in reg.stages:
        d = st.model_dump(mode="json", include={"name", "x0", "xf", "h", "conditions", "tolerance", "demonstrations"})
        out.append({k: v for k, v in d.items() if v not in (None, [], ())})
    return out


def tuned(task: TaskDef, m: Method) -> Method:
    """``m`` with the task's tuned options (TUNED), if it has any."""
    opts = TUNED.get(task.key, {}).get(m.key)
    if opts is None:
        return m
    return dataclasses.replace(m, learner=None if m.creps is not None else opts,
                               creps=opts if m.creps is not None else None)


def cell_grid(task: TaskDef, m: Method, budget: int, analytic: bool = False) -> tuple[tuple[str, str], ...]:
    """The grid items that make ``task``'s regimen into method ``m``'s, with the episode budget
    (and, for the analytic backend, the task's ``analytic_sets``)."""
    grid = list(task.analytic_sets) if analytic else []
    if m.learner is not None:
        grid.append(("learner", _flow(m.learner)))
    if m.creps is not None:
        grid.append(("stages", _flow(creps_stages(task, m.creps, budget, analytic))))
    if m.gpreps is not None:
        grid.append(("stages", _flow(gpreps_stages(task, m.gpreps, budget, analytic))))
    grid += [(f"stages.0.{k}", v) for k, v in m.stage]
    grid.append(("budget", str(budget)))
    return tuple(grid)


# ---------------------------------------------------------------------------
# running: sweeps, then the learning curves
# ---------------------------------------------------------------------------

def run_cells(cells, *, episodes: int, seed: int, jobs: int, out: Path, name: str, at, backend: str | None,
              log, evaluate: bool = True) -> Path:
    """Train ``cells`` as one study (or finish it, or reuse it if its fingerprint matches), evaluate every
    episode (unless not ``evaluate``), and (``at`` not None: ``at(cell name)`` gives the checkpoints) write
    every curve.json."""
    from kickctl.study import Study, run_study

    study = Study(tuple(cells), seed=seed, episodes=episodes, backend=backend, evaluate=evaluate,
                  checkpoints={c.name: at(c.name) for c in cells} if at is not None else ())
    return run_study(study, out, name, jobs=jobs, log=log).path


def study_of(m: Method) -> str:
    """The study a method's cells run in: ``peers`` (EPISODES episodes), ``peers-creps`` (fewer, longer
    episodes), ``peers-gpreps`` and ``peers-botorch`` (fewer episodes: the cost per trial, see their counts)."""
    if m.creps is not None:
        return "peers-creps"
    if m.gpreps is not None:
        return "peers-gpreps"
    return "peers-botorch" if (m.learner or {}).get("kind") == "botorch" else "peers"


def cells_for(tasks, methods, *, budget: int, creps_budget: int, analytic: bool = False) -> dict[str, list]:
    """The report's cells by study (:func:`study_of`), in the order of ``tasks`` and ``methods``."""
    from kickctl.study import Cell

    out: dict[str, list] = {}
    for task in tasks:
        for m in methods:
            if not m.runs_on(task):
                continue
            m = tuned(task, m)
            grid = cell_grid(task, m, creps_budget if m.creps is not None else budget, analytic)
            out.setdefault(study_of(m), []).append(Cell(regimen(task.regimen), grid, f"{task.key}-{m.key}"))
    return out


# ---------------------------------------------------------------------------
# gathering
# ---------------------------------------------------------------------------

def gather(sweep_path: Path) -> dict[str, dict]:
    """Per cell: its run, per-episode curves and summaries, and its rows of the study's results table."""
    from kickctl.runs import Run
    from kickctl.study import ResultTable

    out = {}
    for name, rows in ResultTable.from_sweep(sweep_path).by_cell().items():
        run = Run.open(rows.column("run")[0])
        curves = [run.curve(i) for i in range(run.episodes())]
        summaries = [run.episode_summary(i) or {} for i in range(run.episodes())]
        out[name] = {"run": run, "curves": curves, "summaries": summaries, "rows": rows}
    return out


def at_checkpoint(cell: dict, t: int, metric: str = "mean_error") -> list[float]:
    """Every episode's ``metric`` at checkpoint ``t``."""
    vals = []
    for curve in cell["curves"]:
        p = next((p for p in (curve or {}).get("points", []) if p["trials"] == t), None)
        if p is not None and p.get(metric) is not None:
            vals.append(p[metric])
    return vals


def creps_at(budget: int) -> tuple[int, ...]:
    """The C-REPS cells' checkpoints: CREPS_CHECKPOINTS up to the episodes' budget (none past it: a
    point there would only repeat the final model)."""
    return tuple(t for t in CREPS_CHECKPOINTS if t <= max(budget, max(CHECKPOINTS)))


def last_trial(curve: dict) -> int:
    """The last trial a curve speaks for: its episode's logged trials, or its last checkpoint if fewer.
    An episode that never reached a level has not reached it by then (the tables count it above)."""
    last = max(p["trials"] for p in curve["points"])
    logged = curve.get("trials_logged")
    return min(last, int(logged)) if logged else last


def censored_median(vals: list[int | None], above: int) -> float:
    """The median of trials to a level, an episode that never reached it (None) counted as ``above``."""
    return float(np.median([above if v is None else v for v in vals]))


def to_levels(cell: dict, levels) -> dict[float, list[int | None]]:
    from kickctl.comparison import trials_to_level

    return {lv: [trials_to_level((c or {}).get("points", []), lv) for c in cell["curves"]] for lv in levels}


# ---------------------------------------------------------------------------
# the default regimens on the held-out seed
# ---------------------------------------------------------------------------

def heldout_cells(tasks, analytic: bool = False):
    """Each default regimen and its task's LWR regimen as they are (no cap), in HELDOUT_TASKS order,
    named as ``kickctl sweep`` names them (``NN-<file stem>``)."""
    from kickctl.study import Cell

    files = [(t, f) for key in HELDOUT_TASKS for t in tasks if t.key == key and t.default != t.regimen
             for f in (t.default, t.regimen)]
    return [Cell(regimen(f), tuple(t.analytic_sets) if analytic else (), f"{i:02d}-{Path(f).stem}")
            for i, (t, f) in enumerate(files)], [t for t, _ in files[::2]]


# ---------------------------------------------------------------------------
# the peers' candidate options (run by kickctl/studies/peers_tuning.py)
# ---------------------------------------------------------------------------

TUNE = {
    "gp-inverse": [GP_INVERSE, {"kind": "gp-inverse", "outputs": "shared"}, {"kind": "gp-inverse", "n_restarts_optimizer": 0,
                                                                            "refit_growth": 1.1}],
    # each candidate spells out its solve options: the schema's defaults moved to the tuned ones (issue 19),
    # and a candidate that named fewer became the third one (docs/peers-tuning.md rerun on 2026-12-25 had
    # three identical rows)
    "gp-forward": [{"kind": "gp-forward", "starts": 8, "variance_weight": 0.0},
                   {"kind": "gp-forward", "starts": 4, "variance_weight": 0.0},
                   {"kind": "gp-forward", "starts": 4, "variance_weight": 1.0}],
    "creps": [{"epsilon": e, "batch": 100, "std": s} for e in (0.5, 1.0) for s in (0.05, 0.15)],
}
