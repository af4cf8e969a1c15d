"""Executors: where the episodes of runs are trained.

An executor takes a list of :class:`~kickctl.training.EpisodeJob` and trains
them; the trials an episode logs do not depend on which executor ran it, nor on
how many workers it had (every decision of an episode comes from its own seed).

* :class:`InProcess` -- one after the other in this process (``--jobs 1``; the
  hardware backend, which drives the one robot there is, runs only here).
* :class:`LocalPool` -- ``--jobs N`` worker processes of this machine (``spawn``
  context; a PyBullet client must be created inside each process). Each worker
  builds a backend once and appends every trial to the run's log itself.
* :class:`RayExecutor` -- tasks on a Ray cluster (``pip install -e ".[ray]"``),
  one task an episode. With an address (or ``RAY_ADDRESS``) it attaches to a
  running cluster, otherwise it starts a local instance and stops it at the end.
  Workers need no shared filesystem: they append their trial records, in
  batches, to a trial store (a Ray actor on the driver's node), from which this
  process (the driver) writes every log and summary. A task whose worker dies
  is retried by Ray (``max_retries``); the retry replays everything the store
  holds of its episode (what the driver had logged, and what the dead attempt
  appended) as a resume does: each trial re-derived from the logged prefix and
  checked by the replay comparator (:mod:`kickctl.record`), then the logged
  values used. So a retry on a node with another CPU is accepted, and the log
  continues exactly what was logged.

:func:`kickctl.training.run_jobs` is the entry point; ``progress(kind, key,
payload)`` hears of every trial and every finished episode (see
:data:`kickctl.training.Progress`).
"""

from __future__ import annotations

import os
import queue as _queue
import signal
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from kickctl import stopping
from kickctl.record import TrialRecord, log_entry
from kickctl.runs import Run
from kickctl.training import (BackendSpec, EpisodeJob, EvaluationJob, Progress, build_backend, evaluate_job,
                              finish_episode, run_episode, stream_episode)

__all__ = ["Executor", "InProcess", "LocalPool", "RayExecutor", "make_executor", "EXECUTORS"]

EXECUTORS = ("local", "ray")

#: ``on_result(job.key, evaluation or reason)``, told of each evaluation as it ends
OnResult = Callable[[Any, Any], None]


def _told(out: dict, on_result: OnResult | None, key, res) -> None:
    out[key] = res
    if on_result is not None:
        on_result(key, res)


class Executor:
    """Runs episode jobs; see the module docstring."""

    name = "base"
    #: how many episodes run at once
    workers = 1

    def run(self, jobs: Sequence[EpisodeJob], progress: Progress, should_stop: Callable[[], bool]) -> dict:
        """Train ``jobs``; returns ``{job.key: summary}`` for every job that ended (it wrote them)."""
        raise NotImplementedError

    def evaluate(self, jobs: Sequence[EvaluationJob], on_result: OnResult | None = None) -> dict:
        """Evaluate ``jobs``; returns ``{job.key: evaluation or reason}`` (writes nothing).

        ``on_result(key, result)`` hears of each one as soon as it is done (in the order they end),
        so a caller can write it before the next is done: an evaluation killed half way keeps
        what it had.
        """
        raise NotImplementedError

    def lend(self, backends: dict[BackendSpec, Any]) -> None:
        """Train with ``backends`` (already built by spec: the caller built them for its checks) where
        that is possible, and otherwise close them now.

        :class:`InProcess` trains with them, and the caller still closes them when the executor
        is done; executors whose workers are other processes build their own there, so the lent
        backends are closed here (and ``backends`` emptied) rather than held open while they train.
        """
        for b in backends.values():
            b.close()
        backends.clear()

    def close(self) -> None:
        """Release what the executor holds (backends, a Ray connection)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _trial_report(progress: Progress, key) -> Callable[[str, int, Any], None]:
    def report(stage: str, trials: int, error) -> None:
        progress("trial", key, {"stage": stage, "trials": trials, "error": error})
    return report


# ---------------------------------------------------------------------------
# in this process
# ---------------------------------------------------------------------------

class InProcess(Executor):
    """One episode after the other, here.

    ``backends`` lends already built backends by spec (the caller built them for
    its checks, and closes them); others are built on first use and closed by :meth:`close`.
    """

    name = "local"

    def __init__(self, backends: dict[BackendSpec, Any] | None = None):
        self._lent = dict(backends or {})
        self._built: dict[BackendSpec, Any] = {}

    def lend(self, backends: dict[BackendSpec, Any]) -> None:
        """Train with ``backends`` (the caller closes them); see :meth:`Executor.lend`."""
        self._lent.update(backends)

    def backend(self, spec: BackendSpec):
        if spec in self._lent:
            return self._lent[spec]
        if spec not in self._built:
            self._built[spec] = build_backend(spec)
        return self._built[spec]

    def run(self, jobs, progress, should_stop):
        out = {}
        for job in jobs:
            if should_stop():
                break
            s = run_episode(job, self.backend(job.backend), report=_trial_report(progress, job.key),
                            should_stop=should_stop)
            out[job.key] = s
            progress("finished", job.key, s)
        return out

    def evaluate(self, jobs, on_result=None):
        out: dict = {}
        for job in jobs:  # a signal (kickctl.stopping) stops the one under way at its next condition
            _told(out, on_result, job.key, evaluate_job(job, self.backend(job.backend), stopping.requested))
        return out

    def close(self) -> None:
        for b in self._built.values():
            b.close()
        self._built.clear()


# ---------------------------------------------------------------------------
# worker processes of this machine
# ---------------------------------------------------------------------------

# Worker-process state (ProcessPoolExecutor with the "spawn" context, and Ray workers).
_W: dict[str, Any] = {"backends": {}}


def _worker_backend(spec: BackendSpec):
    """This worker's backend for ``spec``, built on first use and kept for the next episodes."""
    cache = _W["backends"]
    if spec not in cache:
        cache[spec] = build_backend(spec)
    return cache[spec]


