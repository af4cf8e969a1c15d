"""Numbers as text: the one set of formatters of kickctl's tables and reports.

``kickctl compare-runs``, the HTML report (:mod:`kickctl.report`), the study library's Markdown
(:mod:`kickctl.study.markdown`) and every study of :mod:`kickctl.studies` write their numbers with
these, so a report states once how it writes a number (``digits``, whether it shows n or the median)
instead of keeping its own that drifts from the others'. The formatters of summaries take
:func:`kickctl.comparison.describe` results (``mean``, ``se``, ``n``, ``median``, ``q25``, ``q75``).
Missing values (no finite sample) are ``-``.

This module imports nothing of kickctl but :mod:`kickctl.stats`, so it sits in the lowest layer.
"""

from __future__ import annotations

import math

__all__ = ["fmt_value", "fmt_mean", "fmt_median_iqr", "fmt_iqm", "fmt_p", "fmt_probability", "DASH"]

DASH = "-"


def _num(x: float, digits: int, fixed: bool) -> str:
    return f"{x:.{digits}f}" if fixed else f"{x:.{digits}g}"


def fmt_value(v, digits: int = 3) -> str:
    """One value: a float to ``digits`` significant digits, anything else as its text, ``None`` as ``-``."""
    if v is None:
        return DASH
    return f"{v:.{digits}g}" if isinstance(v, float) else str(v)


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


def fmt_probability(d: dict | None, decimals: int = 2) -> str:
    """A probability of improvement (``{"p": ..., "ci": [lo, hi]}``, :func:`kickctl.stats.improvement_interval`)
    to ``decimals`` decimals with its interval when it has one: ``0.72 [0.55, 0.86]``; ``-`` if there is none."""
    if not d or d.get("p") is None:
        return DASH
    ci = f" [{d['ci'][0]:.{decimals}f}, {d['ci'][1]:.{decimals}f}]" if d.get("ci") else ""
    return f"{d['p']:.{decimals}f}{ci}"
