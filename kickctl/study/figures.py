"""The common figures of a study, drawn by :mod:`kickctl.plots` from its results."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from kickctl.runs import Run

__all__ = ["curves", "boxes"]


def _runs(table, cells: Sequence[str] | None) -> tuple[list[Run], list[str]]:
    names = list(cells) if cells is not None else table.cells
    runs = []
    for name in names:
        col = table.cell(name).column("run")
        if not col:
            raise ValueError(f"cell {name!r} has no run yet")
        runs.append(Run.open(col[0]))
    return runs, names


def curves(table, path: Path | str, *, cells: Sequence[str] | None = None, labels: Sequence[str] | None = None,
           metric: str = "mean_error", title: str | None = None, levels: Sequence[float] = ()) -> Path:
    """Learning curves of the cells (median over episodes, interquartile band): ``plots.curves_figure``."""
    from kickctl.plots import curves_figure

    runs, names = _runs(table, cells)
    return curves_figure(runs, path, labels=list(labels) if labels is not None else names, metric=metric,
                         title=title, levels=levels)


def boxes(table, path: Path | str, *, cells: Sequence[str] | None = None) -> Path:
    """Box plots of trials to learn and evaluation error per cell: ``plots.comparison_figure``."""
    from kickctl.plots import comparison_figure

    runs, _ = _runs(table, cells)
    return comparison_figure(runs, path)
