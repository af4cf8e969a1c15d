"""The analytic backend's flight: a launched ball flown to the goal plane, rolling on if it lands first.

The free flight is :func:`kickctl.backends.physics.fly_in_x` (gravity and quadratic drag, RK4 with
the horizontal distance as the independent variable); a ball that comes down before the plane keeps
part of its horizontal speed and rolls on in closed form (see :mod:`kickctl.backends.analytic`,
"Flight" and "Bounce").
"""

from __future__ import annotations

import math

from kickctl.backends.physics import fly_in_x, rolled_speed_squared

__all__ = ["FLIGHT_STEPS", "fly_to_plane"]

#: RK4 steps of the flight, from the contact point to the goal plane
FLIGHT_STEPS = 8


def fly_to_plane(position, velocity, distance: float, k: float, radius: float, *,
                 rolling_deceleration: float = 0.35, landing_retention: float = 0.7,
                 steps: int = FLIGHT_STEPS, samples: list | None = None):
    """Fly a ball from ``position`` with ``velocity`` to the plane ``x = distance``.

    The free flight is :func:`kickctl.backends.physics.fly_in_x`; a ball that
    lands first rolls on (see :mod:`kickctl.backends.analytic`, "Bounce").

    Parameters
    ----------
    position, velocity : sequence of 3 floats
        The ball centre's position (m) and velocity (m/s) at launch.
    distance : float
        The goal plane's ``x`` (m).
    k : float
        Drag deceleration constant (1/m), see :func:`kickctl.backends.physics.drag_per_m`;
        0 for none.
    radius : float
        Ball radius (m): the centre lands at ``z = radius``.
    rolling_deceleration, landing_retention : float
        The roll after a landing (see :mod:`kickctl.backends.analytic`, "Bounce").
    steps : int
        RK4 steps over the flight.
    samples : list or None
        If a list, ``(t, x, y, z)`` tuples of the flight are appended to it
        (the integration nodes, then the roll).

    Returns
    -------
    (y, z, t, landed) or None
        Crossing point (m), time of the crossing after launch (s), and whether
        the ball landed before the plane; ``None`` if it never gets there.
    """
    fl = fly_in_x(position, velocity, distance, k, radius, steps=steps, samples=samples)
    if fl is None:
        return None
    if not fl.landed:
        return fl.y, fl.z, fl.t, False
    # roll from the landing point to the plane under rolling deceleration and drag
    x0, y0 = position[0], position[1]
    p = fl.slope
    xl, tl = fl.x, fl.t
    v0 = landing_retention * fl.speed
    s_total = (distance - xl) * math.sqrt(1.0 + p * p)
    a = rolling_deceleration
    if samples is not None:
        samples.append((tl, xl, fl.y, radius))
    v2 = rolled_speed_squared(v0, s_total, a, k)
    if v2 <= 0.0:
        return None
    # time to roll there: t = integral ds / v, with the simple-quadrature mean
    # of 1/v at a few points (exact enough: only reported, never judged)
    n = 16
    inv = 0.0
    for j in range(n):
        s = (j + 0.5) / n * s_total
        vs2 = rolled_speed_squared(v0, s, a, k)
        inv += 1.0 / math.sqrt(max(vs2, 1e-12))
        if samples is not None and j % 4 == 3 and j < n - 1:
            ts = tl + inv * s_total / n
            xs = xl + (j + 1) / n * s_total / math.sqrt(1.0 + p * p)
            samples.append((ts, xs, y0 + p * (xs - x0), radius))
    t_cross = tl + inv * s_total / n
    if samples is not None:
        samples.append((t_cross, distance, fl.y_plane, radius))
    return fl.y_plane, radius, t_cross, True
