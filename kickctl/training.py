"""The run engine: start, resume and run the episodes of runs.

``kickctl train`` and ``kickctl sweep`` are argument checks and printing on top
of this module; ``benchmarks/paper.py`` calls it directly. Nothing here parses a
command line or prints.

The unit of work is one *episode* of one run (:class:`EpisodeJob`): learning
inside an episode is sequential, episodes are independent trainings from
scratch. An executor (:mod:`kickctl.executors`) runs a list of jobs, in this
process, in a pool of local worker processes or on a Ray cluster; whichever it
is, an episode's trials depend only on its regimen, its seed and its backend,
so the trial logs are the same bit for bit.

A run's lifecycle::

    init = prepare_init(other_run, resolved, backend, episodes=n)   # only for --init-from
    run = create_run(resolved, out=..., episodes=n, init=init, ...)  # or: prepared = prepare_resume(path)
    result = train_run(run, resolved.regimen, executor=..., progress=..., should_stop=...)

A run made with :func:`prepare_init` (``kickctl train --init-from RUN``) starts
every episode from the model of the other run's matching episode (or of its
episode 0): that model becomes the frozen prior of the episode's stack, and the
episode's first stage learns where to aim it
(:func:`kickctl.learning.episode.train_episode`'s ``prior``). Why not the other
run's experiences themselves: an experience is ``(x0, xf) -> h``, and once the
goal has moved the same ``(x0, h)`` lands elsewhere, so the carried experiences
would contradict the new ones at the same input, for good. Frozen as a prior
they say instead "this is how to kick for that point of the old goal", and what
is learned is which point to ask it for, a smooth map between goal points that
needs few trials. The carried log is copied into the run (``init/``, its sha256
in ``run.json``), so resuming and evaluating the run rebuild the model exactly
as it was trained, without the other run.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from kickctl import stopping
from kickctl.record import TrialRecord
from kickctl.runs import Run, RunError, jsonable, machine_fingerprint, now_iso, write_text_atomic
from kickctl.tasks import Task, get_task, task_of

__all__ = [
    "BackendSpec", "BackendError", "EpisodeJob", "EvaluationJob", "InitFrom", "Progress", "Resumption", "StopFlag",
    "TrainResult", "build_backend", "create_run", "prepare_init", "prepare_resume", "take_over", "episode_jobs",
    "run_jobs",
    "train_run", "train_runs", "run_episode", "stream_episode", "finish_episode", "run_status", "evaluation_jobs",
    "evaluate_job", "evaluate_jobs", "dry_run", "stdout_to_stderr", "seeds_for",
]

#: A progress event: ``(kind, key, payload)``; ``key`` is ``(run path, episode)``.
#: kinds: ``"resumed"`` (payload: trials already logged), ``"trial"`` (payload: dict with
#: ``stage``, ``trials``, ``error``), ``"finished"`` (payload: the episode's summary).
Progress = Callable[[str, tuple[str, int], Any], None]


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
# runs: create, resume
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class InitFrom:
    """What a run made with ``--init-from`` carries over (:func:`prepare_init`): the other run's
    resolved regimen and, per episode of the new run, the log of the other run's episode it starts from."""

    source: Path
    regimen_text: str
    logs: tuple[tuple[int, bytes, int], ...]    # per new episode: (the other run's episode, its log, its trials)
    record: dict                                # what run.json records under "init_from"


