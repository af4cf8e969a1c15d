"""What the report scripts share: the held-out seed, the prose templates, flow YAML.

Each report (``paper.py``, ``peers.py``, ``dimension.py``, ``decomposition.py``) is a spec (its cells,
seeds, episodes, checkpoints: a :class:`kickctl.study.Study`) plus its text. The text's prose lives in a
Jinja2 template beside it, ``benchmarks/reports/<report>.md.j2``, filled in with the numbers the script
computes from :class:`kickctl.study.ResultTable`; the numbers are formatted by
:mod:`kickctl.study.markdown`.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEMPLATES = Path(__file__).resolve().parent / "reports"

#: The held-out root seed of the reports (docs/results.md's): it chose no setting, so rows run on it
#: in several reports are the same episodes and comparable.
HELDOUT_SEED = 20261216


def render(name: str, **values) -> str:
    """``benchmarks/reports/<name>`` rendered with ``values`` (every name the template uses must be given)."""
    from jinja2 import Environment, FileSystemLoader, StrictUndefined

    env = Environment(loader=FileSystemLoader(str(TEMPLATES)), undefined=StrictUndefined, keep_trailing_newline=True,
                      autoescape=False, trim_blocks=True, lstrip_blocks=True)
    return env.get_template(name).render(**values)


def flow(value) -> str:
    """A value as one line of flow YAML (a --set / --grid value)."""
    import yaml

    return yaml.safe_dump(value, default_flow_style=True, width=1_000_000).strip().removesuffix("...").strip()


def report_parser(description: str, doc: str, *, seed: int, episodes: int | None = None):
    """The options every report script takes: ``--jobs``, ``--seed``, ``--episodes`` (when it has a
    default), ``--out`` (where the runs go, default ``runs/``) and ``--doc`` (default ``docs/<doc>``)."""
    import argparse

    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=seed)
    if episodes is not None:
        ap.add_argument("--episodes", type=int, default=episodes)
    ap.add_argument("--out", type=Path, default=ROOT / "runs")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / doc)
    return ap


def stderr_log():
    """A ``log(msg)`` printing ``[  12s] msg`` (seconds since this call) on stderr, as the reports do."""
    import sys
    import time

    t0 = time.time()

    def log(msg: str) -> None:
        print(f"[{time.time() - t0:6.0f}s] {msg}", file=sys.stderr, flush=True)

    return log