#: a pool worker whose parent has been gone this long (s) exits (see _pool_init)
ORPHAN_GRACE = 2.0


def _watch_parent(parent: int) -> None:
    """Exit this worker once its parent is gone (the pool's driver was killed).

    A spawned worker holds both ends of the pool's queues, so it would wait for
    its next job forever. An episode under way notices the lost parent between
    trials (:func:`_pool_should_stop`) and ends, its log complete to the last
    trial; the grace lets it write its summary (atomically) before the exit.
    """
    while os.getppid() == parent:
        time.sleep(0.2)
    time.sleep(ORPHAN_GRACE)
    os._exit(0)


def _pool_init(stop_event, events) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    local = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: local.set())
    parent = os.getppid()
    _W.update(stop=stop_event, events=events, local=local, parent=parent)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="kickctl-orphan-watch").start()


def _pool_should_stop() -> bool:
    return _W["stop"].is_set() or _W["local"].is_set() or os.getppid() != _W["parent"]


def _pool_episode(job: EpisodeJob) -> dict:
    events = _W["events"]

    def report(stage, trials, error):
        events.put(("trial", job.key, {"stage": stage, "trials": trials, "error": error}))

    return run_episode(job, _worker_backend(job.backend), report=report, should_stop=_pool_should_stop)


def _pool_evaluate(job: EvaluationJob) -> dict | str:
    return evaluate_job(job, _worker_backend(job.backend), _pool_should_stop)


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
                    _told(out, on_result, futures[f].key, f.result())
        finally:
            relay_done.set()
        return {job.key: out[job.key] for job in jobs}


def make_executor(name: str = "local", *, jobs: int = 1, address: str | None = None,
                  lend: dict[BackendSpec, Any] | None = None) -> Executor:
    """``local`` (in this process for one job, else a pool) or ``ray``.

    Parameters
    ----------
    name : {"local", "ray"}
    jobs : int
        Episodes at once (``ray``: 0 for as many as the instance or cluster has CPUs).
    address : str, optional
        The Ray cluster to attach to (``ray`` only).
    lend : dict, optional
        Backends already built, by spec, handed to :meth:`Executor.lend`: an executor in this
        process trains with them (the caller closes them), any other closes them at once.
    """
    if name == "local":
        if address is not None:
            raise ValueError("--address is for --executor ray")
        ex = InProcess() if jobs <= 1 else LocalPool(jobs)
    elif name == "ray":
        ex = RayExecutor(jobs=jobs or None, address=address)
    else:
        raise ValueError(f"unknown executor {name!r}; expected one of {', '.join(EXECUTORS)}")
    if lend is not None:
        ex.lend(lend)
    return ex


# ---------------------------------------------------------------------------
# Ray
# ---------------------------------------------------------------------------

def _ray_episode(job: EpisodeJob, store) -> dict:
    """A Ray task: one episode, continued from what the trial store holds of it (the driver's log,
    and on a retry what the dead attempt had appended); its new trials appended to the store."""
    import json

    import ray

    replay = [log_entry(json.loads(line)) for line in ray.get(store.prefix.remote(job.key))]
    appended = [len(replay)]  # lines the store holds of this episode

    def send(batch: list[TrialRecord]) -> None:  # waited for: the trials are in the store before the result is
        ray.get(store.append.remote(job.key, appended[0], [r.line() for r in batch]))
        appended[0] += len(batch)

    return stream_episode(job, _worker_backend(job.backend), replay, on_trials=send)


