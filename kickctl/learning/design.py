"""Sequential experimental design: the goal the learner knows least (``goal_sampling: informative``).

The paper's section 5 proposes choosing the next trial by experimental design
instead of at random. ``goal_sampling: informative`` does this for a stage's
fresh goals: of :data:`INFORMATIVE_CANDIDATES` goals drawn uniformly from the
stage's conditions, it attempts the one where the stage's learner predicts the
largest error of its own estimate. That is the classical sequential design
rule of putting the next experiment where the prediction variance is largest
(it spreads a design toward D-optimality), made cheap by asking the learner
only at a few candidates.

The predicted error is :func:`predicted_error` of the learner's prediction
info. A learner that gives ``info["predicted_error"]`` (the Gaussian-process
learners: their posterior standard deviation) is taken at its word. For
locally weighted regression it is computed from the local fit:

``predicted_error = sqrt(press * query_leverage)``

``press`` is the fit's leave-one-out criterion (the weighted mean squared
leave-one-out residual of h over the chosen neighbourhood, summed over the
outputs): how well an affine model explains the neighbourhood, an estimate of
the residual variance there. ``query_leverage`` is ``sum_i l_i^2``, with
``l_i`` the weight of stored point i in the estimate at the query (the
estimate is linear in the stored outputs): small inside a dense
neighbourhood, growing with the square of the distance as the query leaves it
(extrapolation), and unchanged by a common scale of the kernel's weights (a
neighbourhood whose points all sit near the bandwidth is not 1e8 times less
certain than its neighbour's). Their product is the variance of the local estimate at the
query under that residual variance, the same quantity as a GP's latent
posterior variance, so a candidate ranks high when its neighbourhood is badly
explained, thinly populated, or far away. Both factors are per query, in the
stage's output units, so the numbers of one stage's candidates compare
directly. A fit that fell back to the weighted mean (no criterion) predicts an
infinite error: the memory knows nothing there, and such a candidate wins.

One exception keeps the rule from chasing goals the robot cannot reach: a
candidate whose trajectory (the frozen stages' base plus the stage's estimate)
leaves the backend's parameter box ranks below every candidate inside it. The
memory stays ignorant around an unreachable goal however often it is tried
(what is stored is where the ball went, not where it was sent), so without
this the largest predicted error keeps pointing at the corners of the goal
beyond the robot's reach, whose goals are given up only after their whole
budget (docs/decomposition.md).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

__all__ = ["INFORMATIVE_CANDIDATES", "predicted_error", "predicted_success", "SUCCESS_DRAWS", "most_informative"]

#: candidates drawn per goal by ``goal_sampling: informative`` (as many as ``spread`` draws)
INFORMATIVE_CANDIDATES = 8


def predicted_error(info: dict) -> float:
    """The error a learner predicts for its own estimate, from its prediction ``info``.

    Parameters
    ----------
    info : dict
        What the learner's ``predict`` returned beside the estimate: with
        ``predicted_error`` (taken as it is), or a local fit's ``press`` and
        ``query_leverage`` (:func:`kickctl.learning.lwr.local_fit`).

    Returns
    -------
    float
        ``info["predicted_error"]`` if present, else
        ``sqrt(press * query_leverage)``; ``inf`` when the fit has no
        criterion (``press`` infinite).

    Raises
    ------
    ValueError
        If ``info`` has neither ``predicted_error`` nor ``press`` and ``query_leverage``.
    """
    if "predicted_error" in info:
        return float(info["predicted_error"])
    try:
        press, leverage = float(info["press"]), float(info["query_leverage"])
    except KeyError:
        raise ValueError("the learner's prediction info has no 'predicted_error' nor 'press' and "
                         f"'query_leverage' (it has {', '.join(sorted(info)) or 'nothing'})") from None
    if not math.isfinite(press):
        return math.inf
    return math.sqrt(max(press, 0.0) * max(leverage, 0.0))


#: standard normal draws of :func:`predicted_success` (fixed: the same for every call, so the probability is
#: a deterministic function of the prediction; 4096 draws put its Monte Carlo error at about 0.008 or less)
SUCCESS_DRAWS = 4096


def predicted_success(info: dict, target, at: float) -> float:
    """The probability, under a forward model's predictive distribution, that the kick it would send lands
    within ``at`` of ``target``.

    The outcome is taken as Gaussian, independent per component, with mean
    ``info["predicted"]`` and variance ``std^2 + noise_std^2`` (the latent
    uncertainty plus the fitted observation noise: what a kick's achieved
    outcome scatters by); the probability of ``||outcome - target|| < at`` is
    estimated with :data:`SUCCESS_DRAWS` fixed standard normal draws.

    Parameters
    ----------
    info : dict
        A forward model's prediction info: ``predicted``, ``std`` and (optional) ``noise_std``, per
        outcome component (:meth:`kickctl.learning.gp.GPForward.solve`).
    target : array_like
        The wanted outcome, the same components.
    at : float
        The error bound, the outcome's units.
    """
    mean = np.asarray(info["predicted"], float)
    std = np.asarray(info["std"], float)
    noise = np.asarray(info.get("noise_std", np.zeros_like(std)), float)
    r = mean - np.asarray(target, float)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(std))):
        return 0.0
    z = _standard_normal(len(r))
    miss = r + z * np.sqrt(std**2 + noise**2)
    return float(np.mean(np.einsum("kp,kp->k", miss, miss) < at * at))


_NORMAL: dict[int, np.ndarray] = {}


def _standard_normal(p: int) -> np.ndarray:
    if p not in _NORMAL:
        _NORMAL[p] = np.random.default_rng(20261).standard_normal((SUCCESS_DRAWS, p))
    return _NORMAL[p]


def most_informative(errors: Sequence[float], inside: Sequence[bool]) -> int:
    """Index of the candidate to attempt: the largest predicted error among those whose estimate is
    inside the parameter box (among all candidates if none is); the first of equals.

    Parameters
    ----------
    errors : sequence of float
        :func:`predicted_error` at each candidate.
    inside : sequence of bool
        Whether the trajectory the learner would send there (the frozen
        stages' base plus the stage's estimate) lies inside the backend's
        parameter box.
    """
    if len(errors) != len(inside) or not errors:
        raise ValueError(f"need one 'inside' flag per candidate and at least one candidate "
                         f"(got {len(errors)} error(s), {len(inside)} flag(s))")
    keys = [(bool(i), float(e)) for e, i in zip(errors, inside)]
    return max(range(len(keys)), key=lambda j: (keys[j], -j))
