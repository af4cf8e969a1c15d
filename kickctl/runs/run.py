"""A run directory (:class:`Run`): its layout, records, lock and episodes; and how its folder is named.

See :mod:`kickctl.runs` for the layout. Damage is refused, never repaired: a ``run.json`` that is
not a JSON object with a valid ``status`` and ``episodes``, a summary that is not a JSON object, or
a trial log with an invalid complete line raises :class:`RunError` naming the file, and nothing is
written.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
import secrets
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kickctl.record import TRIAL_RECORD_VERSION, TrialRecord
from kickctl.runs.atomic import read_json, write_json_atomic, write_text_atomic
from kickctl.runs.errors import RunError
from kickctl.runs.lock import RunLock
from kickctl.runs.provenance import git_state, machine_fingerprint, now_iso, versions
from kickctl.runs.trial_log import TrialLog, read_trials_checked

__all__ = ["FINAL_STATUSES", "EPISODE_DONE", "EVALUATION_JSON", "Run", "evaluation_file", "evaluation_label",
           "validate_name", "make_dir"]

#: Statuses a run (or an episode) can end with.
FINAL_STATUSES = ("completed", "interrupted", "failed")
#: Episode statuses that mean "done, do not train again on resume".
EPISODE_DONE = ("completed", "not_converged")
#: An episode's evaluation as its regimen's ``evaluation`` settings ask for it (sweeps, ``kickctl evaluate``).
EVALUATION_JSON = "evaluation.json"


def evaluation_file(mode: str, n: int, seed: int, *, own: bool) -> str:
    """The file an episode's evaluation is written to: :data:`EVALUATION_JSON` for the regimen's
    own (``own``), else ``evaluation-MODE-nN-seedS.json``, kept beside it (never replacing it)."""
    return EVALUATION_JSON if own else f"evaluation-{mode}-n{int(n)}-seed{int(seed)}.json"


def evaluation_label(ev: dict | None) -> str:
    """How an evaluation was made, for tables and reports: ``random, n=100, seed 7``; ``-`` for none."""
    if not ev:
        return "-"
    return f"{ev.get('mode') or '?'}, n={ev.get('n') if ev.get('n') is not None else '?'}, seed {ev.get('seed', '?')}"


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+=-]{0,127}$")


def validate_name(name: str) -> str:
    """A user-given run name: no path separators, no ``..``, printable, at most 128 characters."""
    if not name or "/" in name or "\\" in name or os.sep in name or ".." in name or not _NAME.match(name):
        raise RunError(f"invalid run name {name!r}: use letters, digits, '.', '_', '-', '+', '=' "
                       f"(no path separators, no '..', not starting with '.')")
    return name


def make_dir(root: Path | str, name: str | None = None, *, what: str = "run",
             hint: str = "choose another --name") -> Path:
    """Make a fresh folder ``root/name``, or ``root/<UTC timestamp>-<random suffix>`` without a name.

    A plain ``mkdir``, so folders made by many processes at once never clash. A user-given
    name is checked (:func:`validate_name`); a ``root`` that is not a folder (nor can be made
    one) raises :class:`RunError`, leaving it as it is; so does an existing ``root/name``.
    """
    root = Path(root)
    if name is not None:
        validate_name(name)
    if root.exists() and not root.is_dir():
        raise RunError(f"{root} is not a folder: {what}s are made inside a folder (give another --out)")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RunError(f"cannot make the folder {root} for {what}s: {e.strerror or e}") from None
    if name is not None:
        path = root / name
        try:
            path.mkdir()
        except FileExistsError:
            raise RunError(f"{what} {path} already exists ({hint})") from None
        except OSError as e:
            raise RunError(f"cannot make the {what} folder {path}: {e.strerror or e}") from None
        return path
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
    for _ in range(100):
        path = root / f"{stamp}-{secrets.token_hex(3)}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
        except OSError as e:
            raise RunError(f"cannot make a {what} folder in {root}: {e.strerror or e}") from None
    raise RunError(f"could not create a fresh {what} directory under {root}")  # pragma: no cover



def _read_record(path: Path) -> dict | None:
    """A JSON object file of a run (None if it does not exist); :class:`RunError` naming the
    file if it cannot be read or is not a JSON object."""
    try:
        obj = read_json(path)
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RunError(f"cannot read {path}: {e}") from None
    if not isinstance(obj, dict):
        raise RunError(f"{path}: expected a JSON object, got {type(obj).__name__}; the run's record is damaged")
    return obj


#: The fields every reader of a run.json relies on: name -> (check, what is expected).
_RUN_FIELDS = {
    "status": (lambda v: v in ("running",) + FINAL_STATUSES, "one of " + ", ".join(("running",) + FINAL_STATUSES)),
    "episodes": (lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1, "a positive integer"),
}


@dataclass
class Run:
    """A run directory. Create one with :meth:`create`, open one with :meth:`open`."""

    path: Path

    # layout
    @property
    def run_json(self) -> Path:
        return self.path / "run.json"

    @property
    def regimen_yaml(self) -> Path:
        return self.path / "regimen.yaml"

    @property
    def lock_path(self) -> Path:
        return self.lock.path

    @property
    def takeover_path(self) -> Path:
        return self.lock.takeover_path

    @property
    def summary_json(self) -> Path:
        return self.path / "summary.json"

    @property
    def figures(self) -> Path:
        return self.path / "figures"

    def episode_dir(self, i: int) -> Path:
        return self.path / "episodes" / f"{i:03d}"

    def trials_path(self, i: int) -> Path:
        return self.episode_dir(i) / "trials.jsonl"

    @property
    def init_dir(self) -> Path:
        return self.path / "init"

    @property
    def carried_regimen_yaml(self) -> Path:
        return self.init_dir / "regimen.yaml"

    def carried_trials_path(self, i: int) -> Path:
        return self.init_dir / "episodes" / f"{i:03d}.jsonl"

    def carried_trials(self, i: int) -> list[TrialRecord]:
        """The trial log episode ``i`` carried over from the run it was initialised from;
        :class:`RunError` if it is damaged."""
        version = int((self.info().get("init_from") or {}).get("trial_record_version", 1))
        return read_trials_checked(self.carried_trials_path(i), version)

    # creation / opening
    @classmethod
    def create(cls, root: Path | str, name: str | None = None, *, regimen_text: str,
               info: dict[str, Any], episodes: int) -> "Run":
        """Make ``root/name`` (or a fresh timestamped name), take its lock, write regimen.yaml and run.json.

        ``info`` is merged into run.json (seed entropy, argv, backend description ...).
        The calling process holds the lock until :meth:`finish`. A ``root`` that is not
        a folder (nor can be made one) raises :class:`RunError`, leaving it as it is.
        """
        path = make_dir(root, name, what="run", hint="choose another --name, or --resume it")
        run = cls(path)
        run.acquire()  # before run.json says "running", so the run never reads as crashed while alive
        (path / "episodes").mkdir()
        for i in range(episodes):
            run.episode_dir(i).mkdir()
        write_text_atomic(run.regimen_yaml, regimen_text)
        record = {
            "name": path.name,
            "status": "running",
            "episodes": episodes,
            "trial_record_version": TRIAL_RECORD_VERSION,
            **info,
            "versions": versions(),
            "git": git_state(),
            "host": socket.gethostname(),
            "machine": machine_fingerprint(),
            "pid": os.getpid(),
            "start": now_iso(),
            "end": None,
            "resumed": [],
        }
        write_json_atomic(run.run_json, record)
        return run

    @classmethod
    def open(cls, path: Path | str) -> "Run":
        """Open an existing run; :class:`RunError` if ``path`` is not a run or its run.json is damaged."""
        path = Path(path)
        if not path.is_dir():
            raise RunError(f"no run directory at {path}")
        if not (path / "run.json").is_file():
            raise RunError(f"{path} is not a run directory (no run.json)")
        run = cls(path)
        run.info()
        return run

    # records
    def info(self) -> dict[str, Any]:
        """run.json; :class:`RunError` naming the file and field if it is damaged."""
        info = _read_record(self.run_json)
        if info is None:
            raise RunError(f"{self.path} is not a run directory (no run.json)")
        for name, (ok, expected) in _RUN_FIELDS.items():
            if name not in info:
                raise RunError(f"{self.run_json}: no {name!r} field (expected {expected}); the run's record "
                               "is damaged, so the run is left as it is")
            if not ok(info[name]):
                raise RunError(f"{self.run_json}: {name!r} is {info[name]!r}, expected {expected}; the run's "
                               "record is damaged, so the run is left as it is")
        return info

    def update_info(self, **changes) -> dict[str, Any]:
        info = self.info()
        info.update(changes)
        write_json_atomic(self.run_json, info)
        return info

    def episodes(self) -> int:
        return self.info()["episodes"]

    def status(self) -> str:
        """running | completed | interrupted | failed | crashed (a dead process left 'running')."""
        status = self.info()["status"]
        if status != "running":
            return status
        return "running" if self.lock.held() else "crashed"

    def check(self) -> None:
        """Read every episode's trial log and summary once: :class:`RunError` naming the first
        missing or damaged one (before anything is written to the run)."""
        for i in range(self.episodes()):
            if not self.episode_dir(i).is_dir():
                raise RunError(f"run {self.path}: {self.episode_dir(i)} is missing "
                               f"(run.json says {self.episodes()} episodes)")
            self.trials(i)
            self.episode_summary(i)

    # locking (see kickctl.runs.lock)
    @property
    def lock(self) -> RunLock:
        """The run's lock file and its takeover (:class:`~kickctl.runs.lock.RunLock`)."""
        return RunLock(self.path)

    def lock_owner(self) -> tuple[int, str] | None:
        return self.lock.owner()

    def refuse_if_in_use(self) -> None:
        """:class:`RunError` if another live process holds the lock (or one on another host,
        where it cannot be told)."""
        self.lock.refuse_if_in_use()

    def acquire(self) -> None:
        """Take the lock for this process; refuse if a live process holds it; a stale lock is taken
        over, by one process at a time (:meth:`RunLock.acquire`)."""
        self.lock.acquire()

    def release(self) -> None:
        self.lock.release()

    def finish(self, status: str, **extra) -> None:
        """Write the run's final status and end time, then drop the lock."""
        self.update_info(status=status, end=now_iso(), **extra)
        self.release()

    # episodes
    def record_version(self) -> int:
        """The format of this run's trial records (``run.json``; runs from before it was recorded: 1)."""
        return int(self.info().get("trial_record_version", 1))

    def trial_log(self, i: int, *, fsync: bool = True) -> "TrialLog":
        """Episode ``i``'s log, opened for appending (see :class:`TrialLog`)."""
        return TrialLog(self.trials_path(i), fsync=fsync, version=self.record_version())

    def trials(self, i: int) -> list[TrialRecord]:
        """Episode ``i``'s trial records (a torn last line is left out); :class:`RunError` if the
        log is damaged mid-file; the log's unreachable goals are left out)."""
        return read_trials_checked(self.trials_path(i), self.record_version())

    def episode_summary(self, i: int) -> dict | None:
        return _read_record(self.episode_dir(i) / "summary.json")

    def write_episode_summary(self, i: int, summary: dict) -> None:
        write_json_atomic(self.episode_dir(i) / "summary.json", summary)

    def evaluation(self, i: int, file: str = EVALUATION_JSON) -> dict | None:
        """Episode ``i``'s evaluation (``file``: default the regimen's own, :data:`EVALUATION_JSON`), or None."""
        return _read_record(self.episode_dir(i) / file)

    def write_evaluation(self, i: int, evaluation: dict, file: str = EVALUATION_JSON) -> None:
        """Write episode ``i``'s evaluation to ``file`` (see :func:`evaluation_file`)."""
        write_json_atomic(self.episode_dir(i) / file, evaluation)

    def curve(self, i: int) -> dict | None:
        """Episode ``i``'s learning curve (``curve.json``, from ``kickctl evaluate --at``), or None."""
        return _read_record(self.episode_dir(i) / "curve.json")

    def write_curve(self, i: int, curve: dict) -> None:
        write_json_atomic(self.episode_dir(i) / "curve.json", curve)

    def lacking_curve(self, at) -> list[int]:
        """The episodes whose learning curve is missing or was evaluated at other checkpoints than ``at``."""
        at = [int(t) for t in at]
        out = []
        for i in range(self.episodes()):
            curve = self.curve(i)  # read once
            if curve is None or [p["trials"] for p in curve["points"]] != at:
                out.append(i)
        return out

    def episode_done(self, i: int) -> bool:
        s = self.episode_summary(i)
        return bool(s) and s.get("status") in EPISODE_DONE

    def summary(self) -> dict | None:
        return _read_record(self.summary_json)

    def write_summary(self) -> dict:
        """Gather the episodes' summaries (and evaluations) into the run's summary.json."""
        info = self.info()
        eps = []
        for i in range(int(info["episodes"])):
            s = self.episode_summary(i) or {"status": "not_started"}
            s = dict(s)
            s["episode"] = i
            ev = self.evaluation(i)
            if ev is not None:
                s["evaluation"] = {k: ev.get(k) for k in ("mean_error", "median_error", "worst_error",
                                                          "success_rate", "n", "n_infeasible", "tolerance",
                                                          "mode", "seed")}
                s["evaluation"]["n_unreachable"] = ev.get("n_unreachable", 0)   # 0 before issue 36
            eps.append(s)
        summary = {
            "name": self.path.name,
            "status": self.status(),
            "task": info.get("task"),
            "backend": info.get("backend"),
            "regimen": info.get("regimen"),
            "seed_entropy": info.get("seed_entropy"),
            "episodes": eps,
        }
        write_json_atomic(self.summary_json, summary)
        return summary
