"""The ball off the foot: closed-form roll-in and cheap free-flight integration.

Two pieces of the ball's motion need not be stepped at the contact phase's
rate:

* the roll-in of the rolling task, a ball rolling without slipping under
  constant rolling resistance ``a0`` and quadratic air drag, has a closed form
  (:func:`roll_state`); it is matched to PyBullet's rolling friction, which
  gives ``a0 = mu_r * g / (r * (1 + xi))`` for a ball of inertia ``xi m r^2``
  whose rolling friction is ``mu_r`` on a ground of lateral friction 1;
* the free flight after the ball leaves the foot, gravity plus quadratic air
  drag, is integrated in time (:func:`kickctl.backends.physics.fly_in_time`)
  until the ball's centre reaches the goal plane or the ball comes down to the
  ground, where it bounces (:func:`fly_bounce_roll`).

Spin is carried unchanged through the flight (no Magnus force is modelled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kickctl.backends.physics import GRAVITY, cross3, drag_kg_per_m, fly_in_time, rolled_speed_squared

__all__ = ["Ball", "roll_state", "roll_start", "fly_bounce_roll"]


@dataclass(frozen=True)
class Ball:
    """Physical properties of a ball, and the contact settings that realise them in PyBullet."""

    name: str
    radius: float                 # m
    mass: float                   # kg
    inertia_ratio: float          # xi in I = xi m r^2 (2/3: thin shell)
    drag_coefficient: float       # Cd, on the cross-section pi r^2
    rolling_friction: float       # PyBullet rollingFriction of the ball (ground lateral friction 1)
    restitution: float            # PyBullet restitution of the ball
    lateral_friction: float       # PyBullet lateralFriction of the ball

    @property
    def inertia(self) -> float:
        return self.inertia_ratio * self.mass * self.radius ** 2

    @property
    def drag_kg_per_m(self) -> float:
        """c (kg/m) in F_drag = -c |v| v (:func:`kickctl.backends.physics.drag_kg_per_m`)."""
        return drag_kg_per_m(self.radius, self.drag_coefficient)

    @property
    def drag_per_m(self) -> float:
        """k = c / m (1/m): the drag deceleration of the ball in flight is k |v| v."""
        return self.drag_kg_per_m / self.mass

    @property
    def rolling_deceleration(self) -> float:
        """a0 (m/s^2): constant deceleration of a rolling ball from rolling resistance."""
        return self.rolling_friction * GRAVITY / (self.radius * (1.0 + self.inertia_ratio))

    @property
    def rolling_drag(self) -> float:
        """k (1/m): drag deceleration of a rolling ball is k v^2."""
        return self.drag_kg_per_m / (self.mass * (1.0 + self.inertia_ratio))


def _speed_after_time(ball: Ball, v0: float, t: float) -> float:
    a0, k = ball.rolling_deceleration, ball.rolling_drag
    if k == 0.0:
        return max(v0 - a0 * t, 0.0)
    if a0 == 0.0:
        return v0 / (1.0 + k * v0 * t)
    s = math.sqrt(k / a0)
    w = math.sqrt(a0 * k)
    phi = math.atan(v0 * s) - w * t
    return max(math.tan(phi) / s, 0.0) if phi > 0 else 0.0


def _distance_to_speed(ball: Ball, v0: float, v: float) -> float:
    """Distance rolled while slowing from v0 to v (from v dv/dx = -a0 - k v^2)."""
    a0, k = ball.rolling_deceleration, ball.rolling_drag
    if k == 0.0:
        return (v0 * v0 - v * v) / (2.0 * a0)
    return math.log((v0 * v0 + a0 / k) / (v * v + a0 / k)) / (2.0 * k)


def roll_start(ball: Ball, arrival_speed: float, roll_time: float) -> tuple[float, float]:
    """Initial speed and distance for a ball that arrives with ``arrival_speed`` after ``roll_time``.

    Returns
    -------
    v0 : float
        Speed (m/s) at the start of the roll.
    distance : float
        Distance (m) from the start to the arrival point.
    """
    a0, k = ball.rolling_deceleration, ball.rolling_drag
    if k == 0.0:
        v0 = arrival_speed + a0 * roll_time
    elif a0 == 0.0:
        v0 = arrival_speed / (1.0 - k * arrival_speed * roll_time)
    else:
        s = math.sqrt(k / a0)
        v0 = math.tan(math.atan(arrival_speed * s) + math.sqrt(a0 * k) * roll_time) / s
    return v0, _distance_to_speed(ball, v0, arrival_speed)


def roll_state(ball: Ball, direction: np.ndarray, arrival_speed: float, roll_time: float,
               t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State of the rolled-in ball at time ``t`` (0 = start of the roll).

    The ball starts ``roll_start(...)[1]`` metres before the kick spot (the
    origin) and rolls along the unit ground vector ``direction``, arriving at the
    origin at ``t = roll_time`` with speed ``arrival_speed``.

    Returns
    -------
    position, velocity, angular_velocity : ndarray (3,)
    """
    d = np.array([direction[0], direction[1], 0.0])
    v0, dist = roll_start(ball, arrival_speed, roll_time)
    v = _speed_after_time(ball, v0, t)
    travelled = _distance_to_speed(ball, v0, v) if v > 0 else _distance_to_speed(ball, v0, 0.0)
    pos = d * (travelled - dist)
    pos[2] = ball.radius
    vel = d * v
    # rolling without slipping: the contact point is at rest,
    # v + omega x (0, 0, -r) = 0  ->  omega = (-v_y, v_x, 0) / r
    omega = np.array([-vel[1], vel[0], 0.0]) / ball.radius
    return pos, vel, omega


