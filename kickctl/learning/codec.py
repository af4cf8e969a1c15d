"""The normalised encoding of a task's contexts and trajectory parameters, in ``[-1, 1]``.

What a Gymnasium environment (:mod:`kickctl.gym`) observes and acts in, and what a deep-RL or
evolution-strategy peer's policy (:mod:`kickctl.learning.peer_policy`) maps; it knows the task and the
ranges of ``h``, nothing of a backend.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from kickctl.tasks import Task

__all__ = ["KickCodec"]


def _unit(low: np.ndarray, high: np.ndarray, values) -> np.ndarray:
    """``values`` mapped affinely from ``[low, high]`` to ``[-1, 1]`` (0 where low == high)."""
    span = high - low
    safe = np.where(span > 0, span, 1.0)
    return np.where(span > 0, 2.0 * (np.asarray(values, float) - low) / safe - 1.0, 0.0)


class KickCodec:
    """The normalised encoding of a task's contexts and a backend's trajectory parameters.

    A *context* is the initial conditions ``x0`` (the task's x0 components, in their units) and
    a goal point ``(y, z)`` (m) in the goal mouth, at least ``margin`` inside its edges. Its
    observation is each component mapped affinely from its range to ``[-1, 1]`` (``x0`` first,
    then ``y`` and ``z``); a component whose range is a single value maps to 0. An action is
    ``h`` mapped the same way from the ranges of the backend's
    :class:`~kickctl.backends.contract.ParameterSpace`.

    Parameters
    ----------
    task : Task
        The task, as the regimen changes it (:func:`kickctl.tasks.task_of`).
    h_space : ParameterSpace
        The backend's trajectory parameters.
    margin : float
        How far (m) inside the goal mouth's edges goal points lie (a regimen's evaluation
        ``margin``).
    """

    def __init__(self, task: Task, h_space, margin: float = 0.0):
        (ylo, yhi), (zlo, zhi) = task.goal.y_range, task.goal.z_range
        if not (math.isfinite(margin) and 0.0 <= margin and 2 * margin < min(yhi - ylo, zhi - zlo)):
            raise ValueError(f"margin must be a number of metres >= 0 that leaves part of the "
                             f"{task.goal.width:g} m x {task.goal.height:g} m goal mouth (got {margin})")
        self.task = task
        self.h_space = h_space
        self.margin = float(margin)
        self.context_names: tuple[str, ...] = task.x0_names + ("y", "z")
        self.context_low = np.array([c.low for c in task.x0] + [ylo + margin, zlo + margin], dtype=float)
        self.context_high = np.array([c.high for c in task.x0] + [yhi - margin, zhi - margin], dtype=float)
        self.n_x0 = len(task.x0)
        span = self.context_high - self.context_low
        self._mid = (self.context_low + self.context_high) / 2.0
        self._scale = np.divide(2.0, span, out=np.zeros_like(span), where=span > 0)  # 0: a range of one value

    # -- contexts ------------------------------------------------------------------------
    def draw(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A context drawn uniformly over the x0 ranges and the goal points: ``(x0, goal)``."""
        c = rng.uniform(self.context_low, self.context_high)
        return c[:self.n_x0], c[self.n_x0:]

    def check_context(self, context) -> tuple[np.ndarray, np.ndarray]:
        """``(x0, goal)`` from a context given as ``{"x0": ..., "goal": (y, z)}`` or a pair
        ``(x0, goal)`` (what :func:`kickctl.evaluation.evaluation_conditions` yields).

        Raises
        ------
        ValueError
            For a context of the wrong shape, not finite, or outside the x0 ranges or the
            goal points (the goal mouth less the margin).
        """
        if isinstance(context, Mapping):
            unknown = set(context) - {"x0", "goal"}
            if unknown or "goal" not in context:
                raise ValueError(f"a context is {{'x0': [...], 'goal': [y, z]}}; got keys {sorted(context)}")
            x0, goal = context.get("x0", ()), context["goal"]
        else:
            try:
                x0, goal = context
            except (TypeError, ValueError):
                raise ValueError(f"a context is {{'x0': [...], 'goal': [y, z]}} or a pair (x0, goal); "
                                 f"got {context!r}") from None
        x0 = np.asarray(x0, dtype=float).ravel()
        goal = np.asarray(goal, dtype=float).ravel()
        names = ", ".join(self.task.x0_names) or "none"
        if x0.shape != (self.n_x0,) or goal.shape != (2,):
            raise ValueError(f"a context of task {self.task.name!r} has x0 of {self.n_x0} numbers ({names}) and a "
                             f"goal point (y, z); got x0 {x0.tolist()} and goal {goal.tolist()}")
        values = np.concatenate([x0, goal])
        for v, name, lo, hi in zip(values, self.context_names, self.context_low, self.context_high):
            if not lo <= v <= hi:   # also NaN
                where = "the goal points" if name in ("y", "z") else "the x0 range"
                raise ValueError(f"context {name} = {v:g} lies outside {where} [{lo:g}, {hi:g}] of task "
                                 f"{self.task.name!r}")
        return x0, goal

    def observation(self, x0, goal) -> np.ndarray:
        """The normalised context: float32 in ``[-1, 1]``, x0 components then ``y``, ``z``."""
        u = (np.concatenate([np.asarray(x0, float), np.asarray(goal, float)]) - self._mid) * self._scale
        return np.clip(u, -1.0, 1.0).astype(np.float32)

    def context(self, observation) -> tuple[np.ndarray, np.ndarray]:
        """The context ``(x0, goal)`` an observation encodes (to float32 precision)."""
        u = np.asarray(observation, dtype=float)
        c = self.context_low + (u + 1.0) / 2.0 * (self.context_high - self.context_low)
        return c[..., :self.n_x0], c[..., self.n_x0:]

    # -- actions -----------------------------------------------------------------------------
    def h(self, action) -> np.ndarray:
        """The trajectory parameters an action asks for (float64).

        An action inside ``[-1, 1]`` gives an ``h`` inside the parameter space, its bounds at
        -1 and 1 exactly; one outside it, or not finite, gives an ``h`` outside it, which the
        backend reports as an infeasible kick (``out_of_range``), scored as a miss.
        """
        a = np.asarray(action, dtype=float).ravel()
        low, high = self.h_space.low, self.h_space.high
        t = (a + 1.0) / 2.0
        h = (1.0 - t) * low + t * high      # exactly low at -1 and high at 1
        return np.where(np.abs(a) <= 1.0, np.clip(h, low, high), h)

    def action(self, h) -> np.ndarray:
        """The action that asks for ``h`` (float32)."""
        return _unit(self.h_space.low, self.h_space.high, np.asarray(h, float).ravel()).astype(np.float32)
