"""What the studies share: the held-out seed, the shipped regimens, templates, flow YAML, the stamp.

Each study of :mod:`kickctl.studies` is a spec (its cells, seeds, episodes, checkpoints: a
:class:`kickctl.study.Study`) plus its text. The text's prose is a Jinja2 template shipped with it
(``kickctl/studies/templates/<report>.md.j2``), filled in with the numbers the study computes from
:class:`kickctl.study.ResultTable`; the numbers are formatted by :mod:`kickctl.format`.
"""

from __future__ import annotations

import datetime as _dt
import sys
import time
from pathlib import Path
from typing import Callable, Iterable

__all__ = ["HELDOUT_SEED", "REGIMENS", "regimen", "render", "flow", "stderr_log", "stamp", "wall_seconds",
           "summary_line", "command", "write_doc", "kept_measurement"]

#: The held-out root seed of the reports (docs/results.md's): it chose no setting, so rows run on it
#: in several reports are the same episodes and comparable.
HELDOUT_SEED = 20261216

#: The regimens shipped with kickctl (package data: in a source checkout, the top-level ``regimens/``).
REGIMENS = Path(__file__).resolve().parents[1] / "regimens"


def regimen(name: str) -> str:
    """The path of the shipped regimen ``name`` (``"one-stage-gp.yaml"``, or ``"regimens/one-stage-gp.yaml"``
    as the docs write it), from an installed kickctl or a checkout alike. A regimen's ``extends:`` is read
    beside it, so shipped regimens extend each other."""
    path = REGIMENS / Path(name).name
    if not path.is_file():
        raise FileNotFoundError(f"{name}: no such regimen shipped with kickctl (in {REGIMENS})")
    return str(path)


def render(template: Path | str, **values) -> str:
    """The Jinja2 template at ``template`` rendered with ``values`` (every name it uses must be given)."""
    from jinja2 import Environment, FileSystemLoader, StrictUndefined

    template = Path(template)
    env = Environment(loader=FileSystemLoader(str(template.parent)), undefined=StrictUndefined,
                      keep_trailing_newline=True, autoescape=False, trim_blocks=True, lstrip_blocks=True)
    return env.get_template(template.name).render(**values)


def flow(value) -> str:
    """A value as one line of flow YAML (a --set / --grid value)."""
    import yaml

    return yaml.safe_dump(value, default_flow_style=True, width=1_000_000).strip().removesuffix("...").strip()


def stderr_log() -> Callable[[str], None]:
    """A ``log(msg)`` printing ``[  12s] msg`` (seconds since this call) on stderr, as the studies do."""
    t0 = time.time()

    def log(msg: str) -> None:
        print(f"[{time.time() - t0:6.0f}s] {msg}", file=sys.stderr, flush=True)

    return log


def _record(folder) -> dict:
    """The ``sweep.json`` of a sweep folder, else the ``run.json`` of a run directory (a path, or an
    object with a ``path``)."""
    import json

    path = Path(getattr(folder, "path", folder))
    record = path / "sweep.json" if (path / "sweep.json").exists() else path / "run.json"
    return json.loads(record.read_text())


def wall_seconds(folder) -> float:
    """A sweep's or a run's wall time as its record gives it: ``end - start`` (s; resumes included);
    ``nan`` while it has not ended."""
    rec = _record(folder)
    if not rec.get("start") or not rec.get("end"):
        return float("nan")
    return (_dt.datetime.fromisoformat(rec["end"]) - _dt.datetime.fromisoformat(rec["start"])).total_seconds()


def stamp(folders: Iterable) -> str:
    """When a study's runs were finished: the latest ``end`` (else ``start``) recorded by the sweep folders
    or run directories ``folders`` (paths, or objects with a ``path``: :class:`~kickctl.study.StudyResult`,
    :class:`~kickctl.runs.Run`), as ``YYYY-MM-DD HH:MM UTC``. A report stamped so is the same, byte for
    byte, each time it is rendered from the same runs (never the wall clock of the rendering)."""
    ends = []
    for f in folders:
        info = _record(f)
        when = info.get("end") or info.get("start")
        if when:
            ends.append(_dt.datetime.fromisoformat(when))
    if not ends:
        return "(no runs)"
    return max(ends).astimezone(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def summary_line(doc: str) -> str:
    """A module docstring's first sentence as one line of plain text (a study's ``describe()``):
    reST roles and literals unwrapped (``:mod:`x``` and ````x```` are ``x``)."""
    import re

    text = " ".join(doc.strip().split("\n\n")[0].split())
    text = re.sub(r":\w+:`([^`]*)`", r"\1", text).replace("``", "")
    return re.split(r"(?<=\.) (?=[A-Z])", text)[0]


def command(name: str, *, jobs: int, out: Path | str, **options) -> str:
    """The ``kickctl study run`` command line that regenerates report ``name`` with these options
    (each ``--option KEY=VALUE``, in the order given, quoted for a POSIX shell; ``None`` left out)."""
    import shlex

    parts = ["kickctl study run", name, "--jobs", str(jobs), "--out", shlex.quote(str(out))]
    for key, value in options.items():
        if value is not None:
            parts += ["--option", shlex.quote(f"{key}={flow(value)}")]
    return " ".join(parts)


def write_doc(text: str, doc: Path | str | None, out: Path | str, name: str) -> Path:
    """Write a study's report to ``doc``, or (``None``) to ``out/name`` (``name``: its docs/ file); its path."""
    path = Path(doc) if doc is not None else Path(out) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def kept_measurement(path: Path | str, key: dict, measure: Callable[[], dict]) -> dict:
    """A measurement a study makes at report time (a timing, not a run), kept at ``path`` beside its runs.

    Read back when the file holds the same ``key`` (what was measured: its inputs, as JSON), else made
    (``measure()``) and written atomically with it. So a report whose runs are reused is written again byte
    for byte, its timings those of the first measurement; a key that changed (other inputs) measures again."""
    from kickctl.io import jsonable
    from kickctl.runs.atomic import read_json, write_json_atomic

    path, key = Path(path), jsonable(key)
    try:
        kept = read_json(path)
    except (OSError, ValueError):
        kept = None
    if isinstance(kept, dict) and kept.get("key") == key and "value" in kept:
        return kept["value"]
    value = measure()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, {"key": key, "value": value})
    return read_json(path)["value"]   # as read back: a first report and a later one see the same values
