"""A run's lifecycle on disk: create it, plan and take over a resume, write how its episodes and it end.

:func:`prepare_init` reads what a ``--init-from`` run carries over; :func:`create_run` makes a
fresh run directory; :func:`plan_new` and :func:`plan_resume` say what a training call trains
(a resumed run: its own regimen, seed and episodes); :func:`prepare_resume` opens a run to resume
and :func:`take_over` takes its lock; :func:`finish_episode` writes an episode's summary and
:func:`finish_run` the run's final status and ``summary.json``. The engine
(:mod:`kickctl.training.engine`) calls these; nothing here runs an episode.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from kickctl.io import jsonable
from kickctl.record import TRIAL_RECORD_VERSION
from kickctl.runs import Run, RunError, now_iso, write_text_atomic
from kickctl.tasks import task_of

__all__ = ["InitFrom", "prepare_init", "create_run", "Resumption", "prepare_resume", "resolve_stored_regimen",
           "TrainPlan", "plan_new",
           "plan_resume", "take_over", "finish_episode", "run_status", "TrainResult", "finish_run"]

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
        first stage cannot start from another run: only LWR (which aims the carried
        model) and the Gaussian-process learners (which take the carried trials as
        experiences of another world) can.
    """
    import hashlib

    from kickctl.evaluation import Carried
    from kickctl.learning.model import TrainedModel
    from kickctl.learning.stages import CARRYING_LEARNERS, first_stage_kind
    from kickctl.regimen import RegimenError, regimen_from_text

    first = resolved.regimen.stages[0]
    kind = first_stage_kind(resolved.regimen)
    if kind != "lwr" and kind not in CARRYING_LEARNERS:
        raise RunError(f"--init-from: this regimen's first stage ({first.name!r}) learns by {kind}, which cannot start "
                       f"from another run; LWR (which aims the carried model) and {', '.join(CARRYING_LEARNERS)} "
                       "(which take its trials as experiences) can")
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
        prior = Carried(regimen, tuple(records)).prior(resolved.regimen, backend.h_space)
        if not isinstance(prior, TrainedModel):  # carried experiences: is one of them the first stage's?
            try:
                TrainedModel(resolved.regimen, task, backend.h_space, prior=prior)
            except ValueError as e:
                raise RunError(f"--init-from {src.path}: its episode {j:03d}: {e}") from None
        elif not prior.usable:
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
    return Resumption(run, resolve_stored_regimen(run.regimen_yaml), status, info)


def resolve_stored_regimen(path: Path | str):
    """A run's ``regimen.yaml`` resolved as the run was made: a field added to the schema since then is
    given the value that meant what the run did. A stored regimen is resolved (it lists every field), so a
    field it lacks came later:

    * a goal-loop stage without ``reach`` (runs before issue 36's corners work) had the ``feasibility`` rule.

    A run resumed by a later kickctl then makes the decisions it made (its logged trials replay).
    """
    import yaml

    from kickctl.regimen import POLICY_SEARCHES, resolve_regimen

    try:
        tree = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        tree = None   # (resolve_regimen names what is wrong with it)
    stages = tree.get("stages") if isinstance(tree, dict) else None
    sets = [f"stages.{i}.reach=feasibility" for i, st in enumerate(stages if isinstance(stages, list) else [])
            if isinstance(st, dict) and "reach" not in st and st.get("strategy") not in POLICY_SEARCHES]
    return resolve_regimen(path, sets)


def take_over(res: Resumption, *, argv: Sequence[str] | None = None) -> None:
    """Take the lock of a run being resumed and mark it running again (its history kept in ``resumed``).

    A run logged in an older trial record format goes on in today's, which reads the older lines as
    they are (:data:`~kickctl.record.READ_VERSIONS`); ``resumed`` says which format it was."""
    res.run.acquire()
    prev = res.info.get("resumed", [])
    res.run.update_info(status="running", end=None, pid=os.getpid(), trial_record_version=TRIAL_RECORD_VERSION,
                        resumed=prev + [{"at": now_iso(), "argv": list(sys.argv if argv is None else argv),
                                         "was": res.status, "trial_record_version": res.run.record_version()}])


