"""kickctl from Python: train, resume, evaluate, sweep and compare, as the command line does them.

Each function takes the options of its command as keyword arguments, checks them as the command
does, writes the same files, and returns what a program can use instead of printing it::

    import kickctl

    trained = kickctl.train("regimens/stand-kick.yaml", backend="analytic", seed=17, episodes=2,
                            sets=["budget=40"], out="runs", name="mine")
    trained.status                        # "completed" | "failed" | "interrupted"
    trained.summaries[0]["trials_total"]  # each episode's summary.json
    table = kickctl.evaluate(trained.run, conditions=50)
    table.episodes[0]["mean_error"]       # each episode's evaluation.json
    kickctl.compare(trained.run, "runs/other").rows

========================  ===================================  ==============================
function                  as                                   returns
========================  ===================================  ==============================
:func:`train`             ``kickctl train REGIMEN``            :class:`TrainResult`
:func:`resume`            ``kickctl train/sweep --resume``     :class:`TrainResult` or
                                                               :class:`SweepResult`
:func:`evaluate`          ``kickctl evaluate RUN``             :class:`Evaluation`
:func:`sweep`             ``kickctl sweep REGIMEN...``         :class:`SweepResult`
:func:`compare`           ``kickctl compare-runs RUN...``      :class:`Comparison`
========================  ===================================  ==============================

:func:`resume_run` and :func:`resume_sweep` are :func:`resume` for the one kind of folder each (what
``kickctl train --resume`` and ``kickctl sweep --resume`` call); :func:`dry_run` and :func:`sweep_plan`
are ``--dry-run``'s.

Input refused before anything is written raises :class:`UsageError` (the CLI's exit 2, or 1 where
``failed``), :class:`kickctl.regimen.RegimenError` (every problem of a regimen, file:line:col),
:class:`kickctl.runs.RunError` (a run or sweep folder that is not one, damaged or busy) or
:class:`kickctl.training.BackendError` (a backend that cannot be built here). Nothing here prints
or exits: ``log`` receives the lines the CLI writes on stderr, ``progress(kind, key, payload)``
the run engine's events (:data:`kickctl.training.Progress`).

``should_stop`` is polled between trials; a :class:`kickctl.training.StopFlag` given there is
entered around the training itself, so SIGINT and SIGTERM stop it after the trial under way
(the run is kept, and :func:`resume` continues it).
"""

from __future__ import annotations

import json
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from kickctl.runs import Run
from kickctl.sweep import SweepResult
from kickctl.training import BackendSpec, TrainResult

__all__ = ["train", "resume", "evaluate", "sweep", "compare", "resume_run", "resume_sweep", "dry_run", "sweep_plan",
           "UsageError",
           "TrainResult", "SweepResult", "Evaluation", "Comparison"]

Log = Callable[[str], None]


class UsageError(Exception):
    """Options or input refused before anything is written, in one line.

    ``failed``: the input is right but nothing can come of it on this machine (an optional package
    missing, a run without a trial to learn from); the CLI exits 1 for these, 2 for the others.
    """

    def __init__(self, message: str, *, failed: bool = False):
        super().__init__(message)
        self.failed = failed


@dataclass
class Evaluation:
    """What :func:`evaluate` computed (and wrote) for a run.

    ``episodes``: episode -> its evaluation (``episodes/NNN/evaluation.json``) or, with ``at``, its
    learning curve (``curve.json``); ``figures``: the images drawn.
    """

    run: Run
    episodes: dict[int, dict]
    at: list[int] | None = None
    figures: list[Path] = field(default_factory=list)


@dataclass
class Comparison:
    """What :func:`compare` computed: ``stats`` as ``kickctl compare-runs --json`` prints it (``runs``,
    ``tests``, and ``plot``, ``curves``, ``curves_plot`` where drawn); ``sweep``: the sweep's table
    when one sweep folder was given (:func:`kickctl.compare.sweep_table`), else None."""

    runs: list[Run]
    stats: dict[str, Any]
    sweep: dict[str, Any] | None = None

    @property
    def rows(self) -> list[dict[str, Any]]:
        """One row of statistics per run (:func:`kickctl.compare.run_stats`)."""
        return self.stats["runs"]


