"""A run's lock: which process runs it, whether that process is alive, and the takeover of a stale lock.

The lock file (``lock``) names the process id and host of the process running the run. It
appears with its content in one step (:func:`~kickctl.runs.atomic.create_file`). A stale lock
(its process is gone, or it names none) is replaced only by the process that creates
``lock.takeover``, which re-reads the lock under it: of several processes that find one stale
lock at once, exactly one takes it; the others wait for the takeover to end and are refused as
"in use" by the winner.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from kickctl.runs.atomic import create_file, write_text_atomic
from kickctl.runs.errors import RunError
from kickctl.runs.provenance import now_iso

__all__ = ["TAKEOVER_WAIT", "RunLock", "pid_alive"]

#: Seconds a process waits for another one's takeover of a stale lock to end.
TAKEOVER_WAIT = 5.0


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host is alive (a zombie is not)."""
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


def _holder(path: Path) -> tuple[int, str] | None:
    """(pid, host) named by a lock file, None if it is missing or names no process."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return int(data["pid"]), str(data.get("host", ""))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _me() -> tuple[int, str]:
    return os.getpid(), socket.gethostname()


def _live(owner: tuple[int, str]) -> bool:
    """Whether ``owner`` (pid, host) runs: alive here, or on another host, where it cannot be told."""
    pid, host = owner
    return host != socket.gethostname() or pid_alive(pid)


class RunLock:
    """The lock of the run in folder ``path``: ``path/lock``, and ``path/lock.takeover`` while a
    stale one is replaced (see the module docstring)."""

    def __init__(self, path: Path | str):
        self.run_path = Path(path)
        self.path = self.run_path / "lock"
        self.takeover_path = self.run_path / "lock.takeover"

    def owner(self) -> tuple[int, str] | None:
        """(pid, host) of the lock's holder, None if there is no lock or it names no process."""
        return _holder(self.path)

    def held(self) -> bool:
        """Whether a live process holds the lock (or one on another host, where it cannot be told)."""
        owner = self.owner()
        return owner is not None and _live(owner)

    def refuse_if_in_use(self) -> None:
        """:class:`RunError` if another live process holds the lock (or one on another host,
        where it cannot be told)."""
        self._refuse_live(self.owner())

    def _refuse_live(self, owner: tuple[int, str] | None) -> None:
        if owner is None or owner == _me():
            return
        if _live(owner):
            raise RunError(f"run {self.run_path} is in use by process {owner[0]} on {owner[1]}")

    def acquire(self) -> None:
        """Take the lock for this process; refuse if a live process holds it (:class:`RunError`)."""
        me = _me()
        mine = json.dumps({"pid": me[0], "host": me[1], "since": now_iso()})
        if not create_file(self.path, mine):
            owner = self.owner()
            if owner != me:
                self._refuse_live(owner)
                self._take_over(mine)
        if self.owner() != me:
            raise RunError(f"run {self.run_path} is being taken by another process")

    def _take_over(self, mine: str) -> None:
        """Replace a stale lock while holding the takeover file."""
        deadline = time.monotonic() + TAKEOVER_WAIT
        while not create_file(self.takeover_path, mine):
            self.refuse_if_in_use()  # the other taker won: the lock is live now
            if time.monotonic() > deadline:
                holder = _holder(self.takeover_path)
                raise RunError(f"run {self.run_path} is being taken over by process "
                               f"{holder[0] if holder else '?'}; if no such process runs, the takeover was cut "
                               f"short: remove {self.takeover_path}")
            time.sleep(0.01)
        try:
            # Under the takeover file nobody else replaces the lock, and while the lock exists
            # nobody creates it; re-read it, since another taker may have won before we got here.
            if create_file(self.path, mine):
                return
            self.refuse_if_in_use()
            write_text_atomic(self.path, mine)
        finally:
            self.takeover_path.unlink()

    def release(self) -> None:
        """Remove the lock if this process holds it."""
        if self.owner() == _me():
            self.path.unlink(missing_ok=True)