def _ray_evaluate(job: EvaluationJob) -> dict | str:
    return evaluate_job(job, _worker_backend(job.backend))


class _TrialStore:
    """The trial lines of the episodes under way, per job key: what the driver logged before, and every
    line a task appended since (a Ray actor; the driver writes from it, a retried task replays it)."""

    def __init__(self):
        self.lines: dict[Any, list[str]] = {}
        self.mismatch: dict[Any, str] = {}

    def open(self, key, lines: list[str]) -> None:
        self.lines[key] = list(lines)

    def prefix(self, key) -> list[str]:
        return self.lines[key]

    def append(self, key, start: int, lines: list[str]) -> None:
        have = self.lines[key]
        if start != len(have):  # a task that did not replay what the store held: never appended
            self.mismatch.setdefault(key, f"trials from {start} arrived after trial {len(have) - 1}")
            return
        have.extend(lines)

    def since(self, counts: dict) -> tuple[dict, dict]:
        """The lines past ``counts[key]`` for each key, and the mismatches seen."""
        return ({k: v[counts.get(k, 0):] for k, v in self.lines.items() if len(v) > counts.get(k, 0)},
                dict(self.mismatch))

    def close(self, key) -> None:
        self.lines.pop(key, None)


class _DriverLog:
    """The driver's side of one remotely trained episode: appends the lines the store has received."""

    def __init__(self, job: EpisodeJob):
        self.run = Run(Path(job.run))
        self.log = self.run.trial_log(job.episode, fsync=job.fsync)
        self.lines = [r.line() for r in self.log.existing]
        self.mismatch: str | None = None

    def add(self, lines: list[str]) -> int:
        """Write ``lines`` (those past what is logged). Returns how many were new."""
        for line in lines:
            self.log.append_line(line)
            self.lines.append(line)
        return len(lines)

    def close(self) -> None:
        self.log.close()


#: seconds a Ray address gets to accept a TCP connection before it is called dead
RAY_PROBE_TIMEOUT = 3.0


def probe_ray_address(address: str, timeout: float = RAY_PROBE_TIMEOUT) -> None:
    """Check that something listens at a Ray cluster address before ``ray.init`` is asked to attach.

    ``ray.init`` on a dead address waits for its GCS for a minute or more, printing its own
    log lines about an address it has rewritten; this fails in ``timeout`` seconds with one
    line naming the address as given. ``HOST:PORT`` is a head node's GCS, ``ray://HOST[:PORT]``
    a Ray Client server (port 10001 by default); ``auto`` and ``local`` are Ray's to resolve.
    Raises ``ValueError``.
    """
    text = address.strip()
    if text in ("auto", "local"):
        return
    rest = text[len("ray://"):] if text.startswith("ray://") else text
    if "://" in rest:
        raise ValueError(f"Ray address {address!r}: expected HOST:PORT or ray://HOST[:PORT]")
    if rest.startswith("["):
        host, _, port = rest[1:].partition("]")
        port = port.lstrip(":")
    else:
        host, sep, port = rest.rpartition(":")
        if not sep:
            host, port = rest, ""
    if not port and text.startswith("ray://"):
        port = "10001"
    try:
        port_n = int(port)
    except ValueError:
        raise ValueError(f"Ray address {address!r}: expected HOST:PORT (a port number)") from None
    if not host or not 0 < port_n < 65536:
        raise ValueError(f"Ray address {address!r}: expected HOST:PORT")
    import socket

    try:
        with socket.create_connection((host, port_n), timeout=timeout):
            pass
    except socket.timeout:
        raise ValueError(f"no Ray cluster at {address}: nothing answered at {host}:{port_n} within "
                         f"{timeout:g} s") from None
    except OSError as e:
        raise ValueError(f"no Ray cluster at {address}: cannot connect to {host}:{port_n} "
                         f"({e.strerror or e})") from None


def require_ray():
    """The ``ray`` module; ImportError naming the ``ray`` extra (one line for the user) if it is not installed."""
    try:
        import ray
    except ImportError:
        raise ImportError("--executor ray needs Ray, the 'ray' extra of kickctl, which is not installed here: "
                          "pip install -e \".[ray]\"") from None
    return ray


