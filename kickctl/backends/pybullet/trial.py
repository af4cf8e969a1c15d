"""The trial loop of the PyBullet backend: a commanded joint trajectory stepped, the strike, the flight, the outcome.

:func:`execute` is steps 2-4 of a trial as :mod:`kickctl.backends.pybullet.backend` describes them:
the scene reset where stepping begins, computed-torque control of the arm (coarse steps on the
approach, fine ones once the foot is within ``_CONTACT_GAP`` of the ball), the impulsive impact
(:mod:`.impact`) at the instant the surfaces meet, the flight to the goal plane (:mod:`.flight`, or
stepped), and the :class:`~kickctl.backends.contract.TrialOutcome` with what a tracker would report.
The backend plans the kick and checks its limits; this module only runs it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pybullet as p

from kickctl.backends.contract import TrialOutcome
from kickctl.backends.physics import cross3
from kickctl.backends.pybullet.flight import fly_bounce_roll
from kickctl.backends.pybullet.impact import cylinder_sphere, cylinder_sphere_gap, impact_impulse
from kickctl.backends.pybullet.robot import FOOT_LENGTH, FOOT_LINK, FOOT_RADIUS, N_JOINTS
from kickctl.backends.tracking import plain_fit, simulate_frames

__all__ = ["execute", "CONTROL_KP", "CONTROL_KD"]

#: the contact phase starts when the foot comes this close (m) to the ball
_CONTACT_GAP = 0.04
#: computed-torque feedback gains (1/s^2, 1/s): critically damped, 50 rad/s bandwidth
CONTROL_KP = 2500.0
CONTROL_KD = 100.0
_MAX_TIME = 6.0          # s of simulated time after which a trial gives up


def _computed_torque(bk, js, qr, qdr, qddr, tlim) -> list[float]:
    """Computed-torque control: inverse dynamics of the reference acceleration plus
    PD feedback (``CONTROL_KP``, ``CONTROL_KD``) at the measured state, clipped to
    the torque limits."""
    q = [j[0] for j in js]
    qd = [j[1] for j in js]
    acc = [qddr[i] + CONTROL_KP * (qr[i] - q[i]) + CONTROL_KD * (qdr[i] - qd[i])
           for i in range(N_JOINTS)]
    tau = bk.kin.inverse_dynamics(q, qd, acc)
    return [min(max(tau[i], -tlim[i]), tlim[i]) for i in range(N_JOINTS)]


def execute(bk, x0, q_of, qd_of, qdd_of, t_stroke_end: float, rng, *, record: bool,
            t_swing: float, t_begin: float | None = None) -> TrialOutcome:
    """Step the commanded joint trajectory ``q_of(t)`` (with ``qd_of``, ``qdd_of``) of ``bk``, a
    :class:`~kickctl.backends.pybullet.backend.PyBulletBackend`, in its scene: computed-torque
    control up to ``t_stroke_end``, fine steps near the ball, the impulsive strike, then the
    flight (closed form with ``bk.fast``, stepped otherwise) to the goal plane.

    ``t_swing`` is when the foot starts to move (the contact check starts there); ``t_begin`` the
    planned impact minus ``PRE_IMPACT``, where the fast path starts stepping (None: from 0).
    """
    sc = bk.scene
    c, robot, ballid = sc.client, sc.robot, sc.ball
    dt_c, dt_f = bk.approach_step, bk.time_step
    plane, offset = bk.task.goal_plane(x0)  # the goal plane in the kicker's (the scene's) frame
    # where the stepped simulation begins: the fast path starts shortly before the
    # planned impact, with the arm on its plan (it tracks it to within 0.01 rad/s)
    # and the ball on its closed-form roll-in; the reference steps from t = 0
    t0 = 0.0
    if bk.fast and t_begin is not None:
        t0 = max(0.0, math.floor(t_begin / dt_c) * dt_c)
    bpos, bvel, bomega = bk.ball_state(x0, t0)
    sc.reset(q_of(t0), qd_of(t0), bpos, bvel, bomega)
    if bk.task.draws_goal:
        sc.place_goal(plane, -offset)
    sc.set_step(dt_c)
    joints = list(range(N_JOINTS))
    tlim = bk._tlim.tolist()
    cd = bk.ball.drag_kg_per_m
    keep_path = record or bk.tracker_noise or not bk.fast
    bt, bp = [t0], [np.array(bpos)]
    jt, jq = ([t0], [np.asarray(q_of(t0), float)]) if record else (None, None)
    pk_qd = [0.0] * N_JOINTS
    pk_tau = [0.0] * N_JOINTS
    stop_at = t_stroke_end + 0.05
    # references on the approach grid (t0 + k dt_c), computed at once
    n_cmd = int(math.ceil((stop_at - t0) / dt_c)) + 2
    t_grid = t0 + dt_c * np.arange(n_cmd)
    ref_grid = (np.asarray(q_of(t_grid), float), np.asarray(qd_of(t_grid), float),
                np.asarray(qdd_of(t_grid), float))
    phase = "approach"       # -> "contact" (fine steps) -> "flight" (reference only)
    k_grid = 0               # approach steps taken on the grid
    contact = False
    t_contact = t_launch = launch = crossing = t_cross = None
    impact: dict[str, Any] = {}
    event = None
    g_prev = None
    steps = fine_steps = 0
    t = t0
    prev = np.array(bpos)
    js = p.getJointStates(robot, joints, physicsClientId=c)
    # the ball's position as PyBullet reports it, for the drag force of the next step (None: the
    # ball was moved since, ask again)
    drag_at = p.getBasePositionAndOrientation(ballid, physicsClientId=c)[0]
    while True:
        if phase == "approach" and k_grid < n_cmd and abs(t - t_grid[k_grid]) < 1e-12:
            dt = dt_c
            qr, qdr, qddr = ref_grid[0][k_grid], ref_grid[1][k_grid], ref_grid[2][k_grid]
            k_grid += 1
        else:
            dt = dt_f if phase == "contact" else dt_c
            qr, qdr, qddr = (np.asarray(q_of(t), float), np.asarray(qd_of(t), float),
                             np.asarray(qdd_of(t), float))
        tau = _computed_torque(bk, js, qr, qdr, qddr, tlim)
        p.setJointMotorControlArray(robot, joints, p.TORQUE_CONTROL, forces=tau,
                                    physicsClientId=c)
        sc.apply_drag(cd, drag_at)
        p.stepSimulation(physicsClientId=c)
        steps += 1
        t = t + dt
        if phase == "contact":
            fine_steps += 1
        js = p.getJointStates(robot, joints, physicsClientId=c)
        if launch is None:                      # peaks up to the strike
            for i, j in enumerate(js):
                a = abs(j[1])
                if a > pk_qd[i]:
                    pk_qd[i] = a
                a = abs(tau[i])
                if a > pk_tau[i]:
                    pk_tau[i] = a
            if record:
                jt.append(t)
                jq.append(np.array([j[0] for j in js]))
        pos = drag_at = p.getBasePositionAndOrientation(ballid, physicsClientId=c)[0]
        if keep_path:
            bt.append(t)
            bp.append(np.array(pos))
        if phase in ("approach", "contact") and t >= t_swing:
            gap, _ = _gap(bk, pos)
            if phase == "approach":
                if gap < _CONTACT_GAP:
                    phase = "contact"
                    sc.set_step(dt_f)
                elif t > stop_at:
                    break         # the swing is over and the foot never came near the ball
            elif gap <= 0.0:
                frac = g_prev / (g_prev - gap) if g_prev is not None and g_prev > 0 else 1.0
                launch, impact = _strike(bk, pos, _foot(bk, velocity=True), (1.0 - frac) * dt)
                contact, t_contact = True, t - (1.0 - frac) * dt
                t_launch = t
                if bk.fast:
                    break
                drag_at = None         # the strike moved the ball
                phase = "flight"
                sc.set_step(dt_c)
            elif gap > _CONTACT_GAP:
                phase = "approach"     # the foot went by without touching
                sc.set_step(dt_c)
                if t > stop_at:
                    break
            g_prev = gap
        elif phase == "approach":
            if t > stop_at:
                break
        elif phase == "flight":
            # fully stepped flight: detect the plane crossing between steps
            if pos[0] >= plane:
                a = (plane - prev[0]) / (pos[0] - prev[0])
                crossing = np.array([prev[1] + a * (pos[1] - prev[1]), prev[2] + a * (pos[2] - prev[2])])
                t_cross = t - dt + a * dt
                event = "plane"
                break
            vnow = p.getBaseVelocity(ballid, physicsClientId=c)[0]
            if vnow[0] <= 0.0 or math.sqrt(sum(w * w for w in vnow)) < 0.05:
                event = "stopped"
                break
        prev = np.asarray(pos)
        if t - t0 > _MAX_TIME:
            event = "timeout"
            break
    peak_qd, peak_tau = np.array(pk_qd), np.array(pk_tau)
    info: dict[str, Any] = {"t_contact": t_contact, "t_start": t0,
                            "steps": steps, "fine_steps": fine_steps}
    if contact:
        info.update(impact)
    if launch is None:
        return _outcome(bk, False, None, None, None, "missed", peak_qd, peak_tau, info,
                        bt, bp, jt, jq, record, rng, t_launch, plane, offset)
    if bk.fast:
        pos, _ = p.getBasePositionAndOrientation(ballid, physicsClientId=c)
        vel, omega = p.getBaseVelocity(ballid, physicsClientId=c)
        fl = fly_bounce_roll(bk.ball, pos, vel, omega, plane,
                             restitution=bk._ground_restitution, friction=bk._ground_friction,
                             t_max=_MAX_TIME)
        event = fl["event"]
        ts, xs, ys, zs = fl["samples"]
        if keep_path:
            bt.extend((t + ts[1:]).tolist())
            bp.extend(np.column_stack([xs, ys, zs])[1:])
        if event in ("plane", "bounced", "rolled"):
            crossing = fl["pos"][1:]
            t_cross = t + fl["t"]
        info["bounces"] = fl["bounces"]
    info["flight"] = event
    info["t_cross"] = t_cross
    return _outcome(bk, True, launch, crossing, t_cross, None, peak_qd, peak_tau, info,
                    bt, bp, jt, jq, record, rng, t_launch, plane, offset)


def _foot(bk, velocity: bool = False):
    """The foot link's state (with its velocity only if asked: the strike needs it, the gap
    checked at every step does not)."""
    return p.getLinkState(bk.scene.robot, FOOT_LINK, computeLinkVelocity=int(velocity),
                          computeForwardKinematics=1, physicsClientId=bk.scene.client)


def _gap(bk, ball_pos):
    """Surface gap (m) between foot and ball, and the foot's link state (no velocity)."""
    st = _foot(bk, )
    x, y, z, w = st[5]
    axis = (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))
    gap = cylinder_sphere_gap(st[4], axis, FOOT_RADIUS, FOOT_LENGTH, ball_pos, bk.ball.radius)
    return gap, st


