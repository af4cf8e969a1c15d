"""``kickctl compare-runs``: statistics across runs (or a sweep's cells) with rank tests, box plots and
learning curves; the comparison is :func:`kickctl.comparison` (:mod:`kickctl.api`), here only printed."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import _errors, _out, _say, app
from kickctl.cli.tables import _print_comparison


@app.command("compare-runs")
def compare_runs(
    runs: Annotated[list[Path], typer.Argument(metavar="RUN...", help="Run directories to compare, or one sweep folder (its cells).")],
    json_out: Annotated[bool, typer.Option("--json", help="Print the comparison as JSON on stdout.")] = False,
    plot: Annotated[Optional[Path], typer.Option(help="Write box plots and learning curves (a sweep over two keys: heat maps) to this image file.")] = None,
    curves: Annotated[Optional[Path], typer.Option(help="Write the runs' evaluation mean error against trials (from kickctl evaluate --at) to this image file.")] = None,
    fmt: Annotated[str, typer.Option("--format", help="text | markdown (the per-cell table and rank tests the reports use, kickctl.study).")] = "text",
) -> None:
    """Trials to learn and evaluation errors across episodes, per run, with rank tests between runs.

    Given one sweep folder, every cell in a table keyed by its grid values.
    With --curves, the median and interquartile band over episodes of each run's
    learning curve (evaluation mean error after t trials), all runs on one figure.
    """
    from kickctl import api

    with _errors():
        result = api.compare(runs, plot=plot, curves=curves, log=_say)
        if fmt != "text" and not json_out:
            from kickctl.study import compare_markdown

            _out(compare_markdown(runs, fmt).rstrip("\n"))
        else:
            _print_comparison(result.stats, result.sweep, json_out)
