"""An episode's ``trials.jsonl``: append-only, one JSON trial record a line, each line fsynced.

Its reader tolerates a truncated last line (a process killed mid-write) and, when a run is
resumed, :class:`TrialLog` cuts that partial line away before appending. An invalid complete
line is damage: it is refused (:class:`~kickctl.runs.RunError`, file and line), never repaired.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from kickctl.record import TRIAL_RECORD_VERSION, TrialRecord, log_entry
from kickctl.runs.errors import RunError

__all__ = ["TrialLog", "read_trials", "read_log", "read_trials_checked"]


def _scan(path: Path, version: int = TRIAL_RECORD_VERSION) -> tuple[list, int, str | None]:
    """Entries (trial records, unreachable goals) of a trials.jsonl, the byte length of its complete,
    valid prefix, and what is wrong with what follows the prefix if it is damage (an invalid complete
    line) rather than the torn last line a writer killed mid-line leaves (None)."""
    records: list = []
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


def _scan_undamaged(path: Path, version: int = TRIAL_RECORD_VERSION) -> tuple[list, int]:
    """:func:`_scan`, raising :class:`RunError` (file and line) if the log is damaged mid-file."""
    records, good, damage = _scan(path, version)
    if damage is not None:
        raise RunError(f"{path}:{len(records) + 1}: {damage}; the log is damaged, not just cut "
                       "short, so it is left as it is (repair or move it by hand)")
    return records, good


def read_trials_checked(path: Path | str, version: int = TRIAL_RECORD_VERSION) -> list[TrialRecord]:
    """:func:`read_trials`, but :class:`RunError` (file and line) if the log is damaged mid-file."""
    return _trials_only(_scan_undamaged(Path(path), version)[0])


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
