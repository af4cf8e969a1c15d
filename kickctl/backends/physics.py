"""The physics every backend shares: gravity, air drag and the free flight of a ball.

Constants and drag
------------------
:data:`GRAVITY` (m/s^2) and :data:`AIR_DENSITY` (kg/m^3). Air drag on a ball of
radius ``r`` and drag coefficient ``Cd`` is ``F = -c |v| v`` with the force
coefficient ``c = rho Cd pi r^2 / 2`` in kg/m (:func:`drag_kg_per_m`); the
deceleration it causes on a ball of mass ``m`` is ``k |v| v`` with ``k = c / m``
in 1/m (:func:`drag_per_m`).

Free flight
-----------
A ball in the air obeys ``a = -g e_z - k |v| v`` (no spin, no wind). Two
integrators of that one ODE serve backends with different needs:

* :func:`fly_in_x` takes the horizontal distance ``x`` as the independent
  variable. Drag acts along the velocity and nothing else pushes sideways, so
  the lateral slope ``vy / vx`` is constant and the lateral crossing is exact;
  the rest is a 3-state ODE in the slope ``q = vz / vx`` and ``w = 1 / vx^2``::

      dz/dx = q,   dq/dx = -g w,   dw/dx = 2 k w sqrt(1 + p^2 + q^2),   dt/dx = sqrt(w)

  integrated with a fixed number of classical RK4 steps from the start to the
  plane, so the crossing is the last node (no interpolation). Cheap (about 12 us
  for 8 steps), it stops at the plane or where the centre comes down to the
  ground (linear interpolation inside the step). The analytic backend's flight.
* :func:`fly_in_time` takes time as the independent variable: fixed-step RK4
  in the full 3-D state, with the plane crossing or the ground contact located
  inside the step on the cubic Hermite interpolant of position and velocity
  (bisection). It hands over the state at the event, so a caller can bounce
  the ball and fly on. The PyBullet backend's fast flight.

Over the launch states the backends produce the two agree on the crossing to
better than 0.1 mm (typically a few nanometres; tested, and each against
``scipy.integrate.solve_ivp``).

Rolling
-------
:func:`rolled_speed_squared`: a ball rolling along the ground under a constant
deceleration ``a`` and a quadratic drag ``k v^2`` (``v dv/ds = -a - k v^2``)
has ``v^2(s) = (v0^2 + a/k) e^{-2ks} - a/k`` after a distance ``s``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["cross3", "GRAVITY", "AIR_DENSITY", "drag_kg_per_m", "drag_per_m", "FlightInX", "fly_in_x",
           "fly_in_time", "rolled_speed_squared"]

#: gravitational acceleration (m/s^2)
GRAVITY = 9.81
#: density of air (kg/m^3)
AIR_DENSITY = 1.2


def drag_kg_per_m(radius: float, drag_coefficient: float, air_density: float = AIR_DENSITY) -> float:
    """Force coefficient ``c`` (kg/m) of quadratic air drag ``F = -c |v| v`` on a ball.

    Parameters
    ----------
    radius : float
        Ball radius (m); the reference area is the cross-section ``pi r^2``.
    drag_coefficient : float
        ``Cd`` (dimensionless).
    air_density : float
        ``rho`` (kg/m^3).
    """
    return 0.5 * air_density * drag_coefficient * math.pi * radius ** 2


def drag_per_m(radius: float, mass: float, drag_coefficient: float,
               air_density: float = AIR_DENSITY) -> float:
    """Drag deceleration constant ``k = c / m`` (1/m): the drag deceleration is ``k |v| v``.

    ``c`` is :func:`drag_kg_per_m`; ``mass`` is the ball's (kg).
    """
    return drag_kg_per_m(radius, drag_coefficient, air_density) / mass


class FlightInX(NamedTuple):
    """Where a flight integrated by :func:`fly_in_x` ends: at the plane or on the ground.

    ``x``, ``y``, ``z`` and ``t`` are the ball centre's position (m) and the time
    since the start (s) at the plane, or, when ``landed``, where the centre came
    down to ``ground_z``; ``y_plane`` is where the (straight) lateral path meets
    the plane either way. ``speed`` is the horizontal speed there (m/s) and
    ``slope`` the constant lateral slope ``vy / vx``.
    """

    x: float
    y: float
    z: float
    t: float
    landed: bool
    y_plane: float
    speed: float
    slope: float


def fly_in_x(position, velocity, plane_x: float, drag: float, ground_z: float, *, steps: int,
             samples: list | None = None) -> FlightInX | None:
    """Free flight from ``position`` with ``velocity`` to the plane ``x = plane_x``, integrated in x.

    Parameters
    ----------
    position, velocity : sequence of 3 floats
        The ball centre's position (m) and velocity (m/s) at the start.
    plane_x : float
        The plane's ``x`` (m).
    drag : float
        Drag deceleration constant ``k`` (1/m), see :func:`drag_per_m`; 0 for none.
    ground_z : float
        Height (m) at which the centre meets the ground (the ball's radius).
    steps : int
        RK4 steps from the start to the plane.
    samples : list or None
        If a list, ``(t, x, y, z)`` tuples of the start and of every node
        reached in the air are appended to it.

    Returns
    -------
    FlightInX or None
        ``None`` if the ball does not move toward the plane (``vx <= 0``) or
        starts at or beyond it.
    """
    x0, y0, z0 = position
    vx, vy, vz = velocity
    if not vx > 0.0 or x0 >= plane_x:
        return None
    p = vy / vx
    c = 1.0 + p * p
    k2 = 2.0 * drag
    length = plane_x - x0
    hx = length / steps
    z, q, w, t = z0, vz / vx, 1.0 / (vx * vx), 0.0
    if samples is not None:
        samples.append((0.0, x0, y0, z0))
    sqrt = math.sqrt
    h2 = 0.5 * hx
    h6 = hx / 6.0
    gh2 = GRAVITY * h2
    y = y0 + p * length
    for i in range(steps):
        # classical RK4 on (z, q, w, t) in x, written out for speed:
        # z' = q, q' = -g w, w' = 2 k w sqrt(1 + p^2 + q^2), t' = sqrt(w)
        q1, w1 = q, w
        dw1 = k2 * w1 * sqrt(c + q1 * q1)
        q2, w2 = q - gh2 * w1, w + h2 * dw1
        dw2 = k2 * w2 * sqrt(c + q2 * q2)
        q3, w3 = q - gh2 * w2, w + h2 * dw2
        dw3 = k2 * w3 * sqrt(c + q3 * q3)
        q4, w4 = q - GRAVITY * hx * w3, w + hx * dw3
        dw4 = k2 * w4 * sqrt(c + q4 * q4)
        zn = z + h6 * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
        qn = q - GRAVITY * h6 * (w1 + 2.0 * w2 + 2.0 * w3 + w4)
        wn = w + h6 * (dw1 + 2.0 * dw2 + 2.0 * dw3 + dw4)
        tn = t + h6 * (sqrt(w1) + 2.0 * sqrt(w2) + 2.0 * sqrt(w3) + sqrt(w4))
        if zn < ground_z:
            # lands inside this step: linear interpolation is enough for a
            # landing point (what follows it is the caller's model)
            f = (z - ground_z) / (z - zn) if z > zn else 0.0
            xl = x0 + (i + f) * hx
            wl = w + f * (wn - w)
            return FlightInX(xl, y0 + p * (xl - x0), ground_z, t + f * (tn - t), True, y,
                             sqrt(c / wl), p)
        z, q, w, t = zn, qn, wn, tn
        if samples is not None:
            samples.append((t, x0 + (i + 1) * hx, y0 + p * (i + 1) * hx, z))
    return FlightInX(plane_x, y, z, t, False, y, sqrt(c / w), p)


def fly_in_time(pos, vel, plane_x: float, drag: float, ground_z: float, *, dt: float = 0.005,
                t_max: float = 4.0) -> dict:
    """Free flight integrated in time until the ball reaches the plane or the ground.

    Parameters
    ----------
    pos, vel : array_like (3,)
        Ball centre position (m) and velocity (m/s) at the start.
    plane_x : float
        The plane ``x = plane_x``.
    drag : float
        Drag deceleration constant ``k`` (1/m), see :func:`drag_per_m`.
    ground_z : float
        Height (m) at which the centre meets the ground (the ball's radius).
    dt : float
        RK4 step (s). Drag is smooth: 5 ms agrees with 0.2 ms to well below a
        millimetre (tested).
    t_max : float
        Give up after this flight time (s).

    Returns
    -------
    dict
        ``event``: "plane" (the centre reached the plane while airborne), "ground"
        (the centre came down to ``ground_z`` first), "timeout" or "away" (moving
        away from the plane); ``t`` the flight time, ``pos``, ``vel`` at the event;
        ``samples`` (t, x, y, z) arrays at ``dt``, ending with the event.
    """
    k = drag
    r = ground_z
    x, y, z = (float(v) for v in pos)
    vx, vy, vz = (float(v) for v in vel)
    t = 0.0
    ts, xs, ys, zs = [t], [x], [y], [z]
    h = dt
    sqrt = math.sqrt
    event = "timeout"
    while t < t_max:
        if vx <= 0.0 and x < plane_x:
            event = "away"
            break
        # the acceleration -k |v| v - g e_z at RK4's four stages, written out: a function call and a
        # tuple per stage cost a third of the flight's time
        s = k * sqrt(vx * vx + vy * vy + vz * vz)
        a1x, a1y, a1z = -s * vx, -s * vy, -GRAVITY - s * vz
        ux, uy, uz = vx + 0.5 * h * a1x, vy + 0.5 * h * a1y, vz + 0.5 * h * a1z
        s = k * sqrt(ux * ux + uy * uy + uz * uz)
        a2x, a2y, a2z = -s * ux, -s * uy, -GRAVITY - s * uz
        ux, uy, uz = vx + 0.5 * h * a2x, vy + 0.5 * h * a2y, vz + 0.5 * h * a2z
        s = k * sqrt(ux * ux + uy * uy + uz * uz)
        a3x, a3y, a3z = -s * ux, -s * uy, -GRAVITY - s * uz
        ux, uy, uz = vx + h * a3x, vy + h * a3y, vz + h * a3z
        s = k * sqrt(ux * ux + uy * uy + uz * uz)
        a4x, a4y, a4z = -s * ux, -s * uy, -GRAVITY - s * uz
        nx = x + h * (vx + h * (a1x + a2x + a3x) / 6.0)
        ny = y + h * (vy + h * (a1y + a2y + a3y) / 6.0)
        nz = z + h * (vz + h * (a1z + a2z + a3z) / 6.0)
        nvx = vx + h * (a1x + 2 * a2x + 2 * a3x + a4x) / 6.0
        nvy = vy + h * (a1y + 2 * a2y + 2 * a3y + a4y) / 6.0
        nvz = vz + h * (a1z + 2 * a2z + 2 * a3z + a4z) / 6.0
        hit_plane = nx >= plane_x
        hit_ground = nz <= r and nvz < 0.0
        if hit_plane or hit_ground:
            # locate the event inside the step on the cubic Hermite of (x, v)
            def herm(s, p0, v0, p1, v1):
                s2, s3 = s * s, s * s * s
                return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * v0
                        + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * h * v1)

            def frac(p0, v0, p1, v1, target):
                lo, hi = 0.0, 1.0
                rising = p1 > p0
                for _ in range(50):
                    mid = 0.5 * (lo + hi)
                    if (herm(mid, p0, v0, p1, v1) >= target) == rising:
                        hi = mid
                    else:
                        lo = mid
                return hi

            s_plane = frac(x, vx, nx, nvx, plane_x) if hit_plane else 2.0
            s_ground = frac(z, vz, nz, nvz, r) if hit_ground else 2.0
            s = min(s_plane, s_ground)
            event = "plane" if s_plane <= s_ground else "ground"
            ex, ey, ez = (herm(s, x, vx, nx, nvx), herm(s, y, vy, ny, nvy), herm(s, z, vz, nz, nvz))
            # velocity at the event: linear in the step is plenty for a bounce hand-off
            evx, evy, evz = (vx + s * (nvx - vx), vy + s * (nvy - vy), vz + s * (nvz - vz))
            t += s * h
            if event == "plane":
                ex = plane_x
            ts.append(t); xs.append(ex); ys.append(ey); zs.append(ez)
            return {"event": event, "t": t, "pos": np.array([ex, ey, ez]),
                    "vel": np.array([evx, evy, evz]),
                    "samples": (np.array(ts), np.array(xs), np.array(ys), np.array(zs))}
        x, y, z, vx, vy, vz = nx, ny, nz, nvx, nvy, nvz
        t += h
        ts.append(t); xs.append(x); ys.append(y); zs.append(z)
    return {"event": event, "t": t, "pos": np.array([x, y, z]), "vel": np.array([vx, vy, vz]),
            "samples": (np.array(ts), np.array(xs), np.array(ys), np.array(zs))}


def rolled_speed_squared(v0: float, distance: float, deceleration: float, drag: float) -> float:
    """Squared speed (m^2/s^2) of a rolling ball after ``distance`` (m) from speed ``v0`` (m/s).

    The ball slows under a constant ``deceleration`` ``a`` (m/s^2) and a drag
    deceleration ``drag * v^2`` (``drag`` in 1/m, 0 for none). A result <= 0
    means the ball stopped before it got that far.
    """
    if drag > 0.0:
        return (v0 * v0 + deceleration / drag) * math.exp(-2.0 * drag * distance) - deceleration / drag
    return v0 * v0 - 2.0 * deceleration * distance


def cross3(a, b) -> np.ndarray:
    """The cross product of two 3-vectors: numpy.cross's operations for them (each component one
    difference of two products, in its order, so the same numbers) without its axis handling, which
    took about 30 us a call, a tenth of a PyBullet strike."""
    a0, a1, a2 = (float(v) for v in a)
    b0, b1, b2 = (float(v) for v in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
