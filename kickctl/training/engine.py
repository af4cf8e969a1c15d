"""The run engine's orchestration: train the episodes of runs, evaluate episodes, stop on a signal.

:func:`train_runs` hands every unfinished episode of some runs to one executor call and finishes
each run as its last episode ends; :func:`evaluate_jobs` evaluates episodes and writes each result
as it ends; :class:`StopFlag` turns SIGINT and SIGTERM into a stop the episodes poll;
:func:`dry_run` checks a hardware run's demonstrations and moves nothing.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from kickctl import stopping
from kickctl.io import jsonable
from kickctl.runs import Run
from kickctl.training.jobs import BackendSpec, EpisodeJob, EvaluationJob, episode_jobs
from kickctl.training.lifecycle import TrainResult, finish_run

__all__ = ["Progress", "evaluate_jobs", "StopFlag", "run_jobs", "train_runs", "train_run", "dry_run"]

#: A progress event: ``(kind, key, payload)``; ``key`` is ``(run path, episode)``.
#: kinds: ``"resumed"`` (payload: trials already logged), ``"trial"`` (payload: dict with
#: ``stage``, ``trials``, ``error``), ``"finished"`` (payload: the episode's summary).
Progress = Callable[[str, tuple[str, int], Any], None]


def evaluate_jobs(executor, jobs: Sequence[EvaluationJob], *,
                  log: Callable[[str], None] | None = None) -> dict[tuple[str, int], dict]:
    """Evaluate ``jobs`` with ``executor``; write each ``evaluation.json`` (``curve.json`` for a
    learning-curve job) and each run's summary.

    Each file is written as its evaluation ends, so an interrupted call keeps those done. Returns
    ``{key: evaluation}`` of the episodes evaluated, in the order of ``jobs`` (an episode with
    nothing to kick with is reported to ``log`` and left out).
    """
    from kickctl.evaluation import curve_line, evaluation_line

    several = len({job.run for job in jobs}) > 1  # a sweep: say which run
    by_key = {job.key: job for job in jobs}
    out: dict = {}
    runs: dict[str, Run] = {}

    def write(key, res) -> None:  # as each one ends: a killed evaluation keeps those done
        job = by_key[key]
        where = f"{Path(job.run).name} " if several else ""
        if isinstance(res, str):
            if log:
                log(f"{where}episode {job.episode:03d}: {res}; not evaluated")
            return
        run = runs.setdefault(job.run, Run(Path(job.run)))
        if job.at is not None:
            run.write_curve(job.episode, res)
        else:
            run.write_evaluation(job.episode, res)
        out[key] = res
        if log:
            log(where + (curve_line(res) if job.at is not None else evaluation_line(res)))

    if jobs:
        executor.evaluate(list(jobs), on_result=write)
    for run in runs.values():
        run.write_summary()
    return {job.key: out[job.key] for job in jobs if job.key in out}


# ---------------------------------------------------------------------------
# stopping
# ---------------------------------------------------------------------------

class StopFlag:
    """A flag the episodes poll between trials; as a context manager it is set by SIGINT and SIGTERM.

    A second Ctrl-C raises KeyboardInterrupt. ``on_signal(name)`` is told when a
    signal sets the flag (the CLI prints a line). Setting the flag also makes the
    process-wide stop request of :mod:`kickctl.stopping`, which code that waits (the
    hardware client's reconnection and ready loops) polls, so one signal stops a run
    that is waiting too.
    """

    def __init__(self, on_signal: Callable[[str], None] | None = None):
        self.event = threading.Event()
        self.signal: int | None = None
        self.on_signal = on_signal
        self._old: dict[int, Any] = {}

    def _handler(self, signum, frame):
        if self.event.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signum
        self.event.set()
        stopping.request()
        if self.on_signal is not None:
            self.on_signal(signal.Signals(signum).name)

    def __enter__(self):
        stopping.clear()
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()
        stopping.clear()
        return False

    def set(self) -> None:
        self.event.set()
        stopping.request()

    def __call__(self) -> bool:
        return self.event.is_set()


# ---------------------------------------------------------------------------
# a whole run
# ---------------------------------------------------------------------------

def run_jobs(executor, jobs: Sequence[EpisodeJob], *, progress: Progress | None = None,
             should_stop: Callable[[], bool] | None = None) -> dict:
    """Train ``jobs`` with ``executor`` (:mod:`kickctl.executors`); ``{key: summary}`` of the episodes
    that ended. Each job's trials already logged are reported first (``"resumed"``)."""
    progress = progress or (lambda *_: None)
    should_stop = should_stop or (lambda: False)
    for job in jobs:
        progress("resumed", job.key, len(Run(Path(job.run)).trials(job.episode)))
    if not jobs:
        return {}
    return executor.run(list(jobs), progress, should_stop)


def train_runs(runs: Sequence[tuple[Run, Any]], *, executor, progress: Progress | None = None,
               should_stop: Callable[[], bool] | None = None, fsync: bool = True,
               backends: Sequence[BackendSpec | None] | None = None,
               on_run_done: Callable[[TrainResult], None] | None = None) -> list[TrainResult]:
    """Run every episode of each ``(run, regimen)`` that is not done, all in one executor call.

    A run's final status and ``summary.json`` are written as soon as its last
    episode ends (``on_run_done`` is told); when the stop flag ends the call, the
    runs not finished by then are marked interrupted. The caller holds each run's
    lock (:func:`create_run`, or :func:`take_over` for a resumed run). An
    unexpected failure of ours marks the unfinished runs failed before it propagates.
    """
    t0 = time.perf_counter()
    should_stop = should_stop or (lambda: False)
    backends = list(backends) if backends is not None else [None] * len(runs)
    by_path = {str(run.path): run for run, _ in runs}
    jobs: list[EpisodeJob] = []
    left: dict[str, set[int]] = {}
    summaries: dict[str, dict[int, dict]] = {}
    results: dict[str, TrainResult] = {}
    for (run, regimen), spec in zip(runs, backends):
        mine = episode_jobs(run, regimen, fsync=fsync, backend=spec)
        jobs += mine
        left[str(run.path)] = {j.episode for j in mine}
        summaries[str(run.path)] = {i: run.episode_summary(i) for i in range(run.episodes()) if run.episode_done(i)}

    def done(path: str) -> None:
        results[path] = res = finish_run(by_path[path], summaries[path], False, t0)
        if on_run_done is not None:
            on_run_done(res)

    def on_event(kind: str, key, payload) -> None:
        if kind == "finished":
            path, ep = key
            summaries[path][ep] = payload
            left[path].discard(ep)
            if not left[path] and path not in results:
                done(path)
        if progress is not None:
            progress(kind, key, payload)

    try:
        for path, eps in left.items():
            if not eps:  # nothing left to train (a resumed run whose episodes are all done)
                done(path)
        interrupted = False
        try:
            run_jobs(executor, jobs, progress=on_event, should_stop=should_stop)
            interrupted = should_stop()
        except KeyboardInterrupt:
            interrupted = True
        for path in left:
            if path not in results:
                results[path] = res = finish_run(by_path[path], summaries[path], interrupted, t0)
                if on_run_done is not None:
                    on_run_done(res)
    except Exception as e:
        for path, run in by_path.items():
            if path not in results and run.info().get("status") == "running" \
                    and (run.lock_owner() or (None,))[0] == os.getpid():
                run.finish("failed", error=f"{type(e).__name__}: {e}")
        raise
    return [results[str(run.path)] for run, _ in runs]


def train_run(run: Run, regimen, *, executor, progress: Progress | None = None,
              should_stop: Callable[[], bool] | None = None, fsync: bool = True,
              backend: BackendSpec | None = None) -> TrainResult:
    """:func:`train_runs` for one run."""
    return train_runs([(run, regimen)], executor=executor, progress=progress, should_stop=should_stop,
                      fsync=fsync, backends=[backend])[0]


# ---------------------------------------------------------------------------
# dry run (hardware): check every first-stage demonstration, move nothing
# ---------------------------------------------------------------------------

def dry_run(regimen, backend, seeds: Sequence[np.random.SeedSequence]) -> list[dict]:
    """Check each episode's first-stage demonstration trajectories against the backend's safety envelope.

    Returns one row per trajectory (``episode``, ``stage``, ``stage_name``,
    ``x0``, ``h``, ``ok``, ``reason``, ``check``). Raises TypeError if the
    backend has no envelope to check against.
    """
    from kickctl.backends.contract import TrajectoryChecker
    from kickctl.training.demonstrations import plan_demonstrations

    if not isinstance(backend, TrajectoryChecker):
        raise TypeError(f"the {regimen.backend} backend has no safety envelope (hardware has)")
    rows = []
    for e, s in enumerate(seeds):
        for stage, x0, h in plan_demonstrations(regimen, backend, s):
            chk = backend.check_trajectory(x0, h)
            rows.append({"episode": e, "stage": int(stage), "stage_name": regimen.stages[int(stage)].name,
                         "x0": jsonable(x0), "h": jsonable(h), "ok": bool(chk.ok), "reason": chk.reason,
                         "check": jsonable(chk.to_dict())})
    return rows
