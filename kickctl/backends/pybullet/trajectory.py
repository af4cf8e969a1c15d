"""The kick: from a few task-space numbers to a smooth, timed joint trajectory.

A kick is planned at its *impact*: at time ``t_impact`` the centre of the foot's
cylinder is at ``F = B - (R + r) n``, where ``B`` is the aimed-at ball centre,
``R + r`` the sum of foot and ball radii and ``n = (cos(loft) e_yaw, sin(loft))``
the wanted contact normal (``e_yaw`` the horizontal direction of the swing);
the foot then moves horizontally along ``e_yaw`` at ``speed``.

* Joint 1 is held at ``-yaw`` (its axis points down), joints 3, 5, 7 at 0.
* Hip and knee (joints 2, 4) put the foot at ``F`` with the ankle (joint 6) at
  0: a closed-form two-link solution, knee bent forward.
* The joint velocities at impact are the minimum-norm solution, weighted by the
  squares of the joints' velocity limits, of ``e_yaw . J qdot = speed`` (hip,
  knee and ankle share the work): the foot meets the ball travelling along
  ``e_yaw`` at ``speed`` and, as the leg extends, a little downward (about a
  quarter of ``speed``).
* Each joint follows a minimum-jerk stroke centred on the impact, of duration
  ``duration``, whose peak velocity (reached at the impact, the stroke's
  midpoint) is that impact velocity: ``q(t) = q_imp + qdot_imp T / 1.875 *
  (s(tau) - 1/2)``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = (t -
  t_impact) / T + 1/2``. Before the stroke the joints rest at its start, after
  it at its end. Velocity and acceleration are continuous and zero at both ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kickctl.backends.pybullet.robot import FOOT_OFFSET, FOOT_RADIUS, HIP_HEIGHT, N_JOINTS

__all__ = ["KickPlan", "plan_kick", "THIGH", "SHIN"]

THIGH = 0.42                       # hip (joint 2) to knee (joint 4), m
SHIN = 0.40 + 0.081 + FOOT_OFFSET  # knee to foot centre with the ankle straight, m
_MJ_PEAK = 1.875                   # peak of ds/dtau for the minimum-jerk s(tau)


@dataclass(frozen=True)
class KickPlan:
    """A planned kick: impact configuration, impact velocity and timing."""

    q_impact: np.ndarray    # (7,) rad
    qd_impact: np.ndarray   # (7,) rad/s
    t_impact: float         # s from trial start
    duration: float         # s, the stroke
    foot_target: np.ndarray  # (3,) planned foot centre at impact

    @property
    def t_start(self) -> float:
        return self.t_impact - 0.5 * self.duration

    @property
    def t_end(self) -> float:
        return self.t_impact + 0.5 * self.duration

    def _tau(self, t):
        return np.clip((np.asarray(t, float) - self.t_impact) / self.duration + 0.5, 0.0, 1.0)

    def q(self, t) -> np.ndarray:
        """Commanded joint angles at time(s) ``t``: shape (7,) or (n, 7)."""
        tau = self._tau(t)
        s = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        amp = self.qd_impact * self.duration / _MJ_PEAK
        return self.q_impact + np.multiply.outer(s - 0.5, amp)

    def qd(self, t) -> np.ndarray:
        """Commanded joint velocities at time(s) ``t``."""
        tau = self._tau(t)
        ds = 30.0 * tau ** 2 * (1.0 - tau) ** 2
        inside = (np.asarray(t, float) > self.t_start) & (np.asarray(t, float) < self.t_end)
        return np.multiply.outer(np.where(inside, ds, 0.0), self.qd_impact / _MJ_PEAK)

    def qdd(self, t) -> np.ndarray:
        """Commanded joint accelerations at time(s) ``t``."""
        tau = self._tau(t)
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
        inside = (np.asarray(t, float) > self.t_start) & (np.asarray(t, float) < self.t_end)
        return np.multiply.outer(np.where(inside, dds, 0.0),
                                 self.qd_impact / (_MJ_PEAK * self.duration))


def _two_link(u: float, depth: float) -> tuple[float, float] | None:
    """Hip and knee angles putting the foot at (u ahead of, depth below) the hip."""
    d2 = u * u + depth * depth
    c4 = (d2 - THIGH ** 2 - SHIN ** 2) / (2.0 * THIGH * SHIN)
    if not -1.0 < c4 < 0.995:          # out of reach, or too straight to swing well
        return None
    q4 = math.acos(c4)                 # knee bent forward (shin trails)
    q2 = math.atan2(u, depth) + math.atan2(SHIN * math.sin(q4), THIGH + SHIN * math.cos(q4))
    return q2, q4


def plan_kick(kin, ball_centre, *, yaw: float, loft: float, speed: float, duration: float,
              t_impact: float, ball_radius: float, velocity_limits) -> KickPlan | None:
    """Plan a kick (see the module docstring); ``None`` if the impact pose is unreachable.

    Parameters
    ----------
    kin : Kinematics
        Provides the foot Jacobian.
    ball_centre : array_like (3,)
        Where the ball's centre is aimed at (m).
    yaw, loft : float
        Swing direction (rad, from +x toward +y) and contact-normal elevation (rad).
    speed : float
        Foot speed at impact (m/s), horizontal along the swing direction.
    duration : float
        Stroke duration (s).
    t_impact : float
        Time of the planned impact (s from trial start).
    velocity_limits : array_like (7,)
        Used as weights: each joint's share of the speed is proportional to its limit squared.
    """
    b = np.asarray(ball_centre, float)
    e = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    reach = FOOT_RADIUS + ball_radius
    foot = b - reach * (math.cos(loft) * e + np.array([0.0, 0.0, math.sin(loft)]))
    u = float(foot[:2] @ e[:2])
    lateral = foot[:2] - u * e[:2]
    if float(np.hypot(*lateral)) > 1e-9:   # the swing plane passes through the hip's vertical
        return None
    sol = _two_link(u, HIP_HEIGHT - float(foot[2]))
    if sol is None:
        return None
    q = np.zeros(N_JOINTS)
    q[0], q[1], q[3] = -yaw, sol[0], sol[1]
    jac = kin.jacobian(q)
    cols = [1, 3, 5]
    j = e @ jac[:, cols]                                     # foot speed along e per joint
    w = np.asarray(velocity_limits, float)[cols] ** 2
    qd3 = w * j * (speed / float(j @ (w * j)))
    qd = np.zeros(N_JOINTS)
    qd[cols] = qd3
    return KickPlan(q_impact=q, qd_impact=qd, t_impact=float(t_impact), duration=float(duration),
                    foot_target=foot)