def _roll_to_plane(ball: Ball, pos, vel, plane_x: float) -> dict:
    """Closed-form roll along the ground from ``pos`` with ground velocity ``vel``."""
    v = float(math.hypot(vel[0], vel[1]))
    if v <= 1e-9 or vel[0] <= 0.0:
        return {"event": "stopped", "t": 0.0, "pos": np.array(pos, float)}
    d = np.array([vel[0] / v, vel[1] / v])
    dist = (plane_x - pos[0]) / d[0]
    stop = _distance_to_speed(ball, v, 0.0)
    if dist > stop:
        return {"event": "stopped", "t": math.nan, "pos": np.array(pos, float)}
    a0, k = ball.rolling_deceleration, ball.rolling_drag
    vp = math.sqrt(max(rolled_speed_squared(v, dist, a0, k), 0.0))
    if k > 0.0 and a0 > 0.0:
        s = math.sqrt(k / a0)
        t = (math.atan(v * s) - math.atan(vp * s)) / math.sqrt(a0 * k)
    else:
        t = 2.0 * dist / (v + vp)
    return {"event": "rolled", "t": t, "pos": np.array([plane_x, pos[1] + dist * d[1], ball.radius])}


def fly_bounce_roll(ball: Ball, pos, vel, omega, plane_x: float, *, restitution: float,
                    friction: float, max_bounces: int = 12, t_max: float = 6.0) -> dict:
    """Free flight, impulsive bounces on the ground and a closed-form roll, up to the plane.

    Each bounce is a rigid impact on the immovable ground (Newton restitution
    ``restitution`` on the normal velocity, Coulomb ``friction``, the ball's spin
    included); once a bounce leaves less than 0.5 m/s of vertical speed the ball
    rolls (the no-slip velocity of a bounce with zero restitution) under rolling
    resistance and drag.

    Returns
    -------
    dict
        ``event`` ("plane": crossed in the air, "bounced": in the air after a bounce,
        "rolled": rolling, "stopped", "away", "timeout"), ``t`` (time from the
        start to the crossing), ``pos`` (crossing position), ``bounces``, ``samples``.
    """
    from kickctl.backends.pybullet.impact import impact_impulse

    r, m, inertia = ball.radius, ball.mass, ball.inertia
    n = np.array([0.0, 0.0, 1.0])
    eye = np.eye(3)
    k_ball = eye / m + (r * r / inertia) * (eye - np.outer(n, n))
    p_ = np.array(pos, float)
    v_ = np.array(vel, float)
    w_ = np.array(omega, float)
    t_total = 0.0
    samples = []
    for bounce in range(max_bounces + 1):
        fl = fly_in_time(p_, v_, plane_x, ball.drag_per_m, r, t_max=t_max - t_total)
        ts, xs, ys, zs = fl["samples"]
        samples.append((t_total + ts, xs, ys, zs))
        t_total += fl["t"]
        if fl["event"] != "ground":
            ev = fl["event"]
            if ev == "plane" and bounce > 0:
                ev = "bounced"
            return {"event": ev, "t": t_total, "pos": fl["pos"], "vel": fl["vel"],
                    "bounces": bounce, "samples": _cat(samples)}
        p_, v_ = fl["pos"], fl["vel"]
        u = v_ + cross3(w_, -r * n)
        imp = impact_impulse(u, n, k_ball, restitution, friction)
        v_new = v_ + imp / m
        w_new = w_ + cross3(-r * n, imp) / inertia
        if v_new[2] < 0.5:
            imp = impact_impulse(u, n, k_ball, 0.0, friction)
            v_roll = v_ + imp / m
            v_roll[2] = 0.0
            rl = _roll_to_plane(ball, p_, v_roll, plane_x)
            if rl["event"] == "rolled":
                t_total += rl["t"]
                samples.append((np.array([t_total]), np.array([plane_x]),
                                np.array([rl["pos"][1]]), np.array([r])))
            return {"event": rl["event"], "t": t_total, "pos": rl["pos"], "vel": v_roll,
                    "bounces": bounce + 1, "samples": _cat(samples)}
        p_ = p_.copy()
        p_[2] = r
        v_, w_ = v_new, w_new
    return {"event": "timeout", "t": t_total, "pos": p_, "vel": v_, "bounces": max_bounces,
            "samples": _cat(samples)}


def _cat(samples):
    return tuple(np.concatenate([s[i] for s in samples]) for i in range(4))