def _strike(bk, ball_pos, st, rewind: float) -> tuple[np.ndarray, dict[str, Any]]:
    """Apply the foot's impact to ball and arm; returns the ball's launch velocity and the impact's
    record (impulse, normal, approach speed, joint velocities before it, foot velocity).

    ``rewind`` (s) is how long ago, within the last step, the surfaces met: the
    ball is moved back by that much relative motion so that the impact is
    resolved with the geometry of the moment of contact.
    """
    sc = bk.scene
    c, robot, ballid = sc.client, sc.robot, sc.ball
    b = bk.ball
    r = b.radius
    vb, wb = (np.array(v) for v in p.getBaseVelocity(ballid, physicsClientId=c))
    com, com_orn = np.array(st[0]), st[1]
    vcom, wf = np.array(st[6]), np.array(st[7])
    axis = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)[:, 2]
    bpos = np.array(ball_pos)
    point, n, _ = cylinder_sphere(st[4], axis, FOOT_RADIUS, FOOT_LENGTH, bpos, r)
    vfoot = vcom + cross3(wf, point - com)
    bpos = bpos - rewind * (vb - vfoot)
    point, n, _ = cylinder_sphere(st[4], axis, FOOT_RADIUS, FOOT_LENGTH, bpos, r)
    vfoot = vcom + cross3(wf, point - com)
    u = vb + cross3(wb, -r * n) - vfoot
    # the arm's inverse inertia at the contact point
    js = p.getJointStates(robot, list(range(N_JOINTS)), physicsClientId=c)
    q = [j[0] for j in js]
    qd = np.array([j[1] for j in js])
    rot_com = np.array(p.getMatrixFromQuaternion(com_orn)).reshape(3, 3)
    local = (rot_com.T @ (point - com)).tolist()
    jl, _ = p.calculateJacobian(robot, FOOT_LINK, local, q, qd.tolist(), [0.0] * N_JOINTS,
                                physicsClientId=c)
    jac = bk._rot_base @ np.array(jl)
    mass = np.array(p.calculateMassMatrix(robot, q, physicsClientId=c))
    minv_jt = np.linalg.solve(mass, jac.T)
    k_foot = jac @ minv_jt
    eye = np.eye(3)
    k_ball = eye / b.mass + (r * r / b.inertia) * (eye - np.outer(n, n))
    imp = impact_impulse(u, n, k_ball + k_foot, bk._restitution, bk._friction)
    vb_new = vb + imp / b.mass
    wb_new = wb + cross3(-r * n, imp) / b.inertia
    qd_new = qd - minv_jt @ imp
    orn = p.getBasePositionAndOrientation(ballid, physicsClientId=c)[1]
    p.resetBasePositionAndOrientation(ballid, bpos.tolist(), orn, physicsClientId=c)
    p.resetBaseVelocity(ballid, vb_new.tolist(), wb_new.tolist(), physicsClientId=c)
    for j in range(N_JOINTS):
        p.resetJointState(robot, j, q[j], float(qd_new[j]), physicsClientId=c)
    impact = {"impulse": imp.tolist(), "normal": n.tolist(), "approach_speed": float(-u @ n),
              "qd_before": qd.tolist(), "foot_velocity": vfoot.tolist()}
    return vb_new, impact


