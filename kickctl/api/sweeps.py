"""The API's sweeps: :func:`sweep`, :func:`sweep_plan` and :func:`resume_sweep` (``kickctl sweep``), and
:func:`resume`, which resumes a run or a sweep."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Mapping, Sequence

from kickctl.api.checks import (Log, UsageError, check_backend_name, check_peer_placement, executor_for,
                                learners_available, stopping, tell)
from kickctl.api.training import resume_run
from kickctl.sweeps import SweepResult
from kickctl.training import TrainResult

__all__ = ["sweep", "sweep_plan", "resume_sweep", "resume", "SweepResult"]


def resume(path: Path | str, *, jobs: int | None = None, executor: str = "local", address: str | None = None,
           bridge: str | None = None, evaluate: bool = True, fsync: bool = True, figures: bool = False,
           progress: Callable | None = None, should_stop: Callable[[], bool] | None = None,
           log: Log | None = None, on_start: Callable | None = None) -> TrainResult | SweepResult:
    """Continue a killed or interrupted run, or finish a sweep (a folder with ``sweep.json``).

    As ``kickctl train --resume RUN`` / ``kickctl sweep --resume SWEEPDIR``: the run or sweep keeps
    its own regimen, seed and episodes; only where it trains (``jobs``, ``executor``, ``address``)
    and where its hardware cell is reached (``bridge``) may change. Every trial logged is replayed
    and checked, so the run continues exactly as if it had not stopped.

    Parameters
    ----------
    path : path
        The run directory or sweep folder.
    evaluate : bool
        A sweep's cells are evaluated after training (ignored for a run).
    jobs, executor, address, bridge, fsync, figures, progress, should_stop, log
        As for :func:`train` (``figures``: a run's only).
    on_start : callable, optional
        A run: ``on_start(run, regimen)``; a sweep: ``on_start(sweep, runs)`` with the
        ``(run, regimen)`` of its cells left to train.

    Returns
    -------
    TrainResult or SweepResult
        A run: as :func:`train`; a completed run is returned as it is, with
        ``extra["already_completed"]`` True and nothing written. A sweep: as :func:`sweep`.

    Raises
    ------
    UsageError, RegimenError, RunError, BackendError
        See the module docstring; :class:`kickctl.sweeps.FingerprintMismatch` (a RunError) when
        a sweep's regimen files changed since.
    """
    from kickctl.sweeps import SWEEP_JSON

    if (Path(path) / SWEEP_JSON).is_file():
        return resume_sweep(path, jobs=jobs, executor=executor, address=address, evaluate=evaluate, fsync=fsync,
                            progress=progress, should_stop=should_stop, log=log, on_start=on_start)
    return resume_run(path, jobs=jobs, executor=executor, address=address, bridge=bridge, fsync=fsync,
                      figures=figures, progress=progress, should_stop=should_stop, log=log, on_start=on_start)



def _grid_items(grid: Sequence[str] | Mapping[str, Sequence]) -> list[tuple[str, list[str]]]:
    from kickctl import sweeps as sw

    if isinstance(grid, Mapping):
        grid = [f"{k}={','.join(str(v) for v in values)}" for k, values in grid.items()]
    try:
        return sw.parse_grid(list(grid))
    except sw.GridError as e:
        raise UsageError(str(e)) from None


def _plan_sweep(regimens, grid, sets, seed, backend):
    """The cells of a new sweep, resolved, and their one root seed."""
    from kickctl import sweeps as sw

    if not regimens:
        raise UsageError("missing REGIMEN... (regimen YAML files), or --resume SWEEPDIR")
    check_backend_name(backend)
    grid_items = _grid_items(grid)
    cells = sw.plan_cells([str(r) for r in regimens], grid_items)
    resolved = sw.resolve_cells(cells, list(sets), seed, backend)
    for r in resolved:
        learners_available(r.regimen)
    seeds = {r.regimen.seed for r in resolved}
    if len(seeds) > 1:
        raise UsageError(f"the cells' regimens have different seeds ({', '.join(map(str, sorted(seeds)))}): "
                         "give --seed S for all of them")
    return cells, resolved, grid_items, seeds.pop()


def sweep_plan(regimens: Sequence[Path | str], *, episodes: int, grid: Sequence[str] | Mapping = (),
               sets: Sequence[str] = (), seed: int | None = None, backend: str | None = None) -> dict:
    """``kickctl sweep --dry-run``: the cells of :func:`sweep` with these options, every one checked
    against its backend as the sweep would; nothing written, nothing trained.

    Returns
    -------
    dict
        ``seed`` (the root seed), ``episodes`` and ``cells``: one row per cell (``cell``, ``regimen``,
        ``grid``, ``overrides``, ``backend``, ``budget``, ``planned_trials``).
    """
    from kickctl import sweeps as sw

    cells, resolved, _, root_seed = _plan_sweep(regimens, grid, sets, seed, backend)
    built = sw.backends_for(resolved)
    try:
        sw.check_cells(cells, resolved, built)
    finally:
        for b in built.values():
            b.close()
    rows = [{"cell": c.name, "regimen": c.regimen, "grid": {k: v for k, v in c.grid},
             "overrides": c.overrides(list(sets), seed, backend), "backend": r.regimen.backend,
             "budget": r.regimen.budget, "planned_trials": r.regimen.budget * episodes}
            for c, r in zip(cells, resolved)]
    return {"seed": root_seed, "episodes": episodes, "cells": rows}


def sweep(regimens: Sequence[Path | str], *, episodes: int, grid: Sequence[str] | Mapping = (),
          sets: Sequence[str] = (), seed: int | None = None, backend: str | None = None, executor: str = "local",
          jobs: int | None = None, address: str | None = None, out: Path | str = "runs", name: str | None = None,
          evaluate: bool = True, fsync: bool = True, progress: Callable | None = None,
          should_stop: Callable[[], bool] | None = None, log: Log | None = None,
          on_start: Callable | None = None) -> SweepResult:
    """Train a grid of regimen variants with the same seeds, one run per cell, then evaluate every cell.

    As ``kickctl sweep REGIMEN...``: the cells are the regimens crossed with every ``grid`` key's
    values; every cell is checked before any trial runs, and the sweep folder ``out/name`` holds
    ``sweep.json`` and one run directory per cell.

    Parameters
    ----------
    regimens : sequence of path
    episodes : int
        Episodes of every cell.
    grid : sequence of str or mapping
        ``"KEY=V1,V2,..."`` items (``--grid``), or ``{KEY: [V1, V2, ...]}``.
    sets : sequence of str
        Overrides for every cell.
    seed : int, optional
        Root seed of every cell (default: the regimens' own, which must agree).
    backend, executor, jobs, address, out, name, fsync, progress, should_stop, log
        As for :func:`train`.
    evaluate : bool
        Evaluate the cells after training.
    on_start : callable, optional
        ``on_start(sweep, runs)`` once the sweep is made: its :class:`kickctl.sweeps.Sweep` and the
        ``(run, regimen)`` of its cells.

    Returns
    -------
    SweepResult
        ``sweep`` (its folder and record), ``status``, ``trained`` (a TrainResult per run) and
        ``evaluated``; its table is :func:`kickctl.comparison.sweep_table` of ``sweep.path``.

    Raises
    ------
    UsageError, RegimenError, RunError, BackendError
        See the module docstring; nothing is written.
    """
    from kickctl import sweeps as sw

    cells, resolved, grid_items, root_seed = _plan_sweep(regimens, grid, sets, seed, backend)
    check_peer_placement([r.regimen for r in resolved], executor, None)
    ex = executor_for(executor, jobs, address, {r.regimen.backend for r in resolved})
    built = sw.backends_for(resolved)
    try:
        sw.check_cells(cells, resolved, built)  # every cell checked before any trial runs
        sweep_, runs = sw.create_sweep(out, name, cells, resolved, sets=list(sets), seed=root_seed,
                                       episodes=episodes, backend=backend, grid=grid_items,
                                       executor=executor, jobs=ex.workers, backends=built)
    except BaseException:
        for b in built.values():
            b.close()
        raise
    return _run_sweep(sweep_, runs, ex, built, evaluate=evaluate, fsync=fsync, progress=progress,
                      should_stop=should_stop, log=log, on_start=on_start)


def resume_sweep(path: Path | str, *, jobs: int | None = None, executor: str = "local", address: str | None = None,
                 evaluate: bool = True, fsync: bool = True, progress: Callable | None = None,
                 should_stop: Callable[[], bool] | None = None, log: Log | None = None,
                 on_start: Callable | None = None) -> SweepResult:
    """:func:`resume` of a sweep folder (``kickctl sweep --resume SWEEPDIR``); any other folder is a RunError."""
    from kickctl import sweeps as sw

    sweep_ = sw.open_sweep(path)
    backends_used = {json.loads((sweep_.path / c["run"] / "run.json").read_text()).get("backend")
                     for c in sweep_.record["cells"] if (sweep_.path / c["run"] / "run.json").is_file()}
    ex = executor_for(executor, jobs, address, backends_used)
    runs = sw.resume_sweep(sweep_)
    return _run_sweep(sweep_, runs, ex, {}, evaluate=evaluate, fsync=fsync, progress=progress,
                      should_stop=should_stop, log=log, on_start=on_start)


def _run_sweep(sweep_, runs, ex, built, *, evaluate, fsync, progress, should_stop, log, on_start) -> SweepResult:
    from kickctl import sweeps as sw

    tell(log, f"sweep {sweep_.path}: {len(sweep_.record['cells'])} cell(s) x {int(sweep_.record['episodes'])} "
               f"episode(s), seed {sweep_.record['seed']}, {ex.name} executor"
               + (f", {ex.workers} at once" if ex.workers > 1 else ""))
    ex.lend(built)  # the backends built for the checks train too, where the executor is this process
    try:
        if on_start is not None:
            on_start(sweep_, runs)
        with stopping(should_stop) as stop, ex:
            return sw.run_sweep(sweep_, runs, executor=ex, evaluate=evaluate, progress=progress, should_stop=stop,
                                fsync=fsync, log=log)
    finally:
        for b in built.values():
            b.close()


