"""``kickctl compare-runs``: statistics across runs (or a sweep's cells) with rank tests, box plots and
learning curves; the statistics are :mod:`kickctl.compare`'s, the figures :mod:`kickctl.plots`'."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from kickctl.cli.common import CliError, _errors, _out, app
from kickctl.cli.tables import _print_comparison
from kickctl.runs import Run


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
    from kickctl.compare import compare, sweep_table
    from kickctl.sweep import SWEEP_JSON

    with _errors():
        sweeps = [p for p in runs if (p / SWEEP_JSON).is_file()]
        if sweeps and len(runs) > 1:
            raise CliError("give one sweep folder, or run directories (a sweep's cells are its run directories)")
        table = sweep_table(sweeps[0]) if sweeps else None
        opened = [Run.open(c["run"]) for c in table["cells"]] if table else [Run.open(p) for p in runs]
        result = compare(opened)
        if plot is not None:
            from kickctl.plots import comparison_figure, sweep_heatmap

            if table is not None and len(table["keys"]) == 2:
                sweep_heatmap(table, plot)
            else:
                comparison_figure(opened, plot)
            result["plot"] = str(plot)
        if curves is not None:
            from kickctl.compare import run_curves
            from kickctl.plots import curves_figure

            result["curves"] = {r.path.name: run_curves(r) for r in opened}
            if not any(result["curves"].values()):
                raise CliError("no run has learning curves: run kickctl evaluate RUN --at T1,T2,... first")
            curves_figure(opened, curves)
            result["curves_plot"] = str(curves)
        if fmt != "text" and not json_out:
            from kickctl.study import compare_markdown

            _out(compare_markdown(runs, fmt).rstrip("\n"))
        else:
            _print_comparison(result, table, json_out)
