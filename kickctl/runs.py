"""Run directories: the on-disk record of a training run.

Layout::

    DIR/NAME/
      regimen.yaml        the resolved regimen (after extends and --set)
      run.json            status, seed entropy, argv, versions, git, host, times, backend
      lock                process id and host of the process running it (removed at the end)
      summary.json        run-level summary (one small file per run, for comparisons)
      episodes/000/
        trials.jsonl      one JSON object per executed trial, appended, flushed, fsynced
        summary.json      the episode's status, trial counts, demonstrations, wall time
        evaluation.json   after ``kickctl evaluate``: the evaluation the regimen asks for
        evaluation-MODE-nN-seedS.json  any other evaluation (``kickctl evaluate --grid``, ``--conditions``,
                          ``--seed``), kept beside it: never replacing it
        curve.json        after ``kickctl evaluate --at T1,T2,...``: the model after its first t trials, evaluated
      figures/            plots
      init/               a run made with ``--init-from``: what it carried over
        regimen.yaml      the other run's resolved regimen
        episodes/NNN.jsonl  the trial log of the other run's episode that episode NNN starts from

Every JSON file except ``trials.jsonl`` is written atomically (a temporary file
in the same folder, then :func:`os.replace`). ``trials.jsonl`` is append-only;
its reader tolerates a truncated last line (a process killed mid-write) and,
when a run is resumed, cuts that partial line away before appending.

A run's ``run.json`` says ``running`` while its process holds the lock; when
the process is gone without writing a final status the run reads as
``crashed`` (:meth:`Run.status`), and its stale lock can be taken over
(:meth:`Run.acquire`, under ``lock.takeover``: one process at a time).

Damage is refused, never repaired: a ``run.json`` that is not a JSON object
with a valid ``status`` and ``episodes``, a summary that is not a JSON object,
or a trial log with an invalid complete line raises :class:`RunError` naming
the file, and nothing is written.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
import secrets
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kickctl.io import jsonable
from kickctl.record import TRIAL_RECORD_VERSION, TrialRecord, log_entry

__all__ = [
    "FINAL_STATUSES", "Run", "RunError", "TrialLog", "read_json", "read_trials", "read_log",
    "write_json_atomic", "validate_name", "make_dir", "pid_alive", "versions", "git_state", "machine_fingerprint",
    "EVALUATION_JSON", "evaluation_file", "evaluation_label",
]

#: Statuses a run (or an episode) can end with.
FINAL_STATUSES = ("completed", "interrupted", "failed")
#: Episode statuses that mean "done, do not train again on resume".
EPISODE_DONE = ("completed", "not_converged")


class RunError(RuntimeError):
    """A run directory is missing, malformed, locked or cannot be created."""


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


# -- JSON helpers ------------------------------------------------------------------

def write_json_atomic(path: Path | str, obj: Any) -> None:
    """Write JSON to a temporary file in the same folder, fsync it, and move it into place."""
    write_text_atomic(path, json.dumps(jsonable(obj), indent=2, sort_keys=False, allow_nan=False) + "\n")


def _write_fd(fd: int, text: str | bytes) -> None:
    """Write ``text`` (UTF-8) or bytes to an open file descriptor, flush and fsync it, and close it."""
    with os.fdopen(fd, "wb") as f:
        f.write(text.encode("utf-8") if isinstance(text, str) else text)
        f.flush()
        os.fsync(f.fileno())


def _umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def _mkstemp(path: Path) -> tuple[int, str]:
    """A temporary file beside ``path`` with the mode a plain ``open(path, "w")`` would give it
    (0666 less the umask): ``mkstemp`` makes it 0600, which would make every result file private."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    return fd, tmp