# ---------------------------------------------------------------------------
# the checks train, sweep and evaluate share
# ---------------------------------------------------------------------------

def _tell(log: Log | None, line: str) -> None:
    if log is not None:
        log(line)


def _check_backend_name(backend: str | None) -> None:
    from kickctl.backends import BACKENDS

    if backend is not None and backend not in BACKENDS:
        names = ["pybullet"] + [b for b in BACKENDS if b != "pybullet"]  # the default first, as --help has it
        raise UsageError(f"--backend must be one of {', '.join(names)} (got {backend!r})")


def _learners_available(reg) -> None:
    from kickctl.learning.learners import check_available

    try:
        check_available(reg)
    except ImportError as e:
        raise UsageError(str(e), failed=True) from None


def _backend(spec: BackendSpec):
    """The backend ``spec`` names; a bridge that wants a token we lack (or refuses ours) fails
    here, within seconds and before anything is written, instead of being retried for ever."""
    from kickctl.training import build_backend

    be = build_backend(spec)
    preflight = getattr(be, "preflight", None)
    if preflight is not None:
        try:
            preflight()  # unreachable is fine: the run waits for the bridge (a signal stops it)
        except ValueError as e:  # BridgeAuthError: a missing or wrong token
            be.close()
            raise UsageError(str(e)) from None
    return be


def _executor(name: str, jobs: int | None, address: str | None, backend_names):
    """The executor ``name`` with ``jobs`` and ``address``, checked against the backends it will run.

    ``jobs`` None: one episode at a time locally; with Ray, as many as the instance or cluster has CPUs.
    """
    from kickctl.executors import EXECUTORS, make_executor

    if name not in EXECUTORS:
        raise UsageError(f"--executor must be one of {', '.join(EXECUTORS)} (got {name!r})")
    if address is not None and name != "ray":
        raise UsageError("--address is for --executor ray (a Ray cluster to attach to)")
    if "hardware" in backend_names and (name == "ray" or (jobs or 1) > 1):
        raise UsageError("the hardware backend drives one robot, which kicks one ball at a time: "
                         "use --executor local --jobs 1")
    if name == "ray":
        import os

        from kickctl.executors import probe_ray_address

        where = address or os.environ.get("RAY_ADDRESS") or None
        if where is not None:  # a dead cluster fails here, in seconds, before any run or sweep is made
            try:
                probe_ray_address(where)
            except ValueError as e:
                raise UsageError(str(e) + ("" if address else " (from $RAY_ADDRESS)")) from None
    try:
        return make_executor(name, jobs=jobs or (1 if name == "local" else 0), address=address)
    except ImportError as e:
        raise UsageError(str(e), failed=True) from None


def _check_bridge(bridge: str | None, reg) -> None:
    if bridge is not None and reg.backend != "hardware":
        raise UsageError(f"--bridge is the hardware backend's; this run is on the {reg.backend} backend "
                         "(add --backend hardware, or drop --bridge)")


def _stopping(should_stop):
    """``should_stop`` as a context to train in: a StopFlag (or any context manager) entered, else as it is."""
    return should_stop if hasattr(should_stop, "__enter__") else nullcontext(should_stop)


# ---------------------------------------------------------------------------
# train, resume
# ---------------------------------------------------------------------------

