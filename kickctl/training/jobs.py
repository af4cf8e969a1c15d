"""The units of work: what builds a backend in a worker, one episode of one run, one episode's evaluation.

A job is picklable and carries all a worker needs (no files to read: an evaluation's log is read by
the driver); an executor (:mod:`kickctl.executors`) runs it in this process, in a local worker
process or in a Ray task. :func:`run_episode` trains an episode here, appending each trial to the
run's log; :func:`stream_episode` hands the records back to the driver (a remote worker);
:func:`evaluate_job` evaluates one episode and writes nothing.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from kickctl.record import TrialRecord, UnreachableGoal, as_records
from kickctl.runs import Run, machine_fingerprint
from kickctl.tasks import Task, get_task, task_of
from kickctl.training.lifecycle import finish_episode

__all__ = ["BackendError", "BackendSpec", "stdout_to_stderr", "build_backend", "seeds_for", "EpisodeJob",
           "episode_jobs", "run_episode", "stream_episode", "EvaluationJob", "evaluation_jobs", "evaluate_job"]


class BackendError(RuntimeError):
    """A backend could not be set up.

    ``usage`` is True when its options are wrong (the user's input: exit 2),
    False when it is not available here (not installed, not reachable: exit 1).
    """

    def __init__(self, message: str, *, usage: bool):
        super().__init__(message)
        self.usage = usage


@dataclass(frozen=True)
class BackendSpec:
    """What builds a backend: its name, the task, and its options (hashable, picklable).

    ``task`` is the :class:`~kickctl.tasks.Task` itself, as the regimen changes it
    (:func:`kickctl.tasks.task_of`: a moved goal, narrowed ranges), so that a worker
    process or a Ray task builds exactly that world; a task's name is taken as the
    registry's task.
    """

    name: str
    task: Task
    options: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self):
        if isinstance(self.task, str):
            object.__setattr__(self, "task", get_task(self.task))

    @classmethod
    def of(cls, regimen, **extra) -> "BackendSpec":
        opts = dict(regimen.backend_options)
        opts.update(extra)
        return cls(regimen.backend, task_of(regimen), tuple(sorted(opts.items())))


@contextmanager
def stdout_to_stderr():
    """Send what C libraries print to fd 1 (PyBullet's build banner) to stderr, keeping stdout for results."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (e.g. under a test runner)
        yield
        return
    try:
        os.dup2(2, 1)
        yield
    finally:
        try:
            sys.stdout.flush()
        except ValueError:
            pass
        os.dup2(saved, 1)
        os.close(saved)


def build_backend(spec: BackendSpec):
    """Create the backend ``spec`` names; raises :class:`BackendError` with a one-line reason."""
    from kickctl.backends import make_backend

    try:
        with stdout_to_stderr():
            return make_backend(spec.name, spec.task, **dict(spec.options))
    except (TypeError, ValueError) as e:
        raise BackendError(f"cannot set up the {spec.name} backend for task {spec.task.name!r}: {e}",
                           usage=True) from None
    except ImportError as e:
        raise BackendError(f"the {spec.name} backend is not available: {e}", usage=False) from None
    except OSError as e:
        raise BackendError(f"cannot reach the {spec.name} backend: {e}", usage=False) from None


def seeds_for(entropy: int, episodes: int) -> list[np.random.SeedSequence]:
    """Episode seeds: ``SeedSequence(entropy).spawn(episodes)`` (episode i's seed does not depend on n)."""
    return np.random.SeedSequence(entropy).spawn(episodes)


# ---------------------------------------------------------------------------
# one episode
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class EpisodeJob:
    """One episode of one run: everything a worker needs (picklable)."""

    run: str                        # the run directory
    episode: int
    regimen: Any                    # Regimen
    seed: np.random.SeedSequence
    backend: BackendSpec
    fsync: bool = True
    carried: Any = None             # kickctl.evaluation.Carried: what an initialised episode starts from

    @property
    def key(self) -> tuple[str, int]:
        return (self.run, self.episode)


def episode_jobs(run: Run, regimen, *, episodes: Sequence[int] | None = None, fsync: bool = True,
                 backend: BackendSpec | None = None) -> list[EpisodeJob]:
    """Jobs for the episodes of ``run`` that are not done (or for ``episodes``)."""
    from kickctl.evaluation import carried_of

    info = run.info()
    seeds = seeds_for(int(info["seed_entropy"]), int(info["episodes"]))
    spec = backend or BackendSpec.of(regimen)
    todo = [i for i in range(len(seeds)) if not run.episode_done(i)] if episodes is None else list(episodes)
    return [EpisodeJob(str(run.path), i, regimen, seeds[i], spec, fsync, carried_of(run, i)) for i in todo]


def _summary_base(job: EpisodeJob, resumed_after: int) -> dict:
    seed = job.seed
    # which machine trained it (a Ray worker, a resume elsewhere): the last bits of its values are that machine's
    return {"episode": job.episode, "seed": {"entropy": seed.entropy, "spawn_key": list(seed.spawn_key)},
            "resumed_after": resumed_after, "machine": machine_fingerprint()}


def _episode_summary(job: EpisodeJob, backend, replay, on_trial, should_stop, episode_dir=None) -> dict:
    """Train (or continue) one episode; the summary, whatever happens (never raises but for bugs of ours)."""
    from kickctl.training.episode import ResumeMismatch, train_episode

    base = _summary_base(job, len(as_records(replay)))
    t0 = time.time()
    try:
        prior = None if job.carried is None else job.carried.prior(job.regimen, backend.h_space)
        result = train_episode(job.regimen, backend, job.seed, on_trial=on_trial, replay=replay,
                               should_stop=should_stop, prior=prior, episode_dir=episode_dir)
        summary = {**base, **result.summary()}
    except ResumeMismatch as e:
        summary = {**base, "status": "failed", "error": f"the logged trials do not match the regimen: {e}"}
    except KeyboardInterrupt:
        summary = {**base, "status": "interrupted"}
    except Exception as e:  # a backend or learner failure fails this episode, not the others
        summary = {**base, "status": "failed", "error": f"{type(e).__name__}: {e}",
                   "traceback": traceback.format_exc(limit=20)}
    summary.setdefault("wall_time", time.time() - t0)
    return summary


def run_episode(job: EpisodeJob, backend, *, report: Callable[[str, int, Any], None] | None = None,
                should_stop: Callable[[], bool] | None = None) -> dict:
    """Train (or resume) one episode here, appending each trial to the run's log as it happens.

    Each trial is written, flushed and fsynced to ``episodes/NNN/trials.jsonl``
    before the next one runs; a log from an earlier, interrupted execution is
    replayed first (its trials are verified, not run again). Writes and returns
    the episode's summary. ``report(stage_name, trials, error)`` is called
    after every new trial.
    """
    run = Run(Path(job.run))
    log = run.trial_log(job.episode, fsync=job.fsync)

    def on_trial(rec: TrialRecord | UnreachableGoal) -> None:
        log.append(rec)
        if report is not None and isinstance(rec, TrialRecord):
            report(rec.stage_name, rec.trial + 1, rec.error)

    try:
        summary = _episode_summary(job, backend, log.existing, on_trial, should_stop, run.episode_dir(job.episode))
    finally:
        log.close()
    return finish_episode(run, job.episode, summary)


def stream_episode(job: EpisodeJob, backend, replay: Sequence[dict], *,
                   on_trials: Callable[[list[TrialRecord]], None], batch_seconds: float = 0.2,
                   should_stop: Callable[[], bool] | None = None) -> dict:
    """Train (or resume) one episode without touching the run directory (a remote worker).

    New trial records are handed to ``on_trials`` in batches, at least every
    ``batch_seconds`` and at the end; the caller (the driver) writes them. The
    summary is returned, not written.
    """
    pending: list[dict] = []
    last = [time.monotonic()]

    def on_trial(rec: TrialRecord) -> None:
        pending.append(rec)
        now = time.monotonic()
        if now - last[0] >= batch_seconds:
            on_trials(list(pending))
            pending.clear()
            last[0] = now

    try:
        summary = _episode_summary(job, backend, list(replay), on_trial, should_stop)
    finally:
        if pending:
            on_trials(list(pending))
    return summary


# ---------------------------------------------------------------------------
# evaluation of episodes (frozen memory), as jobs
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class EvaluationJob:
    """Evaluate one episode from its trial log (read by the driver, so a worker needs no files).

    With ``at`` (ascending trial counts) the job is the episode's learning curve
    (:func:`kickctl.evaluation.evaluate_curve`), written to ``curve.json``;
    without, its final model's evaluation, written to ``evaluation.json``.
    """

    run: str
    episode: int
    regimen: Any
    backend: BackendSpec
    records: tuple
    training_status: str | None = None
    conditions: int | None = None
    mode: str | None = None
    seed: int | None = None
    carried: Any = None             # kickctl.evaluation.Carried of an initialised episode
    at: tuple[int, ...] | None = None

    @property
    def key(self) -> tuple[str, int]:
        return (self.run, self.episode)


def evaluation_jobs(run: Run, regimen, *, conditions: int | None = None, mode: str | None = None,
                    seed: int | None = None, episodes: Sequence[int] | None = None,
                    backend: BackendSpec | None = None, at: Sequence[int] | None = None) -> list[EvaluationJob]:
    """One job per episode of ``run`` (or of ``episodes``); every log and summary is read here,
    before anything is written, so a damaged one (RunError) leaves the run as it is. With ``at``,
    learning-curve jobs."""
    from kickctl.evaluation import carried_of

    todo = list(episodes if episodes is not None else range(run.episodes()))
    spec = backend or BackendSpec.of(regimen)
    logs = {i: tuple(run.trials(i)) for i in todo}
    status = {i: (run.episode_summary(i) or {}).get("status") for i in todo}
    carried = {i: carried_of(run, i) for i in todo}
    at = None if at is None else tuple(int(t) for t in at)
    return [EvaluationJob(str(run.path), i, regimen, spec, logs[i], status[i], conditions, mode, seed, carried[i],
                          at)
            for i in todo]


#: What :func:`evaluate_job` gives for an evaluation a signal stopped (at a condition boundary).
EVALUATION_STOPPED = "stopped before its evaluation ended"


def evaluate_job(job: EvaluationJob, backend, should_stop: Callable[[], bool] | None = None) -> dict | str:
    """The evaluation (or learning curve) of one episode, or why there is none; writes nothing.

    ``should_stop`` is polled before each condition; once true, the result is
    :data:`EVALUATION_STOPPED` (a part of an evaluation is not kept).
    """
    from kickctl.evaluation import EvaluationStopped, evaluate_curve, evaluate_episode

    if should_stop is not None and should_stop():
        return EVALUATION_STOPPED
    folder = Run(Path(job.run)).episode_dir(job.episode)   # an RL or ES peer's policy checkpoints
    try:
        if job.at is not None:
            if not job.records:
                return "no trials logged"
            return evaluate_curve(job.regimen, backend, job.records, job.at, episode=job.episode,
                                  conditions=job.conditions, mode=job.mode, seed=job.seed, carried=job.carried,
                                  should_stop=should_stop, episode_dir=folder)
        return evaluate_episode(job.regimen, backend, job.records, episode=job.episode,
                                training_status=job.training_status, conditions=job.conditions, mode=job.mode,
                                seed=job.seed, carried=job.carried, should_stop=should_stop,
                                episode_dir=folder)
    except EvaluationStopped:
        return EVALUATION_STOPPED
