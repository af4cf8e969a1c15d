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

The study is a package, each module one thing, every public name served here: :mod:`.cells` (the
tasks, methods, cells and studies, what is gathered from each), :mod:`.measures` (the compute per
trial, measured at report time), :mod:`.tables` (the report's sections and lines from the gathered
cells) and :mod:`.report` (the template filled in); this module holds the study's interface
(``NAME``, ``DOC``, :func:`describe`, :func:`run`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from kickctl.api import UsageError
from kickctl.studies.peers.cells import (BOTORCH, BOTORCH_EPISODES, CHECKPOINTS, CREPS, CREPS_BUDGET,
                                         CREPS_CHECKPOINTS, CREPS_EPISODES, DEMO_ALLOWANCE, EPISODES, GPREPS,
                                         GPREPS_EPISODES, GP_FORWARD, GP_FORWARD_VW10, GP_INVERSE, HELDOUT_TASKS,
                                         METHODS, REPORT_SEED, TABLE_AT, TASKS, TUNE, TUNED, TUNING_SEED, Method,
                                         TaskDef, at_checkpoint, cell_grid, cells_for, censored_median, creps_at,
                                         creps_stages, gather, gpreps_stages, heldout_cells, last_trial, run_cells,
                                         study_of, to_levels, tuned)
from kickctl.studies.peers.measures import compute_per_trial
from kickctl.studies.peers.tables import (PEERS_21, PEER_FACTOR, PICK_AT, STAND_AT, cell_regimen, heldout_lines,
                                          peer_targets_lines, pick_lines, pick_score, same_regimen, targets_lines,
                                          task_section, why_lines, wins_lines)
from kickctl.studies.peers.report import write_report
from kickctl.study.common import (HELDOUT_SEED, command, kept_measurement, stamp, stderr_log, summary_line,
                                  wall_seconds, write_doc)

__all__ = ["NAME", "DOC", "describe", "QUICK", "run", "CHECKPOINTS", "CREPS_CHECKPOINTS", "TABLE_AT", "EPISODES",
           "CREPS_EPISODES", "CREPS_BUDGET", "GPREPS_EPISODES", "BOTORCH_EPISODES", "REPORT_SEED", "TUNING_SEED",
           "HELDOUT_TASKS", "TaskDef", "TASKS", "DEMO_ALLOWANCE", "GP_INVERSE", "GP_FORWARD", "CREPS", "BOTORCH",
           "GPREPS", "GP_FORWARD_VW10", "TUNED", "Method", "METHODS", "creps_stages", "gpreps_stages", "tuned",
           "cell_grid", "run_cells", "study_of", "cells_for", "gather", "at_checkpoint", "creps_at", "last_trial",
           "censored_median", "to_levels", "heldout_cells", "TUNE", "compute_per_trial", "heldout_lines",
           "task_section", "wins_lines", "PICK_AT", "pick_score", "cell_regimen", "same_regimen", "pick_lines",
           "targets_lines", "PEERS_21", "PEER_FACTOR", "STAND_AT", "peer_targets_lines", "why_lines", "write_report"]

NAME = "peers"
DOC = "peers.md"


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
    compute = _compute(stream_cell["run"], stream_task, args, methods)
    args.img.mkdir(parents=True, exist_ok=True)
    args.stamp = stamp(made)
    return write_doc(write_report(args, tasks, cells, compute, walls, doc, args.img, heldout), doc, out, DOC)


def _compute(run, task: TaskDef, args, methods) -> dict:
    """:func:`compute_per_trial` on the first episode of ``run`` (the stream cell), kept in
    ``OUT/compute-per-trial.json`` (:func:`~kickctl.study.common.kept_measurement`): measured again only when
    that episode's log, the methods, the task or the backend changed."""
    import hashlib

    log = run.path / "episodes" / "000" / "trials.jsonl"
    key = {"stream": run.path.name, "log_sha256": hashlib.sha256(log.read_bytes()).hexdigest(), "task": task.key,
           "backend": args.backend, "methods": [m.key for m in methods]}

    def measure() -> dict:
        ms = compute_per_trial(run.trials(0), task, args.backend, methods=methods)
        return {m: sorted([int(n), v] for n, v in by_size.items()) for m, by_size in ms.items()}

    kept = kept_measurement(Path(args.out) / "compute-per-trial.json", key, measure)
    return {**{m: {n: v for n, v in pairs} for m, pairs in kept.items()}, "_task": task.label}