# -- outcome, tracker
def _outcome(bk, contact, launch, crossing, t_cross, reason, peak_qd, peak_tau, info,
            bt, bp, jt, jq, record, rng, t_launch, plane, offset) -> TrialOutcome:
    """The outcome; the ball's path (``record``) is in the scene's frame, the crossing in the
    world frame (``offset`` added to its ``y``: a kick spot along the ball's path)."""
    goal = bk.task.goal
    lv = np.full(3, np.nan) if launch is None else np.asarray(launch, float)
    cr = np.full(2, np.nan) if crossing is None else np.asarray(crossing, float)
    reached = crossing is not None
    if reason is None and not reached:
        reason = "no_crossing"
    ball_t = np.asarray(bt, float)
    ball_pos = np.asarray(bp, float)
    if bk.tracker_noise and rng is not None and reached and launch is not None:
        info["true_launch_velocity"] = lv.tolist()
        info["true_crossing"] = cr.tolist()
        ft, fp, _ = simulate_frames(ball_t, ball_pos, bk.tracker, rng,
                                    window=(t_launch, t_cross + 0.5 / bk.tracker.rate_hz))
        fit = plain_fit(ft, fp, plane_x=plane, launch_time=t_launch, model="quadratic")
        lv, cr = fit.launch_velocity, fit.crossing
        if not fit.feasible:
            reason, reached = "tracking", False
    if record:
        info["ball_t"], info["ball_pos"], _ = simulate_frames(ball_t, ball_pos, bk.tracker, None)
        if jt is not None:
            info["joint_t"] = np.asarray(jt)
            info["joint_q"] = np.asarray(jq)
    if offset and reached:
        cr = cr + np.array([offset, 0.0])
    feasible = reason is None
    return TrialOutcome(
        feasible=feasible, launch_velocity=lv, crossing=cr, contact=bool(contact),
        reached_plane=bool(reached), in_goal=bool(reached and goal.contains(cr[0], cr[1])),
        reason=reason, peak_joint_speed=peak_qd.tolist(), peak_joint_torque=peak_tau.tolist(),
        info=info)
