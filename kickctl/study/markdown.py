"""Markdown for studies: one set of number formatters and one table writer for every report.

The formatters take :func:`kickctl.compare.describe` results (``mean``, ``se``, ``n``, ``median``,
``q25``, ``q75``), so a report states once how it writes a number (``digits``, whether it shows n
or the median) instead of keeping its own ``_ms`` that drifts from the others'. Missing values
(no finite sample) are ``-``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

from kickctl.runs import Run

__all__ = ["fmt_mean", "fmt_median_iqr", "fmt_iqm", "fmt_p", "markdown_table", "results_markdown",
           "compare_markdown", "DASH"]

DASH = "-"


def _num(x: float, digits: int, fixed: bool) -> str:
    return f"{x:.{digits}f}" if fixed else f"{x:.{digits}g}"


def fmt_mean(d: dict | None, digits: int = 3, *, se_digits: int | None = None, n: bool = False,
             median: bool = False, scale: float = 1.0, fixed: bool = False) -> str:
    """``mean ± s.e.`` of a describe result: ``0.231 ± 0.018``.

    ``digits`` significant digits (``fixed``: decimals) for the mean, ``se_digits`` for the standard
    error (default ``digits``); ``n`` adds `` (n=20)``, ``median`` adds `` (0.22)``; values times
    ``scale``. No standard error (n = 1): the mean alone."""
    if not d or not d.get("n") or d.get("mean") is None:
        return DASH
    sd = digits if se_digits is None else se_digits
    se = f" ± {_num(d['se'] * scale, sd, fixed)}" if d.get("se") is not None else ""
    out = f"{_num(d['mean'] * scale, digits, fixed)}{se}"
    if median:
        out += f" ({_num(d['median'] * scale, digits, fixed)})"
    if n:
        out += f" (n={d['n']})"
    return out


def fmt_median_iqr(d: dict | None, digits: int = 0, *, fixed: bool = True) -> str:
    """``median [q25, q75]`` (default whole numbers: trial counts)."""
    if not d or not d.get("n") or d.get("median") is None:
        return DASH
    return f"{_num(d['median'], digits, fixed)} [{_num(d['q25'], digits, fixed)}, {_num(d['q75'], digits, fixed)}]"


def fmt_iqm(values_or_interval, digits: int = 3, *, interval: bool = True) -> str:
    """Interquartile mean (:mod:`kickctl.stats`), with its stratified bootstrap interval:
    ``0.21 [0.18, 0.25]``. Takes the values, or an :func:`kickctl.stats.iqm_interval` result."""
    from kickctl.stats import iqm, iqm_interval

    d = values_or_interval
    if not isinstance(d, dict):
        d = iqm_interval([list(d)]) if interval else {"iqm": iqm(list(d)), "ci": None}
    if d.get("iqm") is None:
        return DASH
    ci = f" [{d['ci'][0]:.{digits}g}, {d['ci'][1]:.{digits}g}]" if interval and d.get("ci") else ""
    return f"{d['iqm']:.{digits}g}{ci}"


def fmt_p(test: dict | None, digits: int = 2) -> str:
    """A test's p value (``{"p": ...}``) to ``digits`` significant digits, ``-`` if there is none."""
    p = (test or {}).get("p")
    return DASH if p is None or not math.isfinite(p) else f"{p:.{digits}g}"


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
    from kickctl.compare import episode_metrics
    from kickctl.sweep import SWEEP_JSON, open_sweep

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

    from kickctl.compare import rank_test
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
