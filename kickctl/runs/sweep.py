"""A sweep folder on disk (:class:`Sweep`, :func:`open_sweep`): its ``sweep.json`` read, checked and saved.

The layout is :mod:`kickctl.sweeps`'s (which makes, resumes and runs sweeps); this module only reads
and writes the folder's record, as :class:`kickctl.runs.Run` does a run's, so that a reader of sweeps
(the statistics of :mod:`kickctl.comparison`, the reports) needs nothing of the run engine. Damage is
refused, never repaired: a ``sweep.json`` that is not a mapping with a list of cells raises
:class:`RunError` naming the file, and nothing is written.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass, field
from pathlib import Path

from kickctl.runs.atomic import read_json, write_json_atomic
from kickctl.runs.errors import RunError
from kickctl.runs.lock import pid_alive
from kickctl.runs.run import Run

__all__ = ["SWEEP_JSON", "Sweep", "open_sweep"]

#: The record of a sweep folder.
SWEEP_JSON = "sweep.json"



@dataclass
class Sweep:
    """A sweep folder and its ``sweep.json``."""

    path: Path
    record: dict = field(default_factory=dict)

    @property
    def json_path(self) -> Path:
        return self.path / SWEEP_JSON

    def save(self) -> None:
        write_json_atomic(self.json_path, self.record)

    def cell_run(self, cell: dict) -> Run:
        return Run(self.path / cell["run"])

    def status(self) -> str:
        """running | completed | interrupted | failed | crashed (its driver is gone without a final status)."""
        st = self.record.get("status", "crashed")
        if st != "running":
            return st
        if self.record.get("host") != socket.gethostname():
            return "running"
        return "running" if pid_alive(int(self.record.get("pid", -1))) else "crashed"

    def update_cell(self, name: str, **changes) -> None:
        for c in self.record["cells"]:
            if c["name"] == name:
                c.update(changes)
        self.save()


def open_sweep(path: Path | str) -> Sweep:
    """Open a sweep folder (RunError if it is not one, or its sweep.json is damaged)."""
    path = Path(path)
    if not (path / SWEEP_JSON).is_file():
        raise RunError(f"{path} is not a sweep (no {SWEEP_JSON})")
    try:
        record = read_json(path / SWEEP_JSON)
    except (OSError, ValueError) as e:
        raise RunError(f"cannot read {path / SWEEP_JSON}: {e}") from None
    if not isinstance(record, dict) or not isinstance(record.get("cells"), list) \
            or not all(isinstance(c, dict) and {"name", "regimen", "run"} <= set(c) for c in record["cells"]):
        raise RunError(f"{path / SWEEP_JSON} is damaged: expected a mapping with a list of cells "
                       "(name, regimen, run each); the sweep is left as it is")
    for key in ("seed", "episodes"):
        if not isinstance(record.get(key), int) or isinstance(record.get(key), bool):
            raise RunError(f"{path / SWEEP_JSON}: {key!r} is {record.get(key)!r}, expected a whole number; "
                           "the sweep is left as it is")
    return Sweep(path, record)
