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

With the stage's ``reach: limits`` (the default) a third rule holds for a goal
itself, not for the practice targets drawn around it
(:func:`held_by_limits`):

* ``"box_kicks_miss"``: the forward model's answer lies on an end of the h
  box (a component at its low or high limit, ``info["at_bound"]``), it is sure
  that this kick misses by more than the tolerance, and the model's own
  optimum of the mean miss alone (the same solve with ``variance_weight`` 0,
  which trusts the mean where data is thin) is a sure miss too.

It is asked before every further trial at a goal once :data:`EVIDENCE` kicks
were made at it, never before its first: the model's certainty is trusted only
where it rests on kicks made for this goal. (Asked before the first kick, it
ended a goal after the five demonstrations, whose outcomes are all the middle
of the goal: a model of constant outputs is sure of everything; the goal was
reached in 13 trials without the rule, tuning root seed 3600, episode 13.) A goal at a corner of the condition space (a fast ball at a wide
angle, aimed high into a far corner) can lie beyond what the h box reaches:
the walk toward it then stalls at the box's end while each practice kick is
stored next to the last, and the goal's budget went to it (docs/results.md,
the spending table: 60, 60 and 54 trials at three such goals of one episode;
in one traced goal the model was sure after 12 of them that the best kick in
the box misses by 0.43 m, and spent 48 more). ``reach: feasibility`` keeps the
first two rules only (before issue 36's corners work).

An unreachable goal is logged (:class:`~kickctl.record.UnreachableGoal`), costs
no trial and neither extends nor breaks the prowess streak; after
:data:`MAX_IN_A_ROW` of them in a row a stage ends, not converged.
"""

from __future__ import annotations

import math

import numpy as np

from kickctl.learning.params import REACH_RULES

__all__ = ["unreachable", "held_by_limits", "sure_miss", "SURE", "EVIDENCE", "MAX_IN_A_ROW", "REACH_RULES"]

#: Predictive standard deviations by which a constrained kick's predicted miss must exceed the tolerance
#: for the goal to count as out of reach (a one-sided 3-sigma bound: 0.13 % of misses predicted this
#: surely would in fact reach the goal, were the model's posterior right).
SURE = 3.0

#: Kicks at a goal before the ``reach: limits`` rule may end it (:func:`held_by_limits`). In the traced goal
#: the model was sure after 12 of them.
EVIDENCE = 5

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
    if info.get("constrained") and sure_miss(info, tolerance):
        return "feasible_kicks_miss"
    return None


def sure_miss(info: dict, tolerance: float) -> bool:
    """Whether a forward model is sure the kick of ``info`` misses: its predicted miss (``residual``) less
    :data:`SURE` predictive standard deviations (``std``, latent, and ``noise_std``, the observation noise,
    together) is above ``tolerance``. False for a prediction without a residual (no outcome model)."""
    if "residual" not in info:
        return False
    spread = math.sqrt(float(np.sum(np.square(info.get("std", 0.0))))
                       + float(np.sum(np.square(info.get("noise_std", 0.0)))))
    return info["residual"] - SURE * spread > tolerance


def held_by_limits(info: dict, tolerance: float, mean_optimum) -> str | None:
    """``"box_kicks_miss"`` if a goal is out of the h box's reach (the third rule above), else None.

    Parameters
    ----------
    info : dict
        The forward model's answer for the goal (:meth:`~kickctl.learning.gp.GPForward.solve`'s info).
    tolerance : float
        The stage's success tolerance.
    mean_optimum : callable
        ``mean_optimum() -> info`` of the same solve with ``variance_weight`` 0; called only when the
        answer itself is held by the box and a sure miss.
    """
    if not (info.get("at_bound") and sure_miss(info, tolerance)):
        return None
    mean = mean_optimum()
    if mean.get("feasible") is False or sure_miss(mean, tolerance):
        return "box_kicks_miss"
    return None
