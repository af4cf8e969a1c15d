"""An emulated cell's journal: every request received and every executed trial's result, one JSON
object a line, each line fsynced.

A restarted cell with the same journal reloads the stored results (:meth:`Journal.load`), so it
still answers a retried trial id with the stored result instead of kicking again. A result line
also holds the true outcome (``truth``), which is never sent to the client.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from kickctl.backends.hardware.protocol import encode

__all__ = ["Journal", "Stored"]


class Stored:
    """What a journal holds of the executions: ``results`` (trial id -> (trajectory digest, reply)),
    ``digest_count`` (digest -> how many times that trajectory ran) and ``executions`` (the last one's
    number)."""

    def __init__(self) -> None:
        self.results: dict[str, tuple[str, dict[str, Any]]] = {}
        self.digest_count: dict[str, int] = {}
        self.executions = 0


class Journal:
    """The JSONL journal at ``path``; None: a cell that keeps no journal (writes nothing, loads nothing).

    The file must be writable: ``OSError`` at construction otherwise, not in a request thread later.
    """

    def __init__(self, path: str | os.PathLike | None):
        self.path = Path(path) if path is not None else None
        if self.path is not None:
            try:
                with open(self.path, "a", encoding="utf-8"):
                    pass
            except OSError as exc:
                raise OSError(f"cannot write the journal {self.path}: {exc.strerror}") from None

    def load(self) -> Stored:
        """The results stored by earlier executions (a truncated last line is skipped)."""
        stored = Stored()
        if self.path is None or not self.path.exists():
            return stored
        with open(self.path, encoding="utf-8") as fh:
            for line in fh:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue          # a truncated last line
                if rec.get("event") == "result":
                    stored.results[rec["trial_id"]] = (rec["digest"], rec["reply"])
                    stored.digest_count[rec["digest"]] = stored.digest_count.get(rec["digest"], 0) + 1
                    stored.executions = max(stored.executions, int(rec.get("execution", 0)))
        return stored

    def write(self, rec: dict[str, Any]) -> None:
        """Append one line, flushed and fsynced."""
        if self.path is None:
            return
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(encode(rec).decode("utf-8"))
            fh.flush()
            os.fsync(fh.fileno())