def write_text_atomic(path: Path | str, text: str | bytes) -> None:
    """Write text (or bytes, as they are) to a temporary file in the same folder, fsync it, and
    move it into place (the temporary file is removed if anything fails). The file gets the
    umask's mode, as one written in place would (``run.json`` and the report are for sharing)."""
    path = Path(path)
    fd, tmp = _mkstemp(path)
    try:
        _write_fd(fd, text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def read_json(path: Path | str) -> Any:
    with open(path, encoding="utf-8") as f:
        return json.load(f)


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


# -- trial logs --------------------------------------------------------------------

def _scan(path: Path, version: int = TRIAL_RECORD_VERSION) -> tuple[list[TrialRecord], int, str | None]:
    """Records of a trials.jsonl, the byte length of its complete, valid prefix, and
    what is wrong with what follows the prefix if it is damage (an invalid complete
    line) rather than the torn last line a writer killed mid-line leaves (None)."""
    records: list[TrialRecord] = []
    good = 0
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return records, 0, None
    pos = 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:
            break  # a last line without its newline: the writer died mid-line
        try:
            obj = json.loads(data[pos:nl])
        except json.JSONDecodeError:
            return records, good, "not a JSON trial record"
        if not isinstance(obj, dict):
            return records, good, "not a JSON trial record"
        try:
            records.append(log_entry(obj, version=version))
        except ValueError as e:
            return records, good, str(e)
        pos = nl + 1
        good = pos
    return records, good, None


def _trials_only(entries: list) -> list[TrialRecord]:
    return [r for r in entries if isinstance(r, TrialRecord)]


def read_trials(path: Path | str, version: int = TRIAL_RECORD_VERSION) -> list[TrialRecord]:
    """Every complete trial record of a ``trials.jsonl`` of format ``version`` (a truncated last line is
    ignored; the log's other entries, :class:`~kickctl.record.UnreachableGoal`, are left out: :func:`read_log`)."""
    return _trials_only(_scan(Path(path), version)[0])


def read_log(path: Path | str, version: int = TRIAL_RECORD_VERSION) -> list:
    """Every complete entry of a ``trials.jsonl``, in order: trial records and unreachable goals."""
    return _scan(Path(path), version)[0]


def _scan_undamaged(path: Path, version: int = TRIAL_RECORD_VERSION) -> tuple[list[TrialRecord], int]:
    """:func:`_scan`, raising :class:`RunError` (file and line) if the log is damaged mid-file."""
    records, good, damage = _scan(path, version)
    if damage is not None:
        raise RunError(f"{path}:{len(records) + 1}: {damage}; the log is damaged, not just cut "
                       "short, so it is left as it is (repair or move it by hand)")
    return records, good


class TrialLog:
    """An append-only ``trials.jsonl``: each record is written, flushed and fsynced.

    Opening an existing log cuts away a truncated last line (what a writer killed
    mid-line leaves), so appending continues on a clean line boundary; a log with an
    invalid complete line is damage, and opening it raises :class:`RunError`
    without touching it.
    """

    def __init__(self, path: Path | str, *, fsync: bool = True, version: int = TRIAL_RECORD_VERSION):
        self.path = Path(path)
        self.fsync = fsync
        records, good = _scan_undamaged(self.path, version)
        self.existing = records
        if self.path.exists() and self.path.stat().st_size != good:
            with open(self.path, "r+b") as f:
                f.truncate(good)
        self._f = open(self.path, "a", encoding="utf-8")

    def append(self, record: TrialRecord) -> None:
        self.append_line(record.line())

    def append_line(self, line: str) -> None:
        """Append one record's line as it is (the Ray driver writes what its workers sent)."""
        self._f.write(line + "\n")
        self._f.flush()
        if self.fsync:
            os.fsync(self._f.fileno())

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


# -- provenance ---------------------------------------------------------------------

def versions() -> dict[str, str | None]:
    """Versions of kickctl and of the libraries that decide its numbers."""
    from importlib import metadata

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for pkg in ("kickctl", "numpy", "scipy", "scikit-learn", "pybullet"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def machine_fingerprint() -> dict[str, Any]:
    """What decides the last bits of this process's floating-point results: the CPU, the SIMD code
    numpy dispatches to, the BLAS kernels, libm (glibc) and the numeric libraries' versions.

    Two processes with the same fingerprint compute the same bits (a free-running episode repeats
    byte for byte); with different ones, only the same decisions (see :mod:`kickctl.record`).
    """
    import platform

    from numpy._core import _multiarray_umath as _mu

    features = getattr(_mu, "__cpu_features__", {})
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    blas: list[dict] = []
    try:
        import scipy.linalg  # noqa: F401  (loads scipy's own BLAS, so that the list does not depend on what ran)
        from threadpoolctl import threadpool_info

        blas = sorted(({k: d.get(k) for k in ("internal_api", "version", "architecture")}
                       for d in threadpool_info() if d.get("user_api") == "blas"), key=lambda d: json.dumps(d))
    except ImportError:  # without threadpoolctl the BLAS kernel is unknown: never the same machine
        blas = [{"internal_api": "unknown"}]
    return {
        "machine": platform.machine(), "cpu": cpu,
        "numpy_simd": sorted(f for f in getattr(_mu, "__cpu_dispatch__", ()) if features.get(f)),
        "numpy_baseline": list(getattr(_mu, "__cpu_baseline__", ())),
        "blas": blas, "libc": "-".join(platform.libc_ver()), "versions": versions(),
    }


def git_state(cwd: Path | None = None) -> dict[str, Any]:
    """The git commit of the kickctl source tree and whether it has uncommitted changes."""
    where = cwd or Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip() != ""
        return {"commit": commit, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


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


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # A zombie (exited, not yet reaped) is not running.
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except (OSError, IndexError):
        return True


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host is alive (a zombie is not)."""
    return _pid_alive(pid)


# -- locks ---------------------------------------------------------------------------

#: Seconds a process waits for another one's takeover of a stale lock to end.
TAKEOVER_WAIT = 5.0


def _create_file(path: Path, text: str) -> bool:
    """Create ``path`` holding ``text``, unless it exists (then return False).

    The file appears with its whole content in one step (a hard link to a complete,
    fsynced temporary file), so a concurrent reader never sees it empty or half
    written. On a filesystem without hard links it is created with ``O_EXCL`` and
    then written.
    """
    fd, tmp = _mkstemp(path)
    try:
        _write_fd(fd, text)
        try:
            os.link(tmp, path)
            return True
        except FileExistsError:
            return False
        except OSError:  # no hard links here
            pass
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            return False
        _write_fd(fd, text)
        return True
    finally:
        os.unlink(tmp)


def _lock_holder(path: Path) -> tuple[int, str] | None:
    """(pid, host) named by a lock file, None if it is missing or names no process."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return int(data["pid"]), str(data.get("host", ""))
    except (OSError, ValueError, KeyError, TypeError):
        return None


# -- runs ----------------------------------------------------------------------------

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
        return self.path / "lock"

    @property
    def takeover_path(self) -> Path:
        return self.path / "lock.takeover"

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
        return _trials_only(_scan_undamaged(self.carried_trials_path(i), version)[0])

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
        owner = self.lock_owner()
        if owner is None:
            return "crashed"
        pid, host = owner
        if host != socket.gethostname():
            return "running"  # cannot tell from here
        return "running" if _pid_alive(pid) else "crashed"

    def check(self) -> None:
        """Read every episode's trial log and summary once: :class:`RunError` naming the first
        missing or damaged one (before anything is written to the run)."""
        for i in range(self.episodes()):
            if not self.episode_dir(i).is_dir():
                raise RunError(f"run {self.path}: {self.episode_dir(i)} is missing "
                               f"(run.json says {self.episodes()} episodes)")
            self.trials(i)
            self.episode_summary(i)

    # locking
    def lock_owner(self) -> tuple[int, str] | None:
        return _lock_holder(self.lock_path)

    def refuse_if_in_use(self) -> None:
        """:class:`RunError` if another live process holds the lock (or one on another host,
        where it cannot be told)."""
        self._refuse_live(self.lock_owner())

    def _refuse_live(self, owner: tuple[int, str] | None) -> None:
        if owner is None or owner == (os.getpid(), socket.gethostname()):
            return
        pid, host = owner
        if host != socket.gethostname() or _pid_alive(pid):
            raise RunError(f"run {self.path} is in use by process {pid} on {host}")

    def acquire(self) -> None:
        """Take the lock for this process; refuse if a live process holds it.

        The lock file appears with its content in one step (:func:`_create_file`).
        A stale lock (its process is gone, or it names none) is replaced only by the
        process that creates ``lock.takeover``, which re-reads the lock under it: of
        several processes that find one stale lock at once, exactly one takes it; the
        others wait for the takeover to end and are refused as "in use" by the winner.
        """
        me = (os.getpid(), socket.gethostname())
        mine = json.dumps({"pid": me[0], "host": me[1], "since": now_iso()})
        if not _create_file(self.lock_path, mine):
            owner = self.lock_owner()
            if owner != me:
                self._refuse_live(owner)
                self._take_over(mine)
        if self.lock_owner() != me:
            raise RunError(f"run {self.path} is being taken by another process")

    def _take_over(self, mine: str) -> None:
        """Replace a stale lock while holding the takeover file."""
        deadline = time.monotonic() + TAKEOVER_WAIT
        while not _create_file(self.takeover_path, mine):
            self.refuse_if_in_use()  # the other taker won: the lock is live now
            if time.monotonic() > deadline:
                holder = _lock_holder(self.takeover_path)
                raise RunError(f"run {self.path} is being taken over by process "
                               f"{holder[0] if holder else '?'}; if no such process runs, the takeover was cut "
                               f"short: remove {self.takeover_path}")
            time.sleep(0.01)
        try:
            # Under the takeover file nobody else replaces the lock, and while the lock exists
            # nobody creates it; re-read it, since another taker may have won before we got here.
            if _create_file(self.lock_path, mine):
                return
            self.refuse_if_in_use()
            write_text_atomic(self.lock_path, mine)
        finally:
            self.takeover_path.unlink()

    def release(self) -> None:
        if self.lock_owner() == (os.getpid(), socket.gethostname()):
            self.lock_path.unlink(missing_ok=True)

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
        return _trials_only(_scan_undamaged(self.trials_path(i), self.record_version())[0])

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