def ray_init(address: str | None, workers: int | None):
    """Attach to the cluster at ``address`` (or ``RAY_ADDRESS``), else start a local instance.

    Returns True when this call started the instance (and the caller should stop it).
    """
    ray = require_ray()
    if ray.is_initialized():
        return False
    address = address or os.environ.get("RAY_ADDRESS") or None
    quiet = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address is not None:
        probe_ray_address(address)
        ray.init(address=address, **quiet)
        return False
    ray.init(num_cpus=workers or os.cpu_count(), **quiet)
    return True


class RayExecutor(Executor):
    """Episodes as Ray tasks; see the module docstring.

    Parameters
    ----------
    jobs : int, optional
        Episodes at once: the local instance's CPUs when it is started here; on a
        cluster, at most this many tasks are submitted at a time (default: no limit
        beyond the cluster's CPUs).
    address : str, optional
        A running cluster (``ray://...`` or ``HOST:PORT``); default ``RAY_ADDRESS``,
        else a local instance.
    max_retries : int
        Retries of a task whose worker died.
    """

    name = "ray"

    def __init__(self, jobs: int | None = None, address: str | None = None, max_retries: int = 3):
        require_ray()  # ImportError now, before any run or sweep is made, if Ray is not installed
        self.workers = jobs or 0
        self.address = address
        self.max_retries = max_retries
        self._started = None

    def _connect(self):
        if self._started is None:
            self._started = ray_init(self.address, self.workers or None)

    def run(self, jobs, progress, should_stop):
        import json

        import ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        self._connect()
        here = NodeAffinitySchedulingStrategy(node_id=ray.get_runtime_context().get_node_id(), soft=False)
        store = ray.remote(num_cpus=0, scheduling_strategy=here)(_TrialStore).remote()
        task = ray.remote(num_cpus=1, max_retries=self.max_retries)(_ray_episode)
        logs = {job.key: _DriverLog(job) for job in jobs}
        ray.get([store.open.remote(job.key, logs[job.key].lines) for job in jobs])
        waiting = list(jobs)
        running: dict[Any, EpisodeJob] = {}
        limit = self.workers or len(jobs)
        out: dict = {}

        def drain() -> None:
            new, mismatch = ray.get(store.since.remote({k: len(lg.lines) for k, lg in logs.items()}))
            for key, lines in new.items():
                lg = logs[key]
                if lg.add(lines):
                    last = json.loads(lines[-1])
                    progress("trial", key, {"stage": last.get("stage_name"), "trials": len(lg.lines),
                                            "error": last.get("error")})
            for key, why in mismatch.items():
                logs[key].mismatch = logs[key].mismatch or why

        def finish(job: EpisodeJob, summary: dict) -> None:
            lg = logs[job.key]
            if lg.mismatch is not None:
                summary = {**summary, "status": "failed", "error": f"retried episode disagrees: {lg.mismatch}"}
            lg.close()
            store.close.remote(job.key)
            s = finish_episode(lg.run, job.episode, summary)
            out[job.key] = s
            progress("finished", job.key, s)

        try:
            while waiting or running:
                if should_stop():
                    break
                while waiting and len(running) < limit:
                    job = waiting.pop(0)
                    running[task.remote(job, store)] = job
                ready, _ = ray.wait(list(running), num_returns=1, timeout=0.1)
                drain()  # a task's appends are done before its result is ready
                for ref in ready:
                    job = running.pop(ref)
                    try:
                        summary = ray.get(ref)
                    except Exception as e:  # retries used up, or cancelled
                        summary = {"episode": job.episode, "status": "failed",
                                   "error": f"ray task failed: {type(e).__name__}: {e}".splitlines()[0]}
                    drain()
                    finish(job, summary)
            if running:  # stopped: the episodes still running are interrupted (their logs kept)
                for ref in running:
                    ray.cancel(ref)
                for ref, job in running.items():
                    try:
                        ray.get(ref, timeout=10)
                    except Exception:
                        pass
                drain()
                for job in running.values():
                    logs[job.key].close()
        finally:
            for lg in logs.values():
                lg.close()
            ray.kill(store)
        return out

    def evaluate(self, jobs, on_result=None):
        import ray

        if not jobs:
            return {}
        self._connect()
        task = ray.remote(num_cpus=1, max_retries=self.max_retries)(_ray_evaluate)
        running = {task.remote(job): job for job in jobs}
        out: dict = {}
        while running:
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                _told(out, on_result, running.pop(ref).key, ray.get(ref))
        return {job.key: out[job.key] for job in jobs}

    def close(self) -> None:
        if self._started:
            import ray

            ray.shutdown()
        self._started = None
