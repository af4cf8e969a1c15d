"""Whether a goal is out of the robot's reach: no executable kick is predicted to get there.

The episode asks its stage for a kick that the backend would execute
(:meth:`~kickctl.learning.stages.StageStack.stage_output` with ``feasible``, the
backend's :meth:`~kickctl.backends.contract.Backend.feasible_many` as the stack's
predicate). :func:`unreachable` reads the answer:

* ``"no_feasible_kick"``: the learner found no feasible kick at all (none of the
  solve's starts and end points, or of the nearest stored kicks, passes the check);
* ``"feasible_kicks_miss"``: the answer had to be moved off the learner's optimum
  onto the feasibility boundary, and the forward model is sure even so that it
  misses: its predicted miss less :data:`SURE` predictive standard deviations
  (latent and observation noise together) is still above the tolerance.

Why the second rule, and why only then: a kick the model is merely unsure of is
how the model learns, so an unconstrained answer is always tried, however far
its prediction (as before feasibility was asked). Where the optimum lay beyond
what the robot executes and the best executable kick is, with the model's
confidence, far from the goal, kicking it again and again teaches the model only
what it already predicts, and the goal's budget would go to it. Learners without
an outcome model (LWR, the inverse GP, the policies) have no predicted miss: for
them only the first rule applies.

An unreachable goal is logged (:class:`~kickctl.record.UnreachableGoal`), costs
no trial and neither extends nor breaks the prowess streak; after
:data:`MAX_IN_A_ROW` of them in a row a stage ends, not converged.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["unreachable", "SURE", "MAX_IN_A_ROW"]

#: Predictive standard deviations by which a constrained kick's predicted miss must exceed the tolerance
#: for the goal to count as out of reach (a one-sided 3-sigma bound: 0.13 % of misses predicted this
#: surely would in fact reach the goal, were the model's posterior right).
SURE = 3.0

#: Unreachable goals in a row after which a stage stops drawing goals (each costs no trial, so nothing
#: else would stop a stage whose whole condition space the robot cannot reach).
MAX_IN_A_ROW = 100


def unreachable(info: dict, tolerance: float) -> str | None:
    """Why the kick a stage answered (its prediction ``info``) reaches no goal, else None.

    Parameters
    ----------
    info : dict
        What :meth:`~kickctl.learning.stages.StageStack.stage_output` returned beside the kick, asked
        with ``feasible``: ``feasible``, ``constrained`` and, from a forward model, ``residual``,
        ``std`` and ``noise_std``.
    tolerance : float
        The stage's success tolerance (its xf units).
    """
    if info.get("feasible") is False:
        return "no_feasible_kick"
    if info.get("constrained") and "residual" in info:
        spread = math.sqrt(float(np.sum(np.square(info.get("std", 0.0))))
                           + float(np.sum(np.square(info.get("noise_std", 0.0)))))
        if info["residual"] - SURE * spread > tolerance:
            return "feasible_kicks_miss"
    return None
