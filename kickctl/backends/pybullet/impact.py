"""The foot-ball impact: an impulsive rigid-body collision with restitution and friction.

Bullet resolves restitution through speculative contacts whose strength depends
on the time step (a 0.64 bounce comes out anywhere from 0.17 to 0.68 between
0.25 ms and 4 ms steps, and a kick's launch speed drifts by a metre per second),
so the strike cannot be left to it if the outcome is to converge in the step.
Instead the ball-foot pair does not collide inside PyBullet; the backend finds
the instant their surfaces meet (to second order within the step) and applies
the impulse of a rigid impact between the ball and the arm:

* contact normal ``n`` from the closest point of the foot's cylinder to the
  ball's centre, relative velocity ``u`` of the ball's contact point against the
  foot's;
* inverse inertia at the contact ``K = K_ball + J M^-1 J^T`` (``M`` the arm's
  joint-space mass matrix, ``J`` the foot's Jacobian at the contact point);
* Newton restitution ``e`` on the normal velocity and Coulomb friction ``mu``:
  the sticking impulse ``K^-1 (-e u_n n - u)`` if it lies in the friction cone,
  else sliding along the initial slip direction.

The ball's velocity and spin and the arm's joint velocities are changed by the
impulse; everything else (the arm's drive, the roll-in, bounces on the ground,
the stepped flight) stays PyBullet's.
"""

from __future__ import annotations

import numpy as np

import math

__all__ = ["cylinder_sphere", "cylinder_sphere_gap", "impact_impulse"]


def cylinder_sphere_gap(centre, axis, radius: float, length: float, ball_centre,
                        ball_radius: float) -> float:
    """The gap of :func:`cylinder_sphere` alone, in plain floats (called every step)."""
    wx, wy, wz = (ball_centre[0] - centre[0], ball_centre[1] - centre[1], ball_centre[2] - centre[2])
    s = wx * axis[0] + wy * axis[1] + wz * axis[2]
    rx, ry, rz = wx - s * axis[0], wy - s * axis[1], wz - s * axis[2]
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    half = 0.5 * length
    ds = s - half if s > half else (-half - s if s < -half else 0.0)
    dr = rn - radius if rn > radius else 0.0
    return math.sqrt(ds * ds + dr * dr) - ball_radius


def cylinder_sphere(centre, axis, radius: float, length: float, ball_centre, ball_radius: float):
    """Closest point of a solid cylinder to a sphere, contact normal and gap.

    Returns
    -------
    point : ndarray (3,)
        Closest point of the cylinder to the ball's centre.
    normal : ndarray (3,)
        Unit vector from that point toward the ball's centre.
    gap : float
        Surface distance (m), negative when they overlap.
    """
    a = np.asarray(axis, float)
    w = np.asarray(ball_centre, float) - np.asarray(centre, float)
    s = float(w @ a)
    rho = w - s * a
    rn = float(np.linalg.norm(rho))
    s_c = min(max(s, -0.5 * length), 0.5 * length)
    point = np.asarray(centre, float) + s_c * a + (min(rn, radius) / rn if rn > 0 else 0.0) * rho
    d = np.asarray(ball_centre, float) - point
    dn = float(np.linalg.norm(d))
    if dn == 0.0:
        return point, rho / rn if rn > 0 else a, -ball_radius
    return point, d / dn, dn - ball_radius


def impact_impulse(u, n, k_inv_mass: np.ndarray, restitution: float, friction: float) -> np.ndarray:
    """Impulse on the ball (N s) of a rigid impact.

    Parameters
    ----------
    u : array_like (3,)
        Velocity of the ball's contact point relative to the foot's (m/s).
    n : array_like (3,)
        Unit contact normal, from the foot into the ball.
    k_inv_mass : ndarray (3, 3)
        Inverse inertia of the pair at the contact: the relative velocity changes by ``K P``.
    restitution, friction : float
        Newton's coefficient of restitution and Coulomb's coefficient of friction.
    """
    u = np.asarray(u, float)
    n = np.asarray(n, float)
    un = float(u @ n)
    if un >= 0.0:
        return np.zeros(3)                      # separating already
    target = -restitution * un * n              # normal rebound, no slip
    p_stick = np.linalg.solve(k_inv_mass, target - u)
    pn = float(p_stick @ n)
    pt = p_stick - pn * n
    if float(np.linalg.norm(pt)) <= friction * pn:
        return p_stick
    ut = u - un * n
    utn = float(np.linalg.norm(ut))
    t = ut / utn if utn > 0 else pt / float(np.linalg.norm(pt))
    d = n - friction * t
    pn = -(1.0 + restitution) * un / float(n @ k_inv_mass @ d)
    return pn * d