@dataclass(frozen=True)
class TrainPlan:
    """What a training call trains: a fresh run (:func:`plan_new`) or the rest of a run (:func:`plan_resume`).

    Episode ``i`` is trained from ``seeds_for(entropy, episodes)[i]``.
    """

    resolved: Any                           # ResolvedRegimen; None: a completed run, nothing to resume
    entropy: int | None                     # the root seed's entropy
    episodes: int | None                    # episodes of the run
    overrides: tuple[str, ...] = ()         # a fresh run's overrides, as run.json records them
    resumption: Resumption | None = None    # the run being resumed (None: a fresh run)

    @property
    def regimen(self):
        return self.resolved.regimen


def plan_new(regimen_file: Path | str, sets: Sequence[str] = (), *, episodes: int, seed: int | None = None,
             backend: str | None = None, bridge: str | None = None) -> TrainPlan:
    """A fresh run of the regimen file with ``--set`` overrides ``sets``; ``seed``, ``backend`` and
    ``bridge`` (a hardware bridge's address) are the overrides they name (``seed=S``, ``backend=B``,
    ``backend_options.bridge=...``), recorded after ``sets``.

    Raises
    ------
    RegimenError
        The file, an override or the regimen they make is not valid.
    """
    import json

    from kickctl.regimen import resolve_regimen

    overrides = list(sets)
    if seed is not None:
        overrides.append(f"seed={seed}")
    if backend is not None:
        overrides.append(f"backend={backend}")
    if bridge is not None:
        overrides.append(f"backend_options.bridge={json.dumps(bridge)}")
    resolved = resolve_regimen(regimen_file, overrides)
    return TrainPlan(resolved, resolved.regimen.seed, episodes, tuple(overrides))


def plan_resume(path: Path | str, *, completed_too: bool = False) -> TrainPlan:
    """What resuming the run at ``path`` trains: the run's own resolved regimen, seed and episodes
    (a resumed run keeps its settings; only where its backend is reached may change).

    A completed run has nothing to resume: its plan's ``resolved`` is None, unless
    ``completed_too`` (a dry run still checks its demonstrations), which reads its regimen back.

    Raises
    ------
    RunError
        Not a run, damaged, or in use (:func:`prepare_resume`).
    """
    res = prepare_resume(path)
    if res.completed and not completed_too:
        return TrainPlan(None, None, None, resumption=res)
    resolved = res.resolved or resolve_stored_regimen(res.run.regimen_yaml)
    return TrainPlan(resolved, int(res.info["seed_entropy"]), int(res.info["episodes"]), resumption=res)


def finish_episode(run: Run, episode: int, summary: dict) -> dict:
    """Write an episode's summary (filling in ``trials_total`` from the log where the episode did not)."""
    if "trials_total" not in summary:
        summary["trials_total"] = len(run.trials(episode))
    run.write_episode_summary(episode, summary)
    return summary


# ---------------------------------------------------------------------------
# a run's end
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


def finish_run(run: Run, summaries: dict[int, dict], interrupted: bool, t0: float) -> TrainResult:
    """Write a run's final status (interrupted, or from its episodes' summaries) and its ``summary.json``;
    an episode without a summary counts as interrupted. ``t0``: when the call began (``time.perf_counter``)."""
    n = run.episodes()
    for i in range(n):
        summaries.setdefault(i, run.episode_summary(i) or {"episode": i, "status": "interrupted"})
    status = "interrupted" if interrupted else run_status([summaries[i] for i in range(n)])
    run.finish(status)
    return TrainResult(run, status, summaries, run.write_summary(), interrupted, time.perf_counter() - t0)
