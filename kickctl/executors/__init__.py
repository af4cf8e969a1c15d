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

The package's modules: :mod:`~kickctl.executors.base` (the interface, :meth:`Executor.lend`), :mod:`~kickctl.executors.local` (:class:`InProcess`, :class:`LocalPool`)
and :mod:`~kickctl.executors.ray` (:class:`RayExecutor`, its trial store and driver log, and
:func:`probe_ray_address`); every public name is served here, and :func:`make_executor` is defined here, above them.

:func:`kickctl.training.run_jobs` is the entry point; ``progress(kind, key,
payload)`` hears of every trial and every finished episode (see
:data:`kickctl.training.Progress`).
"""

from typing import Any

from kickctl.executors.base import EXECUTORS, Executor, OnResult
from kickctl.executors.local import InProcess, LocalPool
from kickctl.executors.ray import RayExecutor, probe_ray_address, ray_init, require_ray
from kickctl.training import BackendSpec

__all__ = ["Executor", "InProcess", "LocalPool", "RayExecutor", "make_executor", "EXECUTORS", "OnResult",
           "probe_ray_address", "ray_init", "require_ray"]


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