def prepare_init(source: Path | str, resolved, backend, *, episodes: int) -> InitFrom:
    """Check that the run at ``source`` can initialise ``episodes`` episodes of ``resolved`` on ``backend``.

    Episode ``i`` starts from the other run's episode ``i`` if it has one, else from its
    episode 0. Every log is read here, before anything is made.

    Raises
    ------
    RunError
        If ``source`` is not a finished run, was itself initialised, or was trained for
        another task or another h space (a different backend or parameterisation), or
        an episode it would start from has nothing to kick with; or if this regimen's
        first stage, which aims the carried model, is not learned by LWR.
    """
    import hashlib

    from kickctl.evaluation import Carried
    from kickctl.regimen import RegimenError, regimen_from_text

    first = resolved.regimen.stages[0]
    kind = first.strategy if first.strategy in ("creps", "gpreps") else resolved.regimen.learner_for(first).kind
    if kind != "lwr":
        raise RunError(f"--init-from: this regimen's first stage ({first.name!r}) learns by {kind}; the first stage "
                       "aims the carried model, which only the LWR learner does")
    src = Run.open(source)
    status = src.status()
    if status in ("running", "crashed"):
        raise RunError(f"--init-from {src.path}: the run is {status}; initialise from a finished run")
    src.check()
    info = src.info()
    if info.get("init_from"):
        raise RunError(f"--init-from {src.path}: that run was itself initialised (from {info['init_from'].get('run')}); "
                       "initialise from a run trained from scratch")
    task = task_of(resolved.regimen)
    if info.get("task") != task.name:
        raise RunError(f"--init-from {src.path}: that run learned task {info.get('task')!r}, this regimen's is "
                       f"{task.name!r}; a memory carries over only to the same task")
    desc = info.get("backend_description") or {}
    theirs = [(c.get("name"), c.get("low"), c.get("high")) for c in desc.get("h", [])]
    ours = [(c.name, c.low, c.high) for c in backend.h_space.components]
    if theirs != ours or list(desc.get("h_nominal", [])) != list(backend.h_space.nominal):
        names = ", ".join(str(n) for n, _, _ in theirs) or "unknown"
        raise RunError(f"--init-from {src.path}: that run's h space ({info.get('backend')} backend: {names}) is not "
                       f"this run's ({backend.name} backend: {', '.join(backend.h_space.names)}); a memory "
                       "carries over only to the same h space")
    text = src.regimen_yaml.read_text(encoding="utf-8")
    try:
        regimen = regimen_from_text(text, str(src.regimen_yaml)).regimen
    except RegimenError as e:
        raise RunError(f"--init-from {src.path}: its regimen.yaml is not valid: {e}") from None
    logs, entries = [], []
    for i in range(episodes):
        j = i if i < src.episodes() else 0
        data = src.trials_path(j).read_bytes() if src.trials_path(j).exists() else b""
        records = src.trials(j)
        if not Carried(regimen, tuple(records)).model(backend.h_space).usable:
            raise RunError(f"--init-from {src.path}: its episode {j:03d} has no feasible first-stage demonstration, "
                           "nothing to start from")
        data = data[: sum(len(line) + 1 for line in data.split(b"\n")[: len(records)])]  # complete lines only
        logs.append((j, data, len(records)))
        entries.append({"episode": i, "from_episode": j, "trials": len(records),
                        "sha256": hashlib.sha256(data).hexdigest()})
    g = task_of(regimen).goal
    record = {"run": str(src.path), "task": info.get("task"), "backend": info.get("backend"),
              "trial_record_version": src.record_version(),
              "goal": {"distance": g.distance, "width": g.width, "height": g.height}, "episodes": entries}
    return InitFrom(src.path, text, tuple(logs), record)


def create_run(resolved, *, out: Path | str, name: str | None, episodes: int, regimen_file: str,
               overrides: Sequence[str], backend_description: dict, argv: Sequence[str] | None = None,
               jobs: int = 1, extra_info: dict | None = None, init: InitFrom | None = None) -> Run:
    """Create a fresh run directory for ``resolved`` (a :class:`~kickctl.regimen.ResolvedRegimen`).

    The run records what reproduces it: the resolved regimen (``regimen.yaml``),
    the file and overrides it came from, the seed's entropy (the regimen's
    ``seed``), the backend's description, the command line and, from
    :meth:`Run.create`, versions, git state and host. With ``init`` (from
    :func:`prepare_init`) it also holds what it carries over (``init/``), and
    ``run.json``'s ``init_from`` says from which run and episodes, how many trials
    (not this run's: they are not counted in its trials) and their logs' sha256.
    """
    from kickctl.regimen import dump_regimen

    reg = resolved.regimen
    header = (f"Resolved regimen: {regimen_file}" + (f" with --set {' --set '.join(overrides)}" if overrides else "")
              + "\n(extends and overrides applied, every default filled in)")
    run = Run.create(out, name, regimen_text=dump_regimen(resolved, header), episodes=episodes, info={
        "regimen": str(regimen_file), "task": reg.task, "backend": reg.backend,
        "backend_description": jsonable(backend_description),
        "seed_entropy": reg.seed, "overrides": list(overrides), "argv": list(sys.argv if argv is None else argv),
        "jobs": jobs, "cwd": os.getcwd(), **(extra_info or {}),
        **({"init_from": init.record} if init is not None else {}),
    })
    if init is not None:
        run.carried_trials_path(0).parent.mkdir(parents=True)
        write_text_atomic(run.carried_regimen_yaml, init.regimen_text)
        for i, (_, data, _) in enumerate(init.logs):
            write_text_atomic(run.carried_trials_path(i), data)
    return run


@dataclass
class Resumption:
    """A run about to be resumed: what :func:`prepare_resume` read from it."""

    run: Run
    resolved: Any           # ResolvedRegimen (None for a completed run: nothing to resume)
    status: str             # the run's status before resuming
    info: dict

    @property
    def completed(self) -> bool:
        return self.status == "completed"


