"""The Ray executor (:class:`RayExecutor`): episodes as tasks on a Ray cluster, their trials sent to a
trial store (a Ray actor on the driver's node) from which the driver writes every log.

See :mod:`kickctl.executors` for how a retried task continues its episode. ``import ray`` here is
the Ray package (imports are absolute): this module is ``kickctl.executors.ray``, and it imports
Ray only where it is used, so that importing it needs no Ray.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from kickctl.address import AddressError, parse_host_port
from kickctl.executors.base import Backends, Executor, tell
from kickctl.record import TrialRecord, log_entry
from kickctl.runs import Run
from kickctl.training import EpisodeJob, EvaluationJob, evaluate_job, finish_episode, stream_episode

__all__ = ["RayExecutor", "RAY_PROBE_TIMEOUT", "RAY_CLIENT_PORT", "probe_ray_address", "require_ray", "ray_init"]

#: the backends of this process when it is a Ray worker (a worker process runs many tasks)
_backends = Backends()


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

    return stream_episode(job, _backends.get(job.backend), replay, on_trials=send)


def _ray_evaluate(job: EvaluationJob) -> dict | str:
    return evaluate_job(job, _backends.get(job.backend))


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
#: the port of a Ray Client server, ``ray://HOST`` without one
RAY_CLIENT_PORT = 10001


def probe_ray_address(address: str, timeout: float = RAY_PROBE_TIMEOUT) -> None:
    """Check that something listens at a Ray cluster address before ``ray.init`` is asked to attach.

    ``ray.init`` on a dead address waits for its GCS for a minute or more, printing its own
    log lines about an address it has rewritten; this fails in ``timeout`` seconds with one
    line naming the address as given. ``HOST:PORT`` is a head node's GCS, ``ray://HOST[:PORT]``
    a Ray Client server (port 10001 by default); ``auto`` and ``local`` are Ray's to resolve.
    Raises ``ValueError``.
    """
    if address.strip() in ("auto", "local"):
        return
    try:
        host, port_n = parse_host_port(address, scheme="ray", default_port=RAY_CLIENT_PORT)
    except AddressError as e:
        expected = {"scheme": "HOST:PORT or ray://HOST[:PORT]", "no_port": "HOST:PORT (a port number)",
                    "not_a_number": "HOST:PORT (a port number)"}.get(e.problem, "HOST:PORT")
        raise ValueError(f"Ray address {address!r}: expected {expected}") from None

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
                tell(out, on_result, running.pop(ref).key, ray.get(ref))
        return {job.key: out[job.key] for job in jobs}

    def close(self) -> None:
        if self._started:
            import ray

            ray.shutdown()
        self._started = None
