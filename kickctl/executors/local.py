"""The executors of this machine: :class:`InProcess` (one episode after the other, here) and
:class:`LocalPool` (worker processes of the ``spawn`` context, each writing its episodes' logs).

A pool worker's state (its stop signals, its event queue, its backends) is one
:class:`_PoolWorker`, made by the pool's initializer (:func:`_pool_init`) in each worker
process; the functions the pool runs there read it with :func:`_this_worker`.
"""

from __future__ import annotations

import os
import queue as _queue
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kickctl import stopping
from kickctl.executors.base import Backends, Executor, tell, trial_report
from kickctl.runs import Run
from kickctl.training import BackendSpec, EpisodeJob, EvaluationJob, evaluate_job, finish_episode, run_episode

__all__ = ["InProcess", "LocalPool", "ORPHAN_GRACE"]


class InProcess(Executor):
    """One episode after the other, here.

    ``backends`` lends already built backends by spec (the caller built them for
    its checks, and closes them); others are built on first use and closed by :meth:`close`.
    """

    name = "local"

    def __init__(self, backends: dict[BackendSpec, Any] | None = None):
        self._lent = dict(backends or {})
        self._built = Backends()

    def lend(self, backends: dict[BackendSpec, Any]) -> None:
        """Train with ``backends`` (the caller closes them); see :meth:`Executor.lend`."""
        self._lent.update(backends)

    def backend(self, spec: BackendSpec):
        """The lent backend for ``spec``, else one built here on first use."""
        if spec in self._lent:
            return self._lent[spec]
        return self._built.get(spec)

    def run(self, jobs, progress, should_stop):
        out = {}
        for job in jobs:
            if should_stop():
                break
            s = run_episode(job, self.backend(job.backend), report=trial_report(progress, job.key),
                            should_stop=should_stop)
            out[job.key] = s
            progress("finished", job.key, s)
        return out

    def evaluate(self, jobs, on_result=None):
        out: dict = {}
        for job in jobs:  # a signal (kickctl.stopping) stops the one under way at its next condition
            tell(out, on_result, job.key, evaluate_job(job, self.backend(job.backend), stopping.requested))
        return out

    def close(self) -> None:
        self._built.close()


# ---------------------------------------------------------------------------
# worker processes of this machine
# ---------------------------------------------------------------------------

#: a pool worker whose parent has been gone this long (s) exits (see _pool_init)
ORPHAN_GRACE = 2.0


@dataclass
class _PoolWorker:
    """A pool worker process's state, made once by :func:`_pool_init`.

    ``stop`` is the pool's stop event (the driver's stop request), ``events`` the queue its trial
    reports go to, ``local`` set by a SIGTERM to this worker, ``parent`` the driver's pid.
    """

    stop: Any
    events: Any
    local: threading.Event
    parent: int
    backends: Backends = field(default_factory=Backends)

    def should_stop(self) -> bool:
        """Whether the episode under way ends at its next trial: a stop asked for, or the driver gone."""
        return self.stop.is_set() or self.local.is_set() or os.getppid() != self.parent


#: this process's state when it is a pool worker (None elsewhere)
_worker: _PoolWorker | None = None


def _this_worker() -> _PoolWorker:
    if _worker is None:
        raise RuntimeError("not a LocalPool worker process (its initializer has not run here)")
    return _worker


def _watch_parent(parent: int) -> None:
    """Exit this worker once its parent is gone (the pool's driver was killed).

    A spawned worker holds both ends of the pool's queues, so it would wait for
    its next job forever. An episode under way notices the lost parent between
    trials (:meth:`_PoolWorker.should_stop`) and ends, its log complete to the last
    trial; the grace lets it write its summary (atomically) before the exit.
    """
    while os.getppid() == parent:
        time.sleep(0.2)
    time.sleep(ORPHAN_GRACE)
    os._exit(0)


def _pool_init(stop_event, events) -> None:
    """The pool's initializer: this worker's state, its signals, and the watch on its parent."""
    global _worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    local = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: local.set())
    parent = os.getppid()
    _worker = _PoolWorker(stop=stop_event, events=events, local=local, parent=parent)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="kickctl-orphan-watch").start()


def _pool_episode(job: EpisodeJob) -> dict:
    w = _this_worker()

    def report(stage, trials, error):
        w.events.put(("trial", job.key, {"stage": stage, "trials": trials, "error": error}))

    return run_episode(job, w.backends.get(job.backend), report=report, should_stop=w.should_stop)


def _pool_evaluate(job: EvaluationJob) -> dict | str:
    w = _this_worker()
    return evaluate_job(job, w.backends.get(job.backend), w.should_stop)


class LocalPool(Executor):
    """``workers`` processes of this machine (the ``spawn`` context); each writes the logs of its episodes."""

    name = "local"

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))

    def run(self, jobs, progress, should_stop):
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        ctx = mp.get_context("spawn")
        events = ctx.Queue()
        stop_event = ctx.Event()
        relay_done = threading.Event()

        def relay():  # our flag -> the workers' event
            while not relay_done.is_set():
                if should_stop():
                    stop_event.set()
                    return
                time.sleep(0.05)

        threading.Thread(target=relay, daemon=True).start()
        out = {}
        try:
            with ProcessPoolExecutor(max_workers=min(self.workers, len(jobs)), mp_context=ctx,
                                     initializer=_pool_init, initargs=(stop_event, events)) as pool:
                futures = {pool.submit(_pool_episode, job): job for job in jobs}
                pending = set(futures)
                while pending:
                    done, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
                    while True:
                        try:
                            kind, key, payload = events.get_nowait()
                        except _queue.Empty:
                            break
                        progress(kind, key, payload)
                    for f in done:
                        job = futures[f]
                        try:
                            s = f.result()
                        except Exception as e:  # the worker died
                            s = finish_episode(Run(Path(job.run)), job.episode, {
                                "episode": job.episode, "status": "failed",
                                "error": f"worker failed: {type(e).__name__}: {e}"})
                        out[job.key] = s
                        progress("finished", job.key, s)
        finally:
            relay_done.set()
        return out

    def evaluate(self, jobs, on_result=None):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        if not jobs:
            return {}
        ctx = mp.get_context("spawn")
        out: dict = {}
        stop_event = ctx.Event()
        relay_done = threading.Event()

        def relay():  # a signal here (kickctl.stopping) -> the workers stop at their next condition
            while not relay_done.wait(0.05):
                if stopping.requested():
                    stop_event.set()
                    return

        threading.Thread(target=relay, daemon=True).start()
        try:
            with ProcessPoolExecutor(max_workers=min(self.workers, len(jobs)), mp_context=ctx, initializer=_pool_init,
                                     initargs=(stop_event, ctx.Queue())) as pool:
                futures = {pool.submit(_pool_evaluate, job): job for job in jobs}
                for f in as_completed(futures):
                    tell(out, on_result, futures[f].key, f.result())
        finally:
            relay_done.set()
        return {job.key: out[job.key] for job in jobs}
