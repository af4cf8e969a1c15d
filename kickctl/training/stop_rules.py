"""When a stage is learned: its ``stop`` rule, asked before each fresh goal.

* ``prowess`` (the default, the paper's): ``prowess`` first-attempt successes
  in a row;
* ``predicted-error``: the stage's model predicts a success rate over the
  stage's probe conditions of at least the rule's ``confidence``
  (:func:`model_sure`), asked after ``min_goals`` goals and then every
  ``every`` goals; with ``calibrate``, the model's predictive spread first
  widened by its misses on its own last kicks (:mod:`kickctl.learning.calibration`).

Both are pure functions of what the episode has seen (the streak, the goals
drawn, the model's memory), so a replay re-derives the same decisions.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from kickctl.learning.calibration import calibration_scale, widened
from kickctl.learning.design import predicted_error, predicted_success
from kickctl.learning.stages import StagePlan, StageStack

__all__ = ["PROBE_SEED", "stage_learned", "model_sure", "probe_goals"]

#: seed of the probe conditions of ``stop: predicted-error`` (with the stage's index): the same probes in
#: every episode, and none drawn from the episode's generator
PROBE_SEED = 20260


def probe_goals(plan: StagePlan, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The stage's ``n`` probe goals, drawn from its conditions by a generator of their own
    (:data:`PROBE_SEED`, the stage's index)."""
    rng = np.random.default_rng([PROBE_SEED, plan.index])
    return [plan.draw_goal(rng) for _ in range(n)]


def stage_learned(plan: StagePlan, stack: StageStack, streak: int, info: dict, probes: dict,
                  scores: Sequence[float] = ()) -> bool:
    """Whether the stage is learned before its next fresh goal, by its ``stop`` rule.

    Parameters
    ----------
    plan : StagePlan
    stack : StageStack
        The episode's current model.
    streak : int
        First-attempt successes in a row so far (``prowess``).
    info : dict
        The stage's counts (its ``"goals"``); ``predicted-error`` keeps its checks in ``info["stop"]``.
    probes : dict
        The episode's probe goals per stage index, filled on a stage's first check (:func:`probe_goals`).
    scores : sequence of float
        The stage's kicks after its demonstrations, in order: each one's miss score
        (:func:`~kickctl.learning.calibration.miss_score`) against the model's prediction of it before
        it was stored (``predicted-error`` with ``calibrate``).
    """
    rule = plan.spec.stop
    if rule.kind == "prowess":
        return streak >= plan.spec.prowess
    goals = info["goals"]
    if goals < rule.min_goals or (goals - rule.min_goals) % rule.every:
        return False
    return model_sure(plan, stack, rule, info, probes, scores)


def model_sure(plan: StagePlan, stack: StageStack, rule, info: dict, probes: dict,
               scores: Sequence[float] = ()) -> bool:
    """``stop: predicted-error``: the model's predicted success rate over the stage's probe conditions
    is at least ``rule.confidence``.

    At each probe goal the model predicts the probability that the kick it
    would send lands within ``rule.at`` (the stage's tolerance by default):
    :func:`~kickctl.learning.design.predicted_success`, its predictive
    distribution of the outcome (latent uncertainty plus fitted noise). The
    mean over the probes is its predicted success rate over the stage's
    conditions, what the evaluation's success rate measures. The probes are
    ``rule.probes`` goals drawn from the stage's conditions by a generator
    of their own (:func:`probe_goals`), so they are the same in every episode
    and draw nothing from the episode's generator; the predictions are one
    batched solve of the current model, a pure function of the memory, so a
    replay re-derives the same decision. ``info["stop"]`` keeps the checks made
    and the last predicted rate.

    With ``rule.calibrate`` the predictive standard deviations are first
    multiplied by :func:`~kickctl.learning.calibration.calibration_scale` of
    the last ``rule.calibrate.kicks`` of ``scores`` (the model's misses on its
    own kicks, each predicted before it was stored); with fewer scores than
    that the model is not sure (and ``info["stop"]`` keeps no rate). ``info["stop"]``
    then keeps the scale and the number of scored kicks too.
    """
    cal = rule.calibrate
    if cal is not None and len(scores) < cal.kicks:
        scale = math.inf
    elif cal is not None:
        scale = calibration_scale(scores[-cal.kicks:], cal.level, plan.xf_idx.size)
    else:
        scale = 1.0
    stop = info.setdefault("stop", {"kind": rule.kind, "checks": 0})
    at = plan.spec.tolerance if rule.at == "tolerance" else float(rule.at)
    if math.isinf(scale):  # too few kicks to bound the model's misses: not sure, and no solve needed to say so
        stop.update(checks=stop["checks"] + 1, predicted_success=None, at=at, scale=None, scored=len(scores),
                    median_predicted_error=None)
        return False
    goals = probes.get(plan.index)
    if goals is None:
        goals = probes[plan.index] = probe_goals(plan, rule.probes)
    infos = stack.stage_predictions(plan.index, goals)
    rates = [predicted_success(widened(i, scale) if cal is not None else i, xf[plan.xf_idx], at) if i else 0.0
             for i, (_, xf) in zip(infos, goals)]
    rate = float(np.mean(rates))
    stop.update(checks=stop["checks"] + 1, predicted_success=rate, at=at,
                median_predicted_error=float(np.median([predicted_error(i) if i else math.inf for i in infos])))
    if cal is not None:
        stop.update(scale=scale, scored=len(scores))
    return rate >= rule.confidence
