"""The checks the API's functions share, and its one error: :class:`UsageError`.

Each check names the command line's flag (``--backend``, ``--executor``, ...), which is also the
keyword argument of the same name.
"""

from __future__ import annotations

from contextlib import nullcontext
from typing import Callable

from kickctl.training import BackendSpec

__all__ = ["UsageError", "Log", "tell", "check_backend_name", "learners_available", "checked_backend",
           "executor_for", "check_bridge", "stopping"]

Log = Callable[[str], None]


class UsageError(Exception):
    """Options or input refused before anything is written, in one line.

    ``failed``: the input is right but nothing can come of it on this machine (an optional package
    missing, a run without a trial to learn from); the CLI exits 1 for these, 2 for the others.
    """

    def __init__(self, message: str, *, failed: bool = False):
        super().__init__(message)
        self.failed = failed




def tell(log: Log | None, line: str) -> None:
    if log is not None:
        log(line)


def check_backend_name(backend: str | None) -> None:
    from kickctl.backends import BACKENDS

    if backend is not None and backend not in BACKENDS:
        names = ["pybullet"] + [b for b in BACKENDS if b != "pybullet"]  # the default first, as --help has it
        raise UsageError(f"--backend must be one of {', '.join(names)} (got {backend!r})")


def learners_available(reg) -> None:
    from kickctl.learning.learners import check_available

    try:
        check_available(reg)
    except ImportError as e:  # a missing extra: bad set-up, exit 2, as for Ray and MLflow
        raise UsageError(str(e)) from None


def checked_backend(spec: BackendSpec):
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


def check_peer_placement(regimens, executor: str, init_from) -> None:
    """Refuse, before anything is made, what a deep-RL or evolution-strategy peer (``learner: {kind: sb3 |
    cmaes}``) cannot do: it keeps its policy checkpoints in the run's episode folders, so it runs on the
    local executors only, and it learns from its own kicks, so ``--init-from`` does not apply."""
    from kickctl.regimen.schema import RL_KINDS

    kinds = sorted({r.learner.kind for r in regimens if r.learner.kind in RL_KINDS})
    if not kinds:
        return
    if executor == "ray":
        raise UsageError(f"learner kind {kinds[0]!r} keeps its policy checkpoints in the run's episode folders: "
                         "use --executor local (any --jobs), not ray")
    if init_from is not None:
        raise UsageError(f"learner kind {kinds[0]!r} learns from its own kicks: --init-from does not apply")


def executor_for(name: str, jobs: int | None, address: str | None, backend_names):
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
    except ImportError as e:  # an executor this install lacks: named like an unknown one, nothing made
        raise UsageError(str(e)) from None


def check_bridge(bridge: str | None, reg) -> None:
    if bridge is not None and reg.backend != "hardware":
        raise UsageError(f"--bridge is the hardware backend's; this run is on the {reg.backend} backend "
                         "(add --backend hardware, or drop --bridge)")


def stopping(should_stop):
    """``should_stop`` as a context to train in: a StopFlag (or any context manager) entered, else as it is."""
    return should_stop if hasattr(should_stop, "__enter__") else nullcontext(should_stop)


