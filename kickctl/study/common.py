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

__all__ = ["HELDOUT_SEED", "REGIMENS", "regimen", "render", "flow", "stderr_log", "stamp", "command"]

#: The held-out root seed of the reports (docs/results.md's): it chose no setting, so rows run on it
#: in several reports are the same episodes and comparable.
HELDOUT_SEED = 20261216

#: The regimens shipped with kickctl (package data: in a source checkout, the top-level ``regimens/``).
REGIMENS = Path(__file__).resolve().parents[1] / "regimens"


def regimen(name: str) -> str:
    """The path of the shipped regimen ``name`` (``"one-stage-gp.yaml"``), from an installed kickctl or a
    checkout alike. A regimen's ``extends:`` is read beside it, so shipped regimens extend each other."""
    path = REGIMENS / name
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


def stamp(results: Iterable) -> str:
    """When the study's runs were finished: the latest ``end`` of the sweeps of ``results``
    (:class:`~kickctl.study.StudyResult`), as ``YYYY-MM-DD HH:MM UTC``. A report stamped so is the same,
    byte for byte, each time it is rendered from the same runs (never the wall clock of the rendering)."""
    ends = [r.sweep.record.get("end") or r.sweep.record.get("start") for r in results]
    ends = [_dt.datetime.fromisoformat(e) for e in ends if e]
    if not ends:
        return "(no runs)"
    return max(ends).astimezone(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def command(name: str, *, jobs: int, out: Path | str, **options) -> str:
    """The ``kickctl study run`` command line that regenerates report ``name`` with these options
    (each ``--option KEY=VALUE``, in the order given; ``None`` left out)."""
    parts = ["kickctl study run", name, "--jobs", str(jobs), "--out", str(out)]
    for key, value in options.items():
        if value is not None:
            parts += ["--option", f"{key}={flow(value)}"]
    return " ".join(parts)
