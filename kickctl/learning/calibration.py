"""A forward model's predictive spread checked against its own recent kicks, and widened where it was too
narrow (``stop: {kind: predicted-error, calibrate: ...}``, :mod:`kickctl.training.stop_rules`).

Before a kick's experience is stored, the stage's model predicts its outcome: per component a mean
``mu``, a latent standard deviation ``s`` and the fitted observation noise ``n``. Once the kick has
landed at ``xf``, its *score* is the length of its standardised miss,
``||(xf - mu) / sqrt(s^2 + n^2)||`` (:func:`miss_score`). The prediction was made before the model
saw the kick, so the score is an honest, held-out check of the model, and it costs no kick. Where the
predictive distribution is right (Gaussian, independent components, as
:func:`~kickctl.learning.design.predicted_success` takes it), a score squared is chi-square with ``p``
degrees of freedom (``p`` the components).

From the last ``k`` scores, the split-conformal quantile at level ``beta`` (:func:`conformal_quantile`:
the ``ceil((k + 1) beta)``-th smallest score, infinite when that is more than ``k``) bounds a fresh
kick's score with probability at least ``beta`` when the kicks are exchangeable. The model's own
``beta``-quantile of the score is ``chi_p^-1(beta)``; widening its predictive spread by
``c = q / chi_p^-1(beta)`` makes the two agree (:func:`calibration_scale`). The scale is never below 1:
a few lucky kicks do not make the model surer than it says, since the stop rule asks again before
every goal and would otherwise stop at the first run of small misses.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.stats import chi

__all__ = ["miss_score", "conformal_quantile", "calibration_scale", "widened"]


def miss_score(prediction: dict, achieved) -> float:
    """The standardised miss of a kick: ``||(achieved - predicted) / sqrt(std^2 + noise_std^2)||``.

    Parameters
    ----------
    prediction : dict
        The model's predictive distribution of the kick's outcome, made before the kick was stored:
        ``predicted``, ``std`` and (optional, else 0) ``noise_std`` per component.
    achieved : array_like
        The outcome, the same components.

    Returns
    -------
    float
        ``inf`` where the prediction is not finite or its spread is zero and the miss is not.
    """
    mean = np.asarray(prediction["predicted"], float)
    std = np.asarray(prediction["std"], float)
    noise = np.asarray(prediction.get("noise_std", np.zeros_like(std)), float)
    r = np.asarray(achieved, float) - mean
    spread = np.sqrt(std**2 + noise**2)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(spread))):
        return math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(r == 0.0, 0.0, r / spread)
    return float(np.linalg.norm(z))


def conformal_quantile(scores: Sequence[float], level: float) -> float:
    """The split-conformal quantile of ``scores`` at ``level``: the ``ceil((k + 1) level)``-th smallest of
    the ``k`` scores, ``inf`` when that rank is more than ``k`` (too few scores to bound a fresh one
    at this level).

    Parameters
    ----------
    scores : sequence of float
    level : float
        In (0, 1).
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1) (got {level!r})")
    k = len(scores)
    rank = math.ceil((k + 1) * level - 1e-12)  # (the tolerance keeps an exact product from rounding up)
    if rank > k:
        return math.inf
    return float(np.sort(np.asarray(scores, float))[rank - 1])


def calibration_scale(scores: Sequence[float], level: float, components: int) -> float:
    """The factor by which a model's predictive standard deviations are widened so that its
    ``level``-quantile of the score is the scores' conformal quantile: ``max(1, q / chi_p^-1(level))``.

    Parameters
    ----------
    scores : sequence of float
        The model's recent :func:`miss_score` values.
    level : float
        The quantile's level, in (0, 1).
    components : int
        ``p``, the outcome components a score is made of.

    Returns
    -------
    float
        At least 1; ``inf`` when the scores are too few for the level (:func:`conformal_quantile`).
    """
    q = conformal_quantile(scores, level)
    return max(1.0, q / float(chi.ppf(level, components)))


def widened(prediction: dict, scale: float) -> dict:
    """``prediction`` with its ``std`` and ``noise_std`` multiplied by ``scale`` (the mean kept)."""
    std = np.asarray(prediction["std"], float)
    noise = np.asarray(prediction.get("noise_std", np.zeros_like(std)), float)
    return {**prediction, "std": std * scale, "noise_std": noise * scale}