def prepare_resume(path: Path | str) -> Resumption:
    """Open a run to resume: refuse one in use by a live process, or damaged; read its regimen back.

    Every trial log and summary is read once here, so a damaged run is refused
    before anything is written to it.

    Raises
    ------
    RunError
        Not a run, damaged, or in use.
    """
    from kickctl.regimen import resolve_regimen

    run = Run.open(path)
    run.refuse_if_in_use()
    status = run.status()
    info = run.info()
    if status == "completed":
        return Resumption(run, None, status, info)
    run.check()
    entropy = info.get("seed_entropy")
    if not isinstance(entropy, int) or isinstance(entropy, bool) or entropy < 0:
        raise RunError(f"{run.run_json}: 'seed_entropy' is {entropy!r}, expected a non-negative integer; "
                       "without it the run cannot be resumed, so it is left as it is")
    return Resumption(run, resolve_regimen(run.regimen_yaml), status, info)


def take_over(res: Resumption, *, argv: Sequence[str] | None = None) -> None:
    """Take the lock of a run being resumed and mark it running again (its history kept in ``resumed``)."""
    res.run.acquire()
    prev = res.info.get("resumed", [])
    res.run.update_info(status="running", end=None, pid=os.getpid(),
                        resumed=prev + [{"at": now_iso(), "argv": list(sys.argv if argv is None else argv),
                                         "was": res.status}])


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


def _episode_summary(job: EpisodeJob, backend, replay, on_trial, should_stop) -> dict:
    """Train (or continue) one episode; the summary, whatever happens (never raises but for bugs of ours)."""
    from kickctl.learning.episode import ResumeMismatch, train_episode

    base = _summary_base(job, len(replay))
    t0 = time.time()
    try:
        prior = None if job.carried is None else job.carried.model(backend.h_space)
        result = train_episode(job.regimen, backend, job.seed, on_trial=on_trial, replay=replay,
                               should_stop=should_stop, prior=prior)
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


def finish_episode(run: Run, episode: int, summary: dict) -> dict:
    """Write an episode's summary (filling in ``trials_total`` from the log where the episode did not)."""
    if "trials_total" not in summary:
        summary["trials_total"] = len(run.trials(episode))
    run.write_episode_summary(episode, summary)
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

    def on_trial(rec: TrialRecord) -> None:
        log.append(rec)
        if report is not None:
            report(rec.stage_name, rec.trial + 1, rec.error)

    try:
        summary = _episode_summary(job, backend, log.existing, on_trial, should_stop)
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


def evaluate_job(job: EvaluationJob, backend) -> dict | str:
    """The evaluation (or learning curve) of one episode, or why there is none; writes nothing."""
    from kickctl.evaluation import evaluate_curve, evaluate_episode

    if job.at is not None:
        if not job.records:
            return "no trials logged"
        return evaluate_curve(job.regimen, backend, job.records, job.at, episode=job.episode,
                              conditions=job.conditions, mode=job.mode, seed=job.seed, carried=job.carried)
    return evaluate_episode(job.regimen, backend, job.records, episode=job.episode,
                            training_status=job.training_status, conditions=job.conditions, mode=job.mode,
                            seed=job.seed, carried=job.carried)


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

def run_status(summaries: Sequence[dict]) -> str:
    """A run's final status from its episodes' summaries."""
    statuses = {s.get("status") for s in summaries}
    if "interrupted" in statuses or None in statuses:
        return "interrupted"
    if "failed" in statuses:
        return "failed"
    return "completed"


@dataclass
class TrainResult:
    """How a call of :func:`train_run` ended."""

    run: Run
    status: str                      # completed | failed | interrupted
    summaries: dict[int, dict]       # episode -> summary (every episode of the run)
    summary: dict                    # the run's summary.json
    interrupted: bool = False
    wall_time: float = 0.0
    extra: dict = field(default_factory=dict)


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


def _finish_run(run: Run, summaries: dict[int, dict], interrupted: bool, t0: float) -> TrainResult:
    n = run.episodes()
    for i in range(n):
        summaries.setdefault(i, run.episode_summary(i) or {"episode": i, "status": "interrupted"})
    status = "interrupted" if interrupted else run_status([summaries[i] for i in range(n)])
    run.finish(status)
    return TrainResult(run, status, summaries, run.write_summary(), interrupted, time.perf_counter() - t0)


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
        results[path] = res = _finish_run(by_path[path], summaries[path], False, t0)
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
                results[path] = res = _finish_run(by_path[path], summaries[path], interrupted, t0)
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
    from kickctl.backends.base import TrajectoryChecker
    from kickctl.learning.episode import plan_demonstrations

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
