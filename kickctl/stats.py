"""Robust statistics across episodes: interquartile mean with a stratified bootstrap interval,
probability of improvement between two runs (Agarwal et al., "Deep RL at the edge of the
statistical precipice", NeurIPS 2021 — the practice rliable implements).

An episode is an independent training from its own seed: rliable's "run". A kickctl run holds
the episodes of one task, so a run is one stratum; the functions take any number of strata (the
episodes of several tasks, say) and resample within each, never across.

Why not rliable itself: rliable 1.2 installs with numpy 2.4 and scipy 1.17, but does not import
(its bootstrap comes from ``arch``, whose 7.2 release fails at import against pandas 3:
``deprecate_kwarg() missing 1 required positional argument``), and it would pull in arch,
statsmodels, pandas and seaborn for three formulas. ``scipy.stats.bootstrap`` resamples several
samples independently (``paired=False``), which is exactly the stratified bootstrap, and takes an
explicit ``numpy.random.Generator``.

Every interval is computed from a fresh ``numpy.random.default_rng(seed)`` (default
:data:`BOOTSTRAP_SEED`), so an output does not depend on what else was computed before it: the
same data give the same interval, bit for bit.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["iqm", "iqm_interval", "probability_of_improvement", "improvement_interval", "BOOTSTRAP_SEED",
           "RESAMPLES", "CONFIDENCE"]

#: the seed of every bootstrap unless one is given
BOOTSTRAP_SEED = 2021
#: bootstrap resamples per interval
RESAMPLES = 2000
#: confidence level of the intervals (percentile intervals)
CONFIDENCE = 0.95


def _finite(values) -> np.ndarray:
    return np.array([float(x) for x in values if x is not None and math.isfinite(float(x))], float)


def _trim_mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """The interquartile mean along ``axis``: the mean of what is left after cutting
    floor(n/4) values from each end of the sorted values (scipy's ``trim_mean(x, 0.25)``)."""
    from scipy.stats import trim_mean

    return trim_mean(x, 0.25, axis=axis)


def iqm(values: Sequence[float]) -> float | None:
    """Interquartile mean of the finite values (None if there are none)."""
    v = _finite(values)
    return float(_trim_mean(v)) if len(v) else None


def _interval(samples: list[np.ndarray], statistic, seed: int, resamples: int, confidence: float):
    from scipy.stats import bootstrap

    res = bootstrap(samples, statistic, n_resamples=resamples, confidence_level=confidence, method="percentile",
                    paired=False, vectorized=True, rng=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return [lo, hi] if math.isfinite(lo) and math.isfinite(hi) else None


def iqm_interval(strata: Sequence[Sequence[float]], *, seed: int = BOOTSTRAP_SEED, resamples: int = RESAMPLES,
                 confidence: float = CONFIDENCE) -> dict[str, Any]:
    """IQM of the pooled strata with a stratified bootstrap percentile interval.

    Each resample draws, within every stratum, as many values as it holds, with replacement, and
    takes the IQM of them pooled. Returns ``{"iqm", "ci": [low, high] | None, "n", "confidence",
    "resamples", "seed"}``; no interval with fewer than two values in a stratum (nothing to resample).
    """
    data = [_finite(s) for s in strata]
    data = [d for d in data if len(d)]
    n = sum(len(d) for d in data)
    out = {"iqm": None, "ci": None, "n": n, "confidence": confidence, "resamples": resamples, "seed": seed}
    if n == 0:
        return out
    out["iqm"] = float(_trim_mean(np.concatenate(data)))
    if all(len(d) >= 2 for d in data):
        def pooled_iqm(*samples, axis=-1):
            return _trim_mean(np.concatenate(samples, axis=axis), axis=axis)

        out["ci"] = _interval(data, pooled_iqm, seed, resamples, confidence)
    return out


def _improvement(a: np.ndarray, b: np.ndarray, lower_is_better: bool) -> np.ndarray:
    """P(X < Y) + P(X = Y) / 2 for X from ``a``, Y from ``b`` (along the last axis; swapped if
    higher is better): the Mann-Whitney U statistic over n_a n_b."""
    d = a[..., :, None] - b[..., None, :]
    if not lower_is_better:
        d = -d
    return ((d < 0).sum(axis=(-2, -1)) + 0.5 * (d == 0).sum(axis=(-2, -1))) / (a.shape[-1] * b.shape[-1])


def probability_of_improvement(a: Sequence[float], b: Sequence[float], *, lower_is_better: bool = True) -> float | None:
    """The probability that an episode of ``a`` does better than one of ``b`` (ties count half)."""
    x, y = _finite(a), _finite(b)
    if not len(x) or not len(y):
        return None
    return float(_improvement(x, y, lower_is_better))


def improvement_interval(a: Sequence[float], b: Sequence[float], *, lower_is_better: bool = True,
                         seed: int = BOOTSTRAP_SEED, resamples: int = RESAMPLES,
                         confidence: float = CONFIDENCE) -> dict[str, Any]:
    """:func:`probability_of_improvement` of ``a`` over ``b`` with a stratified bootstrap interval
    (the episodes of each run resampled within the run). ``{"p", "ci", "n": [n_a, n_b], ...}``."""
    x, y = _finite(a), _finite(b)
    out = {"p": probability_of_improvement(x, y, lower_is_better=lower_is_better), "ci": None,
           "n": [len(x), len(y)], "lower_is_better": lower_is_better, "confidence": confidence,
           "resamples": resamples, "seed": seed}
    if len(x) >= 2 and len(y) >= 2:
        def stat(s, t, axis=-1):
            return _improvement(np.moveaxis(s, axis, -1), np.moveaxis(t, axis, -1), lower_is_better)

        out["ci"] = _interval([x, y], stat, seed, resamples, confidence)
    return out
