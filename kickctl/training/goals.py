"""How an episode draws a stage's fresh goals (``StageSpec.goal_sampling``).

A goal is a whole condition, ``(x0, xf)``, drawn from the stage's conditions
with the episode's generator:

* ``uniform`` (the paper): one draw;
* ``spread``: of ``goal_candidates`` draws, the one farthest (normalised) from
  every stored experience of the stage, so that prowess is shown where the
  memory is thinnest;
* ``informative``: of ``goal_candidates`` draws, the one where the stage's
  learner predicts the largest error of its own estimate, among those it
  predicts it can reach (:func:`kickctl.learning.design.most_informative`).

Each sampler draws all its candidates first, so the generator advances by the
same draws whichever candidate is picked.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from kickctl.learning.design import most_informative, predicted_error
from kickctl.learning.stages import StagePlan, StageStack

__all__ = ["GOAL_SAMPLERS", "draw_goal", "uniform_goal", "spread_goal", "informative_goal"]

Goal = tuple[np.ndarray, np.ndarray]


def uniform_goal(plan: StagePlan, stack: StageStack, rng: np.random.Generator) -> Goal:
    """``goal_sampling: uniform``: one draw from the stage's conditions."""
    return plan.draw_goal(rng)


def spread_goal(plan: StagePlan, stack: StageStack, rng: np.random.Generator) -> Goal:
    """``goal_sampling: spread``: the candidate farthest from the stage's nearest stored experience."""
    mem = stack.memories[plan.index]
    candidates = [plan.draw_goal(rng) for _ in range(plan.spec.goal_candidates)]
    if len(mem) == 0:  # a stage on a prior, before its first feasible trial: every one is as far
        return candidates[0]
    gaps = [mem.nearest(plan.input_of(x0, xf), 1)[0][0] for x0, xf in candidates]
    return candidates[int(np.argmax(gaps))]


def informative_goal(plan: StagePlan, stack: StageStack, rng: np.random.Generator) -> Goal:
    """``goal_sampling: informative``: the candidate where the stage's learner expects to be most wrong.

    A forward model is scored by its uncertainty about the outcome of the kick
    it would send, among the goals it predicts it can reach within the
    tolerance (a predicted miss is not information); any other learner by its
    predicted error (:func:`~kickctl.learning.design.predicted_error`), among
    the goals whose kick stays inside the parameter box.
    """
    candidates = [plan.draw_goal(rng) for _ in range(plan.spec.goal_candidates)]
    if stack.predicts_outcomes(plan.index):
        infos = stack.stage_predictions(plan.index, candidates)
        errors = [float(np.linalg.norm(i["std"])) if i else math.inf for i in infos]
        inside = [bool(i) and i["residual"] < plan.spec.tolerance for i in infos]
        return candidates[most_informative(errors, inside)]
    low, high = stack.h_space.low, stack.h_space.high
    errors, inside = [], []
    for x0, xf in candidates:
        out, info = stack.stage_output(plan.index, x0, xf)
        h = stack.trajectory(plan.index, x0, xf, out)[0]
        errors.append(predicted_error(info))
        inside.append(bool(np.all((h >= low) & (h <= high))))
    return candidates[most_informative(errors, inside)]


#: ``goal_sampling`` -> its sampler
GOAL_SAMPLERS: dict[str, Callable[[StagePlan, StageStack, np.random.Generator], Goal]] = {
    "uniform": uniform_goal, "spread": spread_goal, "informative": informative_goal}


def draw_goal(plan: StagePlan, stack: StageStack, rng: np.random.Generator) -> Goal:
    """A fresh goal ``(x0, xf)`` for the stage, by its ``goal_sampling``.

    Parameters
    ----------
    plan : StagePlan
        The stage (its conditions and its ``goal_sampling``, ``goal_candidates``, ``tolerance``).
    stack : StageStack
        The episode's current model (the stage's memory and learner).
    rng : numpy.random.Generator
        The episode's generator, which every candidate is drawn from.
    """
    return GOAL_SAMPLERS[plan.spec.goal_sampling](plan, stack, rng)
