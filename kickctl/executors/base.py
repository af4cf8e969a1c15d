"""The executor interface (:class:`Executor`, with :meth:`~Executor.lend`) and
what the executors share: the backend cache of a process that trains, and the progress of a trial."""

from __future__ import annotations

from typing import Any, Callable, Sequence

from kickctl.training import BackendSpec, EpisodeJob, EvaluationJob, Progress, build_backend

__all__ = ["EXECUTORS", "OnResult", "Executor", "Backends", "tell", "trial_report"]

EXECUTORS = ("local", "ray")

#: ``on_result(job.key, evaluation or reason)``, told of each evaluation as it ends
OnResult = Callable[[Any, Any], None]


def tell(out: dict, on_result: OnResult | None, key, res) -> None:
    """Keep ``res`` as ``out[key]`` and tell ``on_result`` of it."""
    out[key] = res
    if on_result is not None:
        on_result(key, res)


def trial_report(progress: Progress, key) -> Callable[[str, int, Any], None]:
    """The ``report(stage, trials, error)`` of :func:`kickctl.training.run_episode`, as a ``trial`` progress event."""
    def report(stage: str, trials: int, error) -> None:
        progress("trial", key, {"stage": stage, "trials": trials, "error": error})
    return report


class Backends:
    """The backends a process trains with, by spec: each built on first use and kept for the next episodes."""

    def __init__(self):
        self._built: dict[BackendSpec, Any] = {}

    def get(self, spec: BackendSpec):
        """The backend for ``spec`` (built now if this process has none yet)."""
        if spec not in self._built:
            self._built[spec] = build_backend(spec)
        return self._built[spec]

    def close(self) -> None:
        """Close every backend built, and forget them."""
        for b in self._built.values():
            b.close()
        self._built.clear()


class Executor:
    """Runs episode jobs; see :mod:`kickctl.executors`."""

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

        :class:`~kickctl.executors.InProcess` trains with them, and the caller still closes them when
        the executor is done; executors whose workers are other processes build their own there, so
        the lent backends are closed here (and ``backends`` emptied) rather than held open while they
        train.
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
