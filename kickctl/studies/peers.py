"""Peers on the same scene: our best regimen per task against a GP inverse model, a GP forward model
and contextual REPS, by evaluation error against trials. One command, one report (docs/peers.md).

Usage::

    kickctl study run peers --jobs 2 --out runs/peers --option creps_budget=2000 --doc docs/peers.md   # 1.5-2 h on 2 cores
    kickctl study run peers-tuning --jobs 2 --out runs/peers --doc docs/peers-tuning.md   # the peers' tuning runs
    kickctl study run peers --out /tmp/peers --option quick=true   # smoke run: analytic backend, tiny sizes

Every method runs in the same loops, on the same backend, from the same regimen
with only the learner (``learner: {kind: ...}``) or the strategy (each stage
``strategy: creps``, its demonstrations, conditions and tolerance kept) changed,
with the same root seed and the same evaluation (each regimen's ``evaluation``
block, memory frozen). Everything runs as studies (:mod:`kickctl.study`): one sweep
of the 20-episode cells of every task, one of the C-REPS cells (10 episodes of
up to ``creps_budget`` trials, 5,000 by default; docs/peers.md ran 2,000),
each cell a run directory; then every episode's model is rebuilt after its
first t trials and evaluated (``curve.json``, the anytime evaluation of
``kickctl evaluate --at``). Each task's default learner is then picked from the
curves, and the default regimens are run as they are, with the LWR regimens
they replace, on a held-out seed (a third sweep, ``defaults``). Statistics come from
:mod:`kickctl.comparison` and the study's results table, numbers are written by
:mod:`kickctl.format`, figures drawn by :mod:`kickctl.plots`; the prose is
``templates/peers.md.j2``.

Each episode of a non-C-REPS cell is capped at the largest checkpoint (400
trials): a budget only stops an episode, so its first 400 trials, and the
curve up to 400, are those of the uncapped regimen. A sweep folder that exists
is resumed (a finished one reused) when the fingerprint of its resolved cells is
this command's, so an interrupted report continues; one made for other cells (a
regimen edited since, other options) is refused, naming what differs.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kickctl.api import UsageError
from kickctl.format import fmt_mean, fmt_p
from kickctl.studies import TEMPLATES
from kickctl.study.common import HELDOUT_SEED, command, flow as _flow, regimen, render, stderr_log, summary_line
from kickctl.study.common import stamp, wall_seconds, write_doc

NAME = "peers"
DOC = "peers.md"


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
#: The variance weight docs/worst-case.md chose by the mean worst case on root seed 8081 (checked on 9191)
GP_FORWARD_VW10 = {"kind": "gp-forward", "starts": 4, "variance_weight": 10.0}
#: Per task, each peer's candidate (of TUNE) with the best score in docs/peers-tuning.md (root seed
#: TUNING_SEED, 3 episodes per candidate): the report runs every peer at its best.
TUNED = {
    "stand": {"gp-inverse": {"kind": "gp-inverse"},
              "gp-forward": {"kind": "gp-forward", "starts": 4, "variance_weight": 1.0},
              "creps": {"epsilon": 1.0, "batch": 100, "std": 0.15}},
    "rolling-1": {"gp-inverse": {"kind": "gp-inverse", "outputs": "shared"},
                  "gp-forward": {"kind": "gp-forward", "starts": 4, "variance_weight": 1.0},
                  "creps": {"epsilon": 0.5, "batch": 100, "std": 0.15}},
    "rolling-4": {"gp-inverse": {"kind": "gp-inverse"},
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
    # the GP forward model with the variance weight docs/worst-case.md chose (root seed 8081, checked on 9191)
    Method("gp-forward-vw10", "GP forward, variance weight 10", learner=GP_FORWARD_VW10, tasks=("rolling-1",)),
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
# compute per trial as the memory grows
# ---------------------------------------------------------------------------

def compute_per_trial(records: list, task: TaskDef, backend: str | None,
                      sizes=(25, 50, 100, 200, 400), methods=METHODS) -> dict[str, dict[int, float]]:
    """Milliseconds a trial costs each learner at memory sizes ``sizes``, on one data stream.

    The records of one logged episode (first stage only) are fed one at a time to
    a model of each method (:meth:`TrainedModel.extend
    <kickctl.learning.model.TrainedModel.extend>`: the memory store, and the
    learner's observation, which updates a C-REPS policy when a batch fills),
    followed by the next trial's prediction (which refits a GP whose memory grew;
    BoTorch's acquisition optimisation; a C-REPS policy draw instead, or for GPREPS the
    draw after its forward model's refit and policy updates on artificial rollouts). Each figure is the mean process time over the
    trials whose memory size is within 20 % of the size (amortised: the GP
    hyper-parameter optimisations in that window included).
    """
    from kickctl.backends import make_backend
    from kickctl.evaluation import rebuild_model
    from kickctl.regimen import load_regimen
    from kickctl.tasks import task_of

    stream = [r for r in records if r.stage == 0][: int(max(sizes) * 1.25) + 2]
    out: dict[str, dict[int, float]] = {}
    rng = np.random.default_rng(0)
    from kickctl.learning.gp.likelihood import REFITS

    for m in (m for m in methods if m.runs_on(task)):
        # every method pays its own hyper-parameter optimisations: the learners' models keep optimised kernels
        # per data prefix in the process's cache, and a second GP forward model on the same stream would
        # otherwise find them all cached
        REFITS.clear()
        sets = [f"{k}={v}" for k, v in cell_grid(task, tuned(task, m), CREPS_BUDGET, backend == "analytic")]
        reg = load_regimen(regimen(task.regimen), sets + ([f"backend={backend}"] if backend else []))
        be = make_backend(reg.backend, reg.task, **reg.backend_options)
        h_space = be.h_space
        be.close()
        model = rebuild_model(reg, task_of(reg), h_space, [])
        plan, learner = model.stack.plans[0], model.stack.learners[0]
        times: dict[int, list[float]] = {}
        for rec, nxt in zip(stream, stream[1:]):
            x0, xf = nxt.x0, nxt.xf_target
            t0 = time.process_time()
            model.extend([rec])
            if m.creps is not None or m.gpreps is not None:  # a policy draw (GPREPS: after its refit and updates)
                learner.sample(plan.input_of(x0, xf), rng)
            elif len(model.stack.memories[0]):
                model.stack.stage_output(0, x0, xf)
            times.setdefault(len(model.stack.memories[0]), []).append((time.process_time() - t0) * 1e3)
        out[m.key] = {s: float(np.mean([v for n, vs in times.items() if abs(n - s) <= max(2, 0.2 * s) for v in vs]))
                      for s in sizes if any(abs(n - s) <= max(2, 0.2 * s) for n in times)}
    return out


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


def heldout_lines(tasks, sweep_path: Path, args) -> dict:
    """The default regimens against their LWR regimens on HELDOUT_SEED: final evaluations (the
    template's ``heldout``: seed, sweep, table rows)."""
    from kickctl.comparison import describe, rank_test
    from kickctl.runs import Run
    from kickctl.runs import open_sweep

    sweep = open_sweep(sweep_path)
    cells = sweep.record["cells"]  # (default, LWR) pairs, one per task, in HELDOUT_TASKS order

    def values(c: dict) -> dict:
        run = Run.open(sweep.path / c["run"])
        s = [run.episode_summary(e) or {} for e in range(run.episodes())]
        ev = [run.evaluation(e) or {} for e in range(run.episodes())]
        return {"trials": [x.get("trials_total") for x in s], "mean": [x.get("mean_error") for x in ev],
                "worst": [x.get("worst_error") for x in ev], "success": [x.get("success_rate") for x in ev],
                "converged": sum(bool(x.get("converged")) for x in s), "n": len(s)}

    lines = []
    for task, pair in zip(tasks, zip(cells[::2], cells[1::2])):
        unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
        d, b = (values(c) for c in pair)
        for c, v in zip(pair, (d, b)):
            p = "" if v is b else ", ".join(fmt_p(rank_test(d[m], b[m])) for m in ("trials", "mean", "worst"))
            lines.append(f"| `{Path(c['regimen']).name}` ({task.label}) | "
                         f"{v['converged']}/{v['n']} | {fmt_mean(describe(v['trials']), 4, se_digits=2, median=True)} | "
                         f"{fmt_mean(describe(v['mean']), 3, se_digits=2, median=True, scale=scale)} {unit} | {fmt_mean(describe(v['worst']), 3, se_digits=2, median=True, scale=scale)} {unit} | "
                         f"{np.mean(v['success']):.0%} | {p} |")
    return {"seed": HELDOUT_SEED, "sweep": sweep.path, "rows": lines}


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------

def _level_text(vals: list[int | None], above: int) -> str:
    reached = [v for v in vals if v is not None]
    if not vals:
        return "-"
    med = censored_median(vals, above)
    q25, q75 = np.percentile([above if v is None else v for v in vals], [25, 75])
    fmt = (lambda x: f">{above - 1}" if x >= above else f"{x:.0f}")
    return f"{fmt(med)} [{fmt(q25)}, {fmt(q75)}], {len(reached)}/{len(vals)} reached"


def task_section(task: TaskDef, cells: dict[str, dict], img: Path, report: Path, lines: list[str]) -> dict:
    """The learning curves, tables and tests of one task; returns what the targets need."""
    from kickctl.comparison import censored_rank_test, describe, rank_test
    from kickctl.plots import curves_figure

    names = [f"{task.key}-{m.key}" for m in METHODS if f"{task.key}-{m.key}" in cells]
    labels = {f"{task.key}-{m.key}": m.label for m in METHODS}
    runs = [cells[n]["run"] for n in names]
    fig = curves_figure(runs, img / f"{task.key}-curves.png", labels=[labels[n] for n in names],
                        levels=task.levels, title=f"{task.label}: evaluation mean error against trials")
    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    lines += [f"## {task.label} (`{task.regimen}`)", "",
              f"![{task.label}: median and IQR over episodes of the evaluation mean error after t trials]"
              f"({os.path.relpath(fig, report.parent)})", ""]
    # episodes and trials
    lines += ["| method | episodes | converged (its own stopping rule) | trials run: mean ± s.e. (median) | "
              "wall time of training: mean per episode (s) |", "|---|---|---|---|---|"]
    for n in names:
        s = cells[n]["summaries"]
        lines.append(f"| {labels[n]} | {len(s)} | {sum(bool(x.get('converged')) for x in s)}/{len(s)} | "
                     f"{fmt_mean(describe([x.get('trials_total') for x in s]), 4, se_digits=2, median=True)} | "
                     f"{np.mean([x.get('wall_time') or 0 for x in s]):.1f} |")
    lines.append("")
    for metric, what in (("mean_error", "evaluation mean error"), ("worst_error", "evaluation worst-case error")):
        lines += [f"{what.capitalize()} ({unit}) after t trials: mean ± s.e. (median) over episodes; "
                  f"p: Mann-Whitney U against LWR, two-sided.", "",
                  "| method | " + " | ".join(f"t = {t}" for t in TABLE_AT) + " |",
                  "|---|" + "---|" * len(TABLE_AT)]
        lwr = cells.get(f"{task.key}-lwr")
        for n in names:
            row = []
            for t in TABLE_AT:
                v = at_checkpoint(cells[n], t, metric)
                txt = fmt_mean(describe(v), 3, se_digits=2, median=True, scale=scale)
                if lwr is not None and n != f"{task.key}-lwr" and v:
                    txt += f", p {fmt_p(rank_test(v, at_checkpoint(lwr, t, metric)))}"
                row.append(txt)
            lines.append(f"| {labels[n]} | " + " | ".join(row) + " |")
        lines.append("")
    # trials to the levels
    lv = {n: to_levels(cells[n], task.levels) for n in names}
    tops = {n: max(last_trial(c) for c in cells[n]["curves"] if c) + 1 for n in names}
    lines += [f"Trials to reach a mean evaluation error of {' and '.join(f'{l * scale:g} {unit}' for l in task.levels)}: "
              "the first checkpoint at or below the level, median [IQR] over episodes and how many reached it "
              "(an episode that never did counts as more than its last checkpoint); p: Mann-Whitney U against LWR "
              "with those episodes tied above every reached value.", "",
              "| method | " + " | ".join(f"to {l * scale:g} {unit}" for l in task.levels) + " |", "|---|---|---|"]
    for n in names:
        row = []
        for level in task.levels:
            txt = _level_text(lv[n][level], tops[n])
            if n != f"{task.key}-lwr" and f"{task.key}-lwr" in lv:
                above = max(tops[n], tops[f"{task.key}-lwr"])
                txt += f", p {fmt_p(censored_rank_test(lv[n][level], lv[f'{task.key}-lwr'][level], above))}"
            row.append(txt)
        lines.append(f"| {labels[n]} | " + " | ".join(row) + " |")
    lines.append("")
    return {"names": names, "labels": labels, "levels": lv, "tops": tops}


def wins_lines(task: TaskDef, cells: dict, info: dict) -> list[str]:
    """Every checkpoint 25..400 at which a peer's median mean error is below LWR's, with the gap and p."""
    from kickctl.comparison import rank_test

    lwr = cells.get(f"{task.key}-lwr")
    if lwr is None:
        return []
    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    out = []
    for n in info["names"]:
        if n == f"{task.key}-lwr":
            continue
        wins = []
        for t in [t for t in CHECKPOINTS if 25 <= t <= 400]:
            a, b = at_checkpoint(cells[n], t), at_checkpoint(lwr, t)
            if a and b and np.median(a) < np.median(b):
                wins.append(f"t = {t}: {np.median(a) * scale:.3g} vs {np.median(b) * scale:.3g} {unit}, "
                            f"{1 - np.median(a) / np.median(b):.0%} lower, p {fmt_p(rank_test(a, b))}")
        if wins:
            out.append(f"{info['labels'][n]} has the lower median evaluation mean error at " + "; ".join(wins))
    return out


#: The checkpoints the default learner is picked on (and the targets' "every checkpoint" runs over).
PICK_AT = tuple(t for t in CHECKPOINTS if 25 <= t <= 400)


def pick_score(cell: dict) -> float:
    """The mean over PICK_AT of log10 of the median (over episodes) evaluation mean error: lower is
    better. The tuning table's score (docs/peers-tuning.md), on the report's episodes."""
    meds = [float(np.median(v)) for t in PICK_AT if (v := at_checkpoint(cell, t))]
    return float(np.mean(np.log10(meds))) if meds else math.inf


def cell_regimen(task: TaskDef, m: Method):
    """The regimen of ``m``'s cell for ``task`` without the report's budget cap (what it changes)."""
    from kickctl.regimen import load_regimen

    sets = [f"{k}={v}" for k, v in cell_grid(task, tuned(task, m), CREPS_BUDGET) if k != "budget"]
    return load_regimen(regimen(task.regimen), sets)


def same_regimen(a, b) -> list[str]:
    """The top-level fields in which regimens ``a`` and ``b`` differ (their descriptions aside)."""
    da, db = a.model_dump(mode="json"), b.model_dump(mode="json")
    return [k for k in sorted(set(da) | set(db)) if k != "description" and da.get(k) != db.get(k)]


def pick_lines(task: TaskDef, cells: dict, info: dict) -> tuple[str, list[str]]:
    """The method the evidence picks for ``task`` (lowest pick_score), and the report's lines on it:
    every method's score, and whether the regimen shipped as the task's default is that cell's."""
    from kickctl.regimen import load_regimen

    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    scores = {n: pick_score(cells[n]) for n in info["names"]}
    ours = min(scores, key=scores.get)
    method = tuned(task, next(m for m in METHODS if f"{task.key}-{m.key}" == ours))
    med = {n: float(np.median(at_checkpoint(cells[n], 100) or [math.nan])) for n in info["names"]}
    ranked = sorted(scores, key=scores.get)
    margin = scores[ranked[1]] - scores[ranked[0]] if len(ranked) > 1 else math.inf
    lines = [f"* **{task.label}**: " + "; ".join(
        f"{info['labels'][n]} {scores[n]:.3f} (median at t = 100: {med[n] * scale:.3g} {unit})"
        for n in ranked) + f". Picked: **{info['labels'][ours]}**"
        + (f", ahead of {info['labels'][ranked[1]]} by {margin:.3f}: a factor of {10 ** margin:.3f} in median "
           "error, averaged over the checkpoints" if len(ranked) > 1 else "") + "."]
    if task.default:
        diff = same_regimen(load_regimen(regimen(task.default)), cell_regimen(task, method))
        lines.append(f"  `{task.default}`, the task's default regimen, is "
                     + ("that cell's regimen (`" + task.regimen + "` with "
                        + (f"`learner: {_flow(method.learner)}`" if method.learner else "its learner") + "), "
                        "so its trials are the cell's, episode for episode (up to the smaller of the two budgets)." if not diff else
                        f"**not** that cell's regimen: it differs in {', '.join(diff)}."))
    return ours, lines


def targets_lines(task: TaskDef, cells: dict, info: dict, ours: str) -> list[str]:
    """The issue's targets for ``ours`` (the task's default learner's cell) against every other method."""
    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    level = task.levels[1]
    rows = []
    name = info["labels"][ours]

    def med(n):
        vals = info["levels"][n][level]
        return censored_median(vals, info["tops"][n]), sum(v is None for v in vals)

    m_ours, missed = med(ours)
    peers = [n for n in info["names"] if n != ours]
    for n in peers:
        m, miss = med(n)
        factor = 20 if n.endswith("-creps") else 2
        ratio = m / m_ours
        censored = " (a lower bound: the median episode never reached it)" if miss * 2 >= len(info["levels"][n][level]) else ""
        rows.append(f"| {task.label}: {name} reaches {level * scale:g} {unit} in >= {factor}x fewer trials than "
                    f"{info['labels'][n]} | {factor}x | {ratio:.2g}x{censored} "
                    f"(median {m_ours:.0f}{' (not reached)' if missed * 2 >= len(info['levels'][ours][level]) else ''} "
                    f"vs {m:.0f}) | {'met' if ratio >= factor else '**not met**'} |")
    bad = []
    for n in peers:
        for t in PICK_AT:
            a, b = at_checkpoint(cells[n], t), at_checkpoint(cells[ours], t)
            if a and b and np.median(b) > np.median(a):
                bad.append(f"{info['labels'][n]} at {t} ({np.median(b) * scale:.3g} vs {np.median(a) * scale:.3g} {unit})")
    rows.append(f"| {task.label}: {name}'s median error no worse than any other method's at every checkpoint "
                f"25-400 | all | {'every one' if not bad else 'worse than ' + ', '.join(bad)} | "
                f"{'met' if not bad else '**not met**'} |")
    return rows


#: Issue 21: the default reaches the task's finer level in at most 1/PEER_FACTOR of the trials of the better
#: of these peers (rolling task); its median error is no worse than either's at every checkpoint 25-400
#: (rolling) or at STAND_AT (stand).
PEERS_21, PEER_FACTOR, STAND_AT = ("botorch", "gpreps"), 1.5, (15, 25)


def peer_targets_lines(task: TaskDef, cells: dict, info: dict, ours: str) -> list[str]:
    """Issue 21's targets for ``ours`` against BoTorch and GPREPS (rows of the targets table)."""
    from kickctl.comparison import rank_test

    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    peers = [f"{task.key}-{k}" for k in PEERS_21 if f"{task.key}-{k}" in cells]
    if not peers:
        return []
    name, rows = info["labels"][ours], []
    if task.key != "stand":
        level = task.levels[1]
        med = {n: censored_median(info["levels"][n][level], info["tops"][n]) for n in (ours, *peers)}
        best = min(peers, key=med.get)
        ratio = med[best] / med[ours]
        rows.append(f"| {task.label}: {name} reaches {level * scale:g} {unit} in <= 1/{PEER_FACTOR:g} of the trials of "
                    f"the better of {' and '.join(info['labels'][p] for p in peers)} | {PEER_FACTOR:g}x | "
                    f"{ratio:.2g}x (median {med[ours]:.0f} vs {info['labels'][best]}'s {med[best]:.0f}) | "
                    f"{'met' if ratio >= PEER_FACTOR else '**not met**'} |")
    at = PICK_AT if task.key != "stand" else STAND_AT
    for n in peers:
        bad = []
        for t in at:
            a, b = at_checkpoint(cells[n], t), at_checkpoint(cells[ours], t)
            if a and b and np.median(b) > np.median(a):
                bad.append(f"{t} ({np.median(b) * scale:.3g} vs {np.median(a) * scale:.3g} {unit}, "
                           f"p {fmt_p(rank_test(b, a))})")
        where = "every checkpoint 25-400" if task.key != "stand" else "t = " + " and ".join(map(str, at))
        rows.append(f"| {task.label}: {name}'s median evaluation error no worse than {info['labels'][n]}'s at {where} | "
                    f"all | {'every one' if not bad else 'worse at ' + ', '.join(bad)} | {'met' if not bad else '**not met**'} |")
    return rows


def why_lines(task: TaskDef, cells: dict, info: dict, ours: str) -> list[str]:
    """For each trials target not met, what bounds it, measured: how many episodes of each method reach
    the level already at the first checkpoint (the demonstrations and a few trials, where no method can
    be faster), and the two medians."""
    unit, scale = ("cm", 100.0) if task.key == "stand" else ("m", 1.0)
    level, first = task.levels[1], CHECKPOINTS[0]
    out = []

    def med(n):
        return censored_median(info["levels"][n][level], info["tops"][n])

    def at_first(n):
        vals = info["levels"][n][level]
        return sum(v == first for v in vals), sum(v is not None for v in vals), len(vals)

    demos = [sum(r.kind == "demo" for r in sorted(cells[ours]["run"].trials(i), key=lambda r: r.trial)[:first])
             for i in range(len(cells[ours]["curves"]))] if "run" in cells[ours] else []
    demo_txt = f" ({int(np.median(demos))} of them demonstrations)" if demos else ""
    for n in info["names"]:
        if n == ours:
            continue
        factor = 20 if n.endswith("-creps") else 2
        m, mo = med(n), med(ours)
        if m / mo >= factor:
            continue
        k, reached, total = at_first(n)
        ko, reached_o, total_o = at_first(ours)
        lo, lp = info["labels"][ours], info["labels"][n]
        if 2 * reached_o < total_o:
            out.append(f"{task.label}, {lo} against {lp} ({factor}x not met): fewer than half the episodes of "
                       f"{lo} reach {level * scale:g} {unit} at all ({reached_o}/{total_o}; {lp}: "
                       f"{reached}/{total}) within their trials (at most {info['tops'][ours] - 1} and "
                       f"{info['tops'][n] - 1}), so its median is no number of trials and no ratio can be "
                       "measured; the error tables above show where each stands instead.")
            continue
        out.append(f"{task.label}, {lo} against {lp} ({factor}x not met): {lo} reaches {level * scale:g} {unit} "
                   f"at a median of {mo:.0f} trials, {lp} at {m:.0f}; at the first checkpoint, t = {first}"
                   f"{demo_txt}, {ko}/{total_o} of {lo}'s episodes and {k}/{total} of {lp}'s have reached it "
                   "already" + (", so the grid cannot show a larger gap" if 2 * k >= total else "")
                   + f"; {reached_o}/{total_o} of {lo}'s and {reached}/{total} of {lp}'s reach it at all.")
    return out


def _cost_range(row: dict | None) -> str:
    """A compute row's range over memory sizes, in seconds ("unmeasured" if the method did not run)."""
    return f"{min(row.values()) / 1e3:.2g}-{max(row.values()) / 1e3:.2g} s" if row else "unmeasured"


def write_report(args, tasks, cells: dict, compute: dict, walls: dict, report: Path, img: Path,
                 heldout: dict | None = None) -> str:
    """docs/peers.md's text: templates/peers.md.j2 filled in."""
    sections, all_targets, all_wins, all_picks, all_why, all_peer_targets = [], [], [], [], [], []
    for task in tasks:
        info = task_section(task, cells, img, report, sections)
        ours, picked = pick_lines(task, cells, info)
        all_picks += picked
        all_targets += targets_lines(task, cells, info, ours)
        all_peer_targets += peer_targets_lines(task, cells, info, ours)
        all_why += why_lines(task, cells, info, ours)
        all_wins += [(task.label, w) for w in wins_lines(task, cells, info)]
    spent = {k: v for k, v in walls.items() if v >= 30}
    stream = compute.pop("_task")
    rows = ["| learner | " + " | ".join(f"N = {s}" for s in compute["lwr"]) + " |",
            "|---|" + "---|" * len(compute["lwr"])]
    for key, row in compute.items():
        rows.append(f"| {key} | " + " | ".join(f"{v:.3g} ms ({v / compute['lwr'][s]:.2g}x)" if key != "lwr"
                                               else f"{v:.3g} ms" for s, v in row.items()) + " |")
    text = render(
        TEMPLATES / "peers.md.j2", cmd=args.cmd, stamp=args.stamp,
        node=platform.node(), out=args.out,
        tuned="; ".join(f"{t.label}: " + ", ".join(f"{k} `{_flow(v)}`" for k, v in TUNED[t.key].items())
                        for t in tasks if t.key in TUNED),
        backend=args.backend or "each regimen’s own, pybullet", episodes=args.episodes, seed=args.seed,
        tuning_seed=TUNING_SEED, creps_episodes=args.creps_episodes, botorch_episodes=args.botorch_episodes,
        gpreps_episodes=args.gpreps_episodes,
        left_out=" and ".join(f"the {t.label}," for t in TASKS if t not in tasks).capitalize(), creps_budget=args.creps_budget,
        budget=args.budget, checkpoints=", ".join(map(str, CHECKPOINTS)),
        creps_checkpoints=", ".join(map(str, creps_at(args.creps_budget)[len(CHECKPOINTS):])),
        walls="; ".join(f"{k} {v / 60:.1f} min" for k, v in spent.items()),
        sections="\n".join(sections), wins=all_wins, pick_at=", ".join(map(str, PICK_AT)), picks=all_picks,
        targets=all_targets, why=all_why, peer_targets=all_peer_targets,
        new_peers=" and ".join(m.label for m in METHODS if m.key in PEERS_21),
        bo_cost=_cost_range(compute.get("botorch")), gpreps_cost=_cost_range(compute.get("gpreps")), heldout=heldout, compute={"task": stream, "rows": rows},
        candidates="; ".join(f"{k}: " + ", ".join(f"`{_flow(v)}`" for v in vs) for k, vs in TUNE.items()))
    return text


# ---------------------------------------------------------------------------
# the peers' candidate options (run by kickctl/studies/peers_tuning.py)
# ---------------------------------------------------------------------------

TUNE = {
    "gp-inverse": [GP_INVERSE, {"kind": "gp-inverse", "outputs": "shared"}, {"kind": "gp-inverse", "n_restarts_optimizer": 0,
                                                                            "refit_growth": 1.1}],
    "gp-forward": [{"kind": "gp-forward"}, {"kind": "gp-forward", "starts": 4}, {"kind": "gp-forward", "starts": 4,
                                                                                "variance_weight": 1.0}],
    "creps": [{"epsilon": e, "batch": 100, "std": s} for e in (0.5, 1.0) for s in (0.05, 0.15)],
}


def describe() -> str:
    """One line: what the study measures."""
    return summary_line(__doc__)


#: ``quick``: the smoke run's sizes (analytic backend, 2 episodes, small budgets); options given still win.
QUICK = {"backend": "analytic", "episodes": 2, "creps_episodes": 2, "gpreps_episodes": 2, "botorch_episodes": 2,
         "budget": 60, "creps_budget": 600}


def run(out: Path, *, jobs: int = 2, doc: Path | None = None, log=None, seed: int | None = None,
        episodes: int | None = None, creps_episodes: int | None = None, gpreps_episodes: int | None = None,
        botorch_episodes: int | None = None, budget: int | None = None, creps_budget: int | None = None,
        tasks: list[str] | None = None, methods: list[str] | None = None, backend: str | None = None,
        quick: bool = False) -> Path:
    """Run or reuse the peers' studies under ``out`` and write the report (default ``out/peers.md``, its
    figures in ``img/peers/`` beside it). An option left ``None`` takes the report's value (``quick``: the
    smoke run's, :data:`QUICK`). ``tasks``, ``methods``: only these keys."""
    given = {k: v for k, v in dict(seed=seed, episodes=episodes, creps_episodes=creps_episodes,
                                   gpreps_episodes=gpreps_episodes, botorch_episodes=botorch_episodes, budget=budget,
                                   creps_budget=creps_budget, tasks=tasks, methods=methods,
                                   backend=backend).items() if v is not None}
    defaults = dict(seed=REPORT_SEED, episodes=EPISODES, creps_episodes=CREPS_EPISODES,
                    gpreps_episodes=GPREPS_EPISODES, botorch_episodes=BOTORCH_EPISODES, budget=max(CHECKPOINTS),
                    creps_budget=CREPS_BUDGET, tasks=None, methods=None, backend=None)
    args = argparse.Namespace(**{**defaults, **(QUICK if quick else {}), **given}, jobs=jobs, out=Path(out),
                              cmd=command(NAME, jobs=jobs, out=out, **given, quick=True if quick else None))
    for key, known in (("tasks", [t.key for t in TASKS]), ("methods", [m.key for m in METHODS])):
        unknown = sorted(set(getattr(args, key) or ()) - set(known))
        if unknown:
            raise UsageError(f"{key}: no such key {', '.join(unknown)} (expected some of {', '.join(known)})")
    doc = Path(doc) if doc is not None else Path(out) / DOC
    args.img = doc.parent / "img" / "peers"
    log = log or stderr_log()

    tasks = [t for t in TASKS if not args.tasks or t.key in args.tasks]
    methods = [m for m in METHODS if not args.methods or m.key in args.methods]
    studies = cells_for(tasks, methods, budget=args.budget, creps_budget=args.creps_budget,
                        analytic=args.backend == "analytic")
    walls, paths, made = {}, [], []
    # the studies in order of cost, the held-out check before the two slow peers
    plan = [("peers", args.episodes, CHECKPOINTS, "LWR and GP cells"),
            ("peers-creps", args.creps_episodes, creps_at(args.creps_budget), "C-REPS cells"),
            ("defaults", None, None, None),
            ("peers-gpreps", args.gpreps_episodes, CHECKPOINTS, "GPREPS cells"),
            ("peers-botorch", args.botorch_episodes, CHECKPOINTS, "BoTorch cells")]
    heldout = None
    for name, episodes, at, label in plan:
        if name == "defaults":
            hcells, htasks = heldout_cells(tasks, args.backend == "analytic")
            if hcells:
                hpath = run_cells(hcells, episodes=args.episodes, seed=HELDOUT_SEED, jobs=args.jobs, out=args.out,
                                  name="defaults", at=None, backend=args.backend, log=log)
                heldout = heldout_lines(htasks, hpath, args)
                made.append(hpath)
                walls["default regimens on the held-out seed"] = wall_seconds(hpath)
        elif studies.get(name):
            # the report reads the curves, whose last point is the final model: the two slow peers skip the
            # separate final evaluation (a GPREPS model is rebuilt by replaying every policy update, as long
            # as the training's learning was; a BoTorch one solves every condition again)
            paths.append(run_cells(studies[name], episodes=episodes, seed=args.seed, jobs=args.jobs, out=args.out,
                                   name=name, at=lambda _c, at=at: at, backend=args.backend, log=log,
                                   evaluate=name not in ("peers-gpreps", "peers-botorch")))
            made.append(paths[-1])
            walls[f"{label}, training and evaluation"] = wall_seconds(paths[-1])
    cells = {k: v for p in paths for k, v in gather(p).items()}
    log("compute per trial")
    stream_task = next((t for t in tasks if t.key == "rolling-1"), tasks[0])
    stream_cell = cells.get(f"{stream_task.key}-creps") or max(
        (c for n, c in cells.items() if n.startswith(stream_task.key + "-")), key=lambda c: len(c["run"].trials(0)))
    compute = compute_per_trial(stream_cell["run"].trials(0), stream_task, args.backend, methods=methods)
    compute["_task"] = stream_task.label
    args.img.mkdir(parents=True, exist_ok=True)
    args.stamp = stamp(made)
    return write_doc(write_report(args, tasks, cells, compute, walls, doc, args.img, heldout), doc, out, DOC)


