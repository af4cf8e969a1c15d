"""The API's runs: :func:`train`, :func:`resume_run` and :func:`dry_run` (``kickctl train``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

from kickctl.api.checks import (Log, UsageError, check_backend_name, check_bridge, check_peer_placement, checked_backend,
                                executor_for, learners_available, stopping, tell)
from kickctl.runs import Run
from kickctl.training import BackendSpec, TrainResult

__all__ = ["train", "resume_run", "dry_run", "TrainResult"]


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

    check_backend_name(backend)
    plan = training.plan_new(regimen, list(sets), episodes=episodes, seed=seed, backend=backend, bridge=bridge)
    check_bridge(bridge, plan.regimen)
    return _train(plan, out=out, name=name, regimen_file=str(regimen), jobs=jobs, executor=executor,
                  address=address, init_from=init_from, bridge=None, fsync=fsync, figures=figures,
                  progress=progress, should_stop=should_stop, log=log, on_start=on_start)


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
    check_bridge(bridge, plan.regimen)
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
    learners_available(reg)
    check_peer_placement([reg], executor, init_from)
    ex = executor_for(executor, jobs, address, {reg.backend})
    spec = BackendSpec.of(reg, **({"bridge": bridge} if bridge else {}))
    be = checked_backend(spec)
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
        tell(log, f"run {run.path}: {reg.task} task on the {reg.backend} backend, {n_episodes} episode(s), "
                   f"seed {entropy}" + (f", initialised from {init.source}" if init_from else ""))
        ex.lend({spec: be})  # the backend built for the checks trains too, where the executor is this process
        if on_start is not None:
            on_start(run, reg)
        with stopping(should_stop) as stop, ex:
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
        tell(log, f"warning: could not draw figures: {type(e).__name__}: {e}")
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
        check_backend_name(backend)
        plan = training.plan_new(regimen, list(sets), episodes=episodes, seed=seed, backend=backend, bridge=bridge)
    reg = plan.regimen
    check_bridge(bridge, reg)
    learners_available(reg)
    executor_for(executor, jobs, address, {reg.backend}).close()
    be = checked_backend(BackendSpec.of(reg, **({"bridge": bridge} if resume is not None and bridge else {})))
    try:
        check_against_backend(plan.resolved, be)
        try:
            return training.dry_run(reg, be, training.seeds_for(plan.entropy, plan.episodes))
        except TypeError:
            raise UsageError(f"--dry-run needs a backend with a safety envelope (hardware); {reg.backend} has "
                             "none") from None
    finally:
        be.close()


