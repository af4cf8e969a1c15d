"""Reference flights for tests: gravity and quadratic drag integrated by scipy, independently
of the backends' own integrators (DOP853 in time, tolerances 1e-11, events for the plane and,
optionally, the ground)."""

from __future__ import annotations

import math

from scipy.integrate import solve_ivp

G = 9.81


def reference_flight(pos, vel, distance, k, ground_z=None):
    """``((y, z), t)`` where the ball's centre crosses ``x = distance``; ``None`` if its centre
    comes down to ``ground_z`` first (when given). ``k`` is the drag deceleration constant (1/m)."""
    def rhs(t, s):
        v = s[3:]
        sp = math.sqrt(v @ v)
        return [v[0], v[1], v[2], -k * sp * v[0], -k * sp * v[1], -G - k * sp * v[2]]

    def plane(t, s):
        return s[0] - distance
    plane.terminal = True

    def ground(t, s):
        return s[2] - ground_z
    ground.terminal = True
    ground.direction = -1
    sol = solve_ivp(rhs, (0.0, 20.0), [*pos, *vel], events=plane if ground_z is None else (plane, ground),
                    method="DOP853", rtol=1e-11, atol=1e-11)
    if len(sol.t_events[0]) == 0:
        return None
    return sol.y_events[0][0][1:3], sol.t_events[0][0]
