"""Markdown for studies: one table writer for every report, the per-cell results table, and
``kickctl compare-runs --format markdown``.

The numbers in them are written by :mod:`kickctl.format` (the one set of formatters; its names are
re-exported here for the studies that import them from this module).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from kickctl.format import DASH, fmt_iqm, fmt_mean, fmt_median_iqr, fmt_p
from kickctl.runs import Run

__all__ = ["fmt_mean", "fmt_median_iqr", "fmt_iqm", "fmt_p", "markdown_table", "results_markdown",
           "compare_markdown", "DASH"]


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]], align: Sequence[str] | None = None
                   ) -> list[str]:
    """A GitHub Markdown table as lines: ``| a | b |``, the rule (``---``; ``align`` items ``l``,
    ``r``, ``c`` give ``:---``, ``---:``, ``:---:``), then a line per row (cells as text, ``|``
    escaped)."""
    rule = {"l": ":---", "r": "---:", "c": ":---:", "": "---"}
    align = list(align) if align is not None else [""] * len(header)
    if len(align) != len(header):
        raise ValueError(f"align has {len(align)} items, the header {len(header)}")

    def line(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    out = [line(header), "|" + "|".join(rule[a] for a in align) + "|"]
    for r in rows:
        if len(r) != len(header):
            raise ValueError(f"a row has {len(r)} cells, the header {len(header)}: {list(r)!r}")
        out.append(line(r))
    return out


def results_markdown(table, metrics: Sequence[str] = ("trials_total", "mean_error", "worst_error")) -> list[str]:
    """The common per-cell table of a :class:`~kickctl.study.table.ResultTable`: cell, episodes
    converged, then for each metric mean ± s.e. (n=), median and IQM."""
    labels = {"trials_total": "trials", "demonstrations": "demonstrations", "mean_error": "eval mean error (m)",
              "median_error": "eval median error (m)", "worst_error": "eval worst error (m)",
              "success_rate": "eval success"}
    header = ["cell", "converged"]
    for m in metrics:
        label = labels.get(m, m)
        header += [f"{label}: mean ± s.e. (n)", "median", "IQM [95% CI]"]
    rows = []
    for s in table.summary(metrics):
        row = [f"`{s['cell']}`", f"{s['converged']}/{s['episodes']}"]
        for m in metrics:
            digits = 4 if m == "trials_total" else 3
            d = s[m]
            row += [fmt_mean(d, digits, n=True), DASH if not d["n"] else f"{d['median']:.{digits}g}",
                    fmt_iqm(table.cell(s["cell"]).values(m), digits)]
        rows.append(row)
    return markdown_table(header, rows, ["l", "r"] + ["r"] * (3 * len(metrics)))


def _evaluations(paths: Sequence[Path | str]) -> list[str]:
    """How the episodes of the runs (or sweeps' cells) at ``paths`` were evaluated, each way once."""
    from kickctl.comparison import episode_metrics
    from kickctl.sweeps import SWEEP_JSON, open_sweep

    runs = []
    for p in map(Path, paths):
        if (p / SWEEP_JSON).is_file():
            sw = open_sweep(p)
            runs += [Run.open(sw.path / c["run"]) for c in sw.record["cells"] if (sw.path / c["run"] / "run.json").is_file()]
        else:
            runs.append(Run.open(p))
    return sorted({r["evaluation"] for run in runs for r in episode_metrics(run) if r["evaluation"]})


def compare_markdown(paths: Sequence[Path | str], fmt: str = "markdown") -> str:
    """``kickctl compare-runs --format markdown``: the per-cell table of the runs (or one sweep's
    cells), then the rank tests between every pair of cells. ``fmt`` other than ``markdown``:
    RunError (a usage error, exit 2)."""
    from itertools import combinations

    from kickctl.comparison import rank_test
    from kickctl.runs import RunError
    from kickctl.study.table import ResultTable

    if fmt != "markdown":
        raise RunError(f"--format {fmt!r}: expected text or markdown")
    table = ResultTable.from_runs(paths)
    lines = results_markdown(table) + ["", f"Evaluation (mode, n, seed): {' + '.join(_evaluations(paths)) or 'none'}"]
    cells = table.by_cell()
    if len(cells) > 1:
        lines += ["", "Mann-Whitney U, two-sided (p):", ""]
        rows = []
        for a, b in combinations(cells, 2):
            rows.append([f"`{a}`", f"`{b}`", fmt_p(rank_test(cells[a].values("trials_total"),
                                                            cells[b].values("trials_total")), 3),
                         fmt_p(rank_test(cells[a].values("mean_error"), cells[b].values("mean_error")), 3)])
        lines += markdown_table(["a", "b", "p (trials)", "p (eval mean error)"], rows, ["l", "l", "r", "r"])
    return "\n".join(lines) + "\n"
