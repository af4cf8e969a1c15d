"""Small worlds with known truth for the learning core's tests.

``LinearWorld``: the stand task with an exactly affine map from h to the
crossing. Regressing h on the crossing by (weighted) least squares then
inverts it exactly: with xf = M h + c, the fitted h(xf) satisfies
M h(xf) + c = xf for every xf, so zero-beat hits any goal at the first
attempt once the memory spans the outcome space (the tricube kernel gives the
k-th neighbour almost no weight, so 6 demonstrations make 5 usable points: more
than the 3 terms of an affine fit, as leave-one-out needs).

``LinearWorld(fence=f)``: the same map, but the foot misses the ball when h
leaves the box ``|h_i| <= f``, so a goal that needs h outside it cannot be reached, and since misses are
not stored, zero-beat predicts the same h again (a limit cycle).
"""

from __future__ import annotations

import numpy as np

from kickctl.backends.contract import Backend, Demonstration, ParameterSpace, TrialOutcome
from kickctl.tasks import STAND, Component

M = np.array([[0.9, 0.3, -0.2], [0.1, 1.1, 0.4]])  # (y, z) from h (3 parameters)
C = np.array([0.0, 0.5])


class LinearWorld(Backend):
    name = "linear"

    def __init__(self, task=STAND, fence: float | None = None):
        super().__init__(task)
        self.fence = fence
        self._space = ParameterSpace(tuple(Component(f"h{i}", "1", -10.0, 10.0) for i in range(3)), (0.0, 0.0, 0.0))
        self.calls = 0

    @property
    def h_space(self):
        return self._space

    def _trial(self, x0, h, rng, record):
        self.calls += 1
        h = np.asarray(h, float)
        if self.fence is not None and np.max(np.abs(h)) > self.fence:
            return TrialOutcome(feasible=False, reason="missed")
        y, z = M @ h + C
        return TrialOutcome(feasible=True, launch_velocity=np.array([5.0, y, z]), crossing=np.array([y, z]),
                            contact=True, reached_plane=True, in_goal=self.task.goal.contains(y, z))

    def demonstrations(self):
        return [Demonstration((), tuple(h)) for h in ([0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2],
                                                             [0.2, 0.2, 0], [-0.1, 0.1, 0.2])]