def train(regimen: Path | str, *, backend: str | None = None, seed: int | None = None, episodes: int = 1,
          sets: Sequence[str] = (), out: Path | str = "runs", name: str | None = None, jobs: int | None = None,
          executor: str = "local", address: str | None = None, init_from: Path | str | None = None,
          bridge: str | None = None, fsync: bool = True, figures: bool = False,
          progress: Callable | None = None, should_stop: Callable[[], bool] | None = None,
          log: Log | None = None, on_start: Callable[[Run, Any], None] | None = None) -> TrainResult:
    """Train a regimen: ``episodes`` independent trainings from scratch, written to a new run directory.

    As ``kickctl train REGIMEN``; the options are its flags.

    Parameters
    ----------
    regimen : path
        The regimen YAML file.
    backend : {"pybullet", "analytic", "hardware"}, optional
        Default: the regimen's.
    seed : int, optional
        Root seed (default: the regimen's); episode ``i`` trains from ``SeedSequence(seed).spawn(n)[i]``.
    episodes : int
    sets : sequence of str
        Overrides ``dotted.key=YAML value``, applied in order (``--set``).
    out, name : optional
        The run is ``out/name`` (default name: a timestamp and a random suffix).
    jobs, executor, address : optional
        Where the episodes train (:mod:`kickctl.executors`); the trials do not depend on it.
    init_from : path, optional
        A finished run whose matching episode's learning every episode starts from (``--init-from``).
    bridge : str, optional
        The hardware bridge's address ``tcp://HOST:PORT``.
    fsync : bool
        fsync the trial log after every trial.
    figures : bool
        Draw the run's figures at the end (their paths: ``result.extra["figures"]``); a figure that
        cannot be drawn is a line to ``log``, never an error.
    progress : callable, optional
        ``progress(kind, key, payload)``, the engine's events, ``key`` being ``(run path, episode)``.
    should_stop : callable, optional
        Polled between trials (a :class:`kickctl.training.StopFlag` is entered around the training).
    log : callable, optional
        Receives the lines the CLI writes on stderr (the run made, warnings).
    on_start : callable, optional
        ``on_start(run, regimen)``, once the run is made, before its first trial.

    Returns
    -------
    TrainResult
        ``run`` (:class:`kickctl.runs.Run`), ``status`` (completed | failed | interrupted),
        ``summaries`` (episode -> summary) and ``summary`` (the run's ``summary.json``).

    Raises
    ------
    UsageError, RegimenError, RunError, BackendError
        See the module docstring; nothing is written.
    """
    from kickctl import training

    _check_backend_name(backend)
    plan = training.plan_new(regimen, list(sets), episodes=episodes, seed=seed, backend=backend, bridge=bridge)
    _check_bridge(bridge, plan.regimen)
    return _train(plan, out=out, name=name, regimen_file=str(regimen), jobs=jobs, executor=executor,
                  address=address, init_from=init_from, bridge=None, fsync=fsync, figures=figures,
                  progress=progress, should_stop=should_stop, log=log, on_start=on_start)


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
        See the module docstring; :class:`kickctl.sweep.FingerprintMismatch` (a RunError) when
        a sweep's regimen files changed since.
    """
    from kickctl.sweep import SWEEP_JSON

    if (Path(path) / SWEEP_JSON).is_file():
        return resume_sweep(path, jobs=jobs, executor=executor, address=address, evaluate=evaluate, fsync=fsync,
                            progress=progress, should_stop=should_stop, log=log, on_start=on_start)
    return resume_run(path, jobs=jobs, executor=executor, address=address, bridge=bridge, fsync=fsync,
                      figures=figures, progress=progress, should_stop=should_stop, log=log, on_start=on_start)


def resume_run(path: Path | str, *, jobs: int | None = None, executor: str = "local", address: str | None = None,
               bridge: str | None = None, fsync: bool = True, figures: bool = False,
               progress: Callable | None = None, should_stop: Callable[[], bool] | None = None,
               log: Log | None = None, on_start: Callable[[Run, Any], None] | None = None) -> TrainResult:
    """:func:`resume` of a run directory (``kickctl train --resume RUN``); a sweep folder is a RunError here."""
    from kickctl import training

    plan = training.plan_resume(path)
    if plan.resolved is None:
        run = plan.resumption.run
        n = run.episodes()
        return TrainResult(run, "completed", {i: run.episode_summary(i) for i in range(n)}, run.summary() or {},
                           extra={"already_completed": True})
    _check_bridge(bridge, plan.regimen)
    return _train(plan, out=None, name=None, regimen_file=None, jobs=jobs, executor=executor, address=address,
                  init_from=None, bridge=bridge, fsync=fsync, figures=figures, progress=progress,
                  should_stop=should_stop, log=log, on_start=on_start)


def _train(plan, *, out, name, regimen_file, jobs, executor, address, init_from, bridge, fsync, figures,
           progress, should_stop, log, on_start) -> TrainResult:
    """The run of ``plan`` (:func:`kickctl.training.plan_new` / :func:`~kickctl.training.plan_resume`)
    checked against its backend, made or taken over, and trained."""
    from kickctl import training
    from kickctl.regimen import check_against_backend

    resolved, entropy, n_episodes = plan.resolved, plan.entropy, plan.episodes
    reg = resolved.regimen
    _learners_available(reg)
    ex = _executor(executor, jobs, address, {reg.backend})
    spec = BackendSpec.of(reg, **({"bridge": bridge} if bridge else {}))
    be = _backend(spec)
    try:
        check_against_backend(resolved, be)
        init = training.prepare_init(init_from, resolved, be, episodes=n_episodes) if init_from else None
        if plan.resumption is not None:
            run = plan.resumption.run
            training.take_over(plan.resumption)
        else:
            run = training.create_run(resolved, out=out, name=name, episodes=n_episodes, regimen_file=regimen_file,
                                      overrides=list(plan.overrides), backend_description=be.describe(),
                                      jobs=ex.workers, init=init)
        _tell(log, f"run {run.path}: {reg.task} task on the {reg.backend} backend, {n_episodes} episode(s), "
                   f"seed {entropy}" + (f", initialised from {init.source}" if init_from else ""))
        ex.lend({spec: be})  # the backend built for the checks trains too, where the executor is this process
        if on_start is not None:
            on_start(run, reg)
        with _stopping(should_stop) as stop, ex:
            result = training.train_run(run, reg, executor=ex, progress=progress, should_stop=stop, fsync=fsync,
                                        backend=spec)
    finally:
        be.close()
    if figures:
        result.extra["figures"] = _run_figures(run, result, log)
    return result


def _run_figures(run: Run, result: TrainResult, log: Log | None) -> list[Path]:
    if not any((s.get("trials_total") or 0) > 0 for s in result.summaries.values()):
        return []
    try:
        from kickctl.plots import run_figures

        return run_figures(run)
    except Exception as e:  # a figure is never worth losing a run over
        _tell(log, f"warning: could not draw figures: {type(e).__name__}: {e}")
        return []


def dry_run(regimen: Path | str | None = None, *, resume: Path | str | None = None, backend: str | None = None,
            seed: int | None = None, episodes: int = 1, sets: Sequence[str] = (), bridge: str | None = None,
            jobs: int | None = None, executor: str = "local", address: str | None = None) -> list[dict]:
    """``kickctl train --dry-run``: every first-stage demonstration of a new run of ``regimen`` (or of
    the run at ``resume``) checked against the hardware's safety envelope; nothing moves, nothing is
    written. The options are checked as :func:`train` checks them.

    Returns
    -------
    list of dict
        One row per trajectory (:func:`kickctl.training.dry_run`).

    Raises
    ------
    UsageError
        Also when the backend has no safety envelope (only hardware has).
    """
    from kickctl import training
    from kickctl.regimen import check_against_backend

    if resume is not None:
        plan = training.plan_resume(resume, completed_too=True)
    else:
        _check_backend_name(backend)
        plan = training.plan_new(regimen, list(sets), episodes=episodes, seed=seed, backend=backend, bridge=bridge)
    reg = plan.regimen
    _check_bridge(bridge, reg)
    _learners_available(reg)
    _executor(executor, jobs, address, {reg.backend}).close()
    be = _backend(BackendSpec.of(reg, **({"bridge": bridge} if resume is not None and bridge else {})))
    try:
        check_against_backend(plan.resolved, be)
        try:
            return training.dry_run(reg, be, training.seeds_for(plan.entropy, plan.episodes))
        except TypeError:
            raise UsageError(f"--dry-run needs a backend with a safety envelope (hardware); {reg.backend} has "
                             "none") from None
    finally:
        be.close()


# ---------------------------------------------------------------------------
# evaluate
# ---------------------------------------------------------------------------

def evaluate(run: Run | Path | str, *, conditions: int | None = None, grid: bool = False, seed: int | None = None,
             at: str | Sequence[int] | None = None, figures: bool = False, log: Log | None = None) -> Evaluation:
    """Kick with each episode's learned model, memory frozen, over the regimen's range of conditions.

    As ``kickctl evaluate RUN``: each evaluation is written to ``episodes/NNN/evaluation.json`` and
    the run's ``summary.json`` updated. With ``at``, the model as it stood after its first ``t``
    trials (demonstrations included) for each ``t``, each episode's learning curve written to its
    ``curve.json``.

    Parameters
    ----------
    run : Run or path
        A finished (or stopped) run; a run still training is refused.
    conditions : int, optional
        Number of test conditions (default: the regimen's).
    grid : bool
        Goal points on a grid instead of random.
    seed : int, optional
        Seed of the test conditions (default: the regimen's).
    at : str or sequence of int, optional
        Checkpoints (trial counts, ``"10,25,50"`` or ``[10, 25, 50]``) of the learning curves.
    figures : bool
        Draw the evaluation figure (not with ``at``).
    log : callable, optional
        One line per episode evaluated, and the warnings.

    Returns
    -------
    Evaluation

    Raises
    ------
    UsageError
        Bad checkpoints, a run still running, or (``failed``) a run with no logged trials.
    RunError
        Not a run, or damaged (nothing is written).
    """
    from kickctl.evaluation import curve_run, evaluate_run, parse_checkpoints
    from kickctl.regimen import resolve_regimen

    checkpoints = None
    if at is not None:
        try:
            checkpoints = parse_checkpoints(at if isinstance(at, str) else ",".join(str(t) for t in at))
        except ValueError as e:
            raise UsageError(f"--at: {e}") from None
    run = run if isinstance(run, Run) else Run.open(run)
    status = run.status()
    if status == "running":
        owner = run.lock_owner()
        raise UsageError(f"run {run.path} is still running (process {owner[0] if owner else '?'}); wait for it to end")
    run.check()  # a damaged log or summary is refused before anything is written
    if status != "completed":
        _tell(log, f"warning: run {run.path} is {status}; using the trials it logged")
    reg = resolve_regimen(run.regimen_yaml).regimen
    _learners_available(reg)
    mode = "grid" if grid else None
    be = _backend(BackendSpec.of(reg))
    try:
        if checkpoints is not None:
            results = curve_run(run, reg, be, checkpoints, conditions=conditions, mode=mode, seed=seed, log=log)
        else:
            results = evaluate_run(run, reg, be, conditions=conditions, mode=mode, seed=seed, log=log)
    finally:
        be.close()
    if not results:
        raise UsageError(f"run {run.path} has no logged trials to learn from", failed=True)
    if checkpoints is not None:
        return Evaluation(run, results, checkpoints)
    run.write_summary()
    figs: list[Path] = []
    if figures:
        try:
            from kickctl.plots import evaluation_figure

            figs = [evaluation_figure(run, min(results))]
        except Exception as e:
            _tell(log, f"warning: could not draw the evaluation figure: {type(e).__name__}: {e}")
    return Evaluation(run, results, None, figs)


# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------

def _grid_items(grid: Sequence[str] | Mapping[str, Sequence]) -> list[tuple[str, list[str]]]:
    from kickctl import sweep as sw

    if isinstance(grid, Mapping):
        grid = [f"{k}={','.join(str(v) for v in values)}" for k, values in grid.items()]
    try:
        return sw.parse_grid(list(grid))
    except sw.GridError as e:
        raise UsageError(str(e)) from None


def _plan_sweep(regimens, grid, sets, seed, backend):
    """The cells of a new sweep, resolved, and their one root seed."""
    from kickctl import sweep as sw

    if not regimens:
        raise UsageError("missing REGIMEN... (regimen YAML files), or --resume SWEEPDIR")
    _check_backend_name(backend)
    grid_items = _grid_items(grid)
    cells = sw.plan_cells([str(r) for r in regimens], grid_items)
    resolved = sw.resolve_cells(cells, list(sets), seed, backend)
    for r in resolved:
        _learners_available(r.regimen)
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
    from kickctl import sweep as sw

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
        ``on_start(sweep, runs)`` once the sweep is made: its :class:`kickctl.sweep.Sweep` and the
        ``(run, regimen)`` of its cells.

    Returns
    -------
    SweepResult
        ``sweep`` (its folder and record), ``status``, ``trained`` (a TrainResult per run) and
        ``evaluated``; its table is :func:`kickctl.compare.sweep_table` of ``sweep.path``.

    Raises
    ------
    UsageError, RegimenError, RunError, BackendError
        See the module docstring; nothing is written.
    """
    from kickctl import sweep as sw

    cells, resolved, grid_items, root_seed = _plan_sweep(regimens, grid, sets, seed, backend)
    ex = _executor(executor, jobs, address, {r.regimen.backend for r in resolved})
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
    from kickctl import sweep as sw

    sweep_ = sw.open_sweep(path)
    backends_used = {json.loads((sweep_.path / c["run"] / "run.json").read_text()).get("backend")
                     for c in sweep_.record["cells"] if (sweep_.path / c["run"] / "run.json").is_file()}
    ex = _executor(executor, jobs, address, backends_used)
    runs = sw.resume_sweep(sweep_)
    return _run_sweep(sweep_, runs, ex, {}, evaluate=evaluate, fsync=fsync, progress=progress,
                      should_stop=should_stop, log=log, on_start=on_start)


def _run_sweep(sweep_, runs, ex, built, *, evaluate, fsync, progress, should_stop, log, on_start) -> SweepResult:
    from kickctl import sweep as sw

    _tell(log, f"sweep {sweep_.path}: {len(sweep_.record['cells'])} cell(s) x {int(sweep_.record['episodes'])} "
               f"episode(s), seed {sweep_.record['seed']}, {ex.name} executor"
               + (f", {ex.workers} at once" if ex.workers > 1 else ""))
    ex.lend(built)  # the backends built for the checks train too, where the executor is this process
    try:
        if on_start is not None:
            on_start(sweep_, runs)
        with _stopping(should_stop) as stop, ex:
            return sw.run_sweep(sweep_, runs, executor=ex, evaluate=evaluate, progress=progress, should_stop=stop,
                                fsync=fsync, log=log)
    finally:
        for b in built.values():
            b.close()


# ---------------------------------------------------------------------------
# compare
# ---------------------------------------------------------------------------

def compare(*runs: Run | Path | str, plot: Path | str | None = None,
            curves: Path | str | None = None) -> Comparison:
    """Trials to learn and evaluation errors across episodes, per run, with rank tests between runs.

    As ``kickctl compare-runs RUN...``. Given one sweep folder, its cells are the runs, and the
    comparison holds the sweep's table keyed by its grid values.

    Parameters
    ----------
    *runs : Run or path
        Run directories (or one list of them), or one sweep folder.
    plot : path, optional
        Write box plots and learning curves (a sweep over two keys: heat maps) to this image.
    curves : path, optional
        Write the runs' evaluation mean error against trials (from :func:`evaluate` with ``at``)
        to this image; the curves' statistics go into ``stats["curves"]``.

    Returns
    -------
    Comparison

    Raises
    ------
    UsageError
        A sweep folder with other folders, or ``curves`` where no run has a learning curve.
    RunError
        A folder that is not a run.
    """
    from kickctl.compare import compare as compare_runs
    from kickctl.compare import run_curves, sweep_table
    from kickctl.sweep import SWEEP_JSON

    if len(runs) == 1 and isinstance(runs[0], (list, tuple)):
        runs = tuple(runs[0])
    paths = [r.path if isinstance(r, Run) else Path(r) for r in runs]
    sweeps = [p for p in paths if (p / SWEEP_JSON).is_file()]
    if sweeps and len(paths) > 1:
        raise UsageError("give one sweep folder, or run directories (a sweep's cells are its run directories)")
    table = sweep_table(sweeps[0]) if sweeps else None
    opened = [Run.open(c["run"]) for c in table["cells"]] if table else [Run.open(p) for p in paths]
    stats = compare_runs(opened)
    if plot is not None:
        from kickctl.plots import comparison_figure, sweep_heatmap

        if table is not None and len(table["keys"]) == 2:
            sweep_heatmap(table, plot)
        else:
            comparison_figure(opened, plot)
        stats["plot"] = str(plot)
    if curves is not None:
        from kickctl.plots import curves_figure

        stats["curves"] = {r.path.name: run_curves(r) for r in opened}
        if not any(stats["curves"].values()):
            raise UsageError("no run has learning curves: run kickctl evaluate RUN --at T1,T2,... first")
        curves_figure(opened, curves)
        stats["curves_plot"] = str(curves)
    return Comparison(opened, stats, table)
