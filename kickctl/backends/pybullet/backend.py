"""PyBulletBackend: the kicking robot and ball of the two tasks, in PyBullet.

See ``docs/scene.md`` for the robot, its limits, the balls, the trajectory
parameterisation and the time-step check.

A trial
-------
1. ``h`` is mapped to a :class:`~kickctl.backends.pybullet.trajectory.KickPlan`
   (impact pose, impact joint velocities, a minimum-jerk stroke); a plan that
   leaves the joint position, velocity or torque limits (torques from inverse
   dynamics of the planned motion) is refused as ``limits`` before anything runs.
2. The scene is restored from its saved initial state; robot and ball are put
   where the trial starts. With ``fast=True`` stepping starts ``PRE_IMPACT``
   before the planned impact, the arm on its plan and the rolling task's ball
   on its closed-form roll-in; with ``fast=False`` (the fully stepped
   reference) it starts at 0, the ball two seconds out.
3. PyBullet steps the arm (torque control: inverse dynamics of the planned
   acceleration plus PD feedback, clipped to the torque limits) and the ball at
   ``approach_step``, and at ``time_step`` once the foot is within 4 cm of the
   ball; the strike itself is an impulsive impact (:mod:`.impact`) at the
   instant the surfaces meet.
4. The ball's velocity after the impact is the launch velocity. Its flight to
   the goal plane is integrated with RK4 (gravity + quadratic drag), with
   impulsive bounces and a closed-form roll if it comes down first
   (:func:`.flight.fly_bounce_roll`). With ``fast=False`` PyBullet steps the
   whole way (drag applied as a force).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np
import pybullet as p

from kickctl.backends.contract import Backend, Demonstration, Feasibility, ParameterSpace, Reach, TrialOutcome
from kickctl.backends.physics import cross3
from kickctl.backends.pybullet.demonstrations import DEMONSTRATIONS
from kickctl.backends.pybullet.flight import fly_bounce_roll, roll_state
from kickctl.backends.pybullet.impact import cylinder_sphere, cylinder_sphere_gap, impact_impulse
from kickctl.backends.pybullet.robot import (FOOT_LENGTH, FOOT_LINK, FOOT_RADIUS, LIMITS, N_JOINTS,
                                             Kinematics)
from kickctl.backends.pybullet.scene import FOOT_FRICTION, GROUND, STAND_HEIGHT, Scene
from kickctl.backends.pybullet.trajectory import KickPlan, plan_kick
from kickctl.backends.tracking import TrackerModel, plain_fit, simulate_frames
from kickctl.tasks import Component, Task

__all__ = ["PyBulletBackend", "DEFAULT_TIME_STEP", "DEFAULT_APPROACH_STEP", "ROLL_TIME", "TRACKER_RATE", "REACH"]

#: physics step (s) of the contact phase, chosen by the convergence check in docs/scene.md
DEFAULT_TIME_STEP = 1.0 / 2000.0
#: default physics step (s) away from the foot-ball contact (approach, stepped flight and roll)
DEFAULT_APPROACH_STEP = 1.0 / 1000.0
#: the fast path of trial() starts stepping this long (s) before the planned impact
PRE_IMPACT = 0.06
#: the contact phase starts when the foot comes this close (m) to the ball
_CONTACT_GAP = 0.04
#: the rolling task's ball is released this long (s) before it reaches the kick spot
ROLL_TIME = 2.0
#: the stand task's tracker (OptiTrack V120:Trio) rate, Hz; also the rate of ``ball_t``
TRACKER_RATE = 120.0
_LIMIT_MARGIN = 1.0
#: computed-torque feedback gains (1/s^2, 1/s): critically damped, 50 rad/s bandwidth
CONTROL_KP = 2500.0
CONTROL_KD = 100.0
_MAX_TIME = 6.0          # s of simulated time after which a trial gives up

#: The goals each scene supports (see :class:`~kickctl.backends.contract.Reach`), from
#: ``python -m kickctl.backends.pybullet.calibrate --reach``: (x0 at the corners and the
#: centre of the x0 box) x (20 points of the goal mouth, one ball radius inside it).
REACH = {
    "rolling": Reach((5.5, 12.5), 7.32, 2.44,
                     "share of (x0, goal point) pairs kicked to within 0.1 m: 69% at 5.5 m, 80% at 6 m, "
                     "89% at 9 m, 90% at 12 m, 86% at 12.5 m (the misses: fast balls at the box's corners "
                     "aimed at the goal's top or bottom corners, up to 0.8 m short at 6-9 m, 1.5 m at 12.5 m); "
                     "at most the FIFA goal's 7.32 m x 2.44 m"),
    "stand": Reach((2.5, 4.0), 2.0, 1.0,
                   "every goal point kicked to within 0.1 m from 2.5 m to 4.0 m (worst 0.07 m at 4 m; at 2 m "
                   "85%, at 4.2 m 90%); at most the 2 m x 1 m goal"),
}

_H_SPACES = {
    "stand": ParameterSpace(
        components=(
            Component("yaw", "rad", -0.40, 0.40,
                      "direction of the foot's swing at impact, from +x toward +y (left)"),
            Component("loft", "rad", 0.25, 0.65,
                      "elevation of the planned contact normal: the foot strikes this far below the "
                      "ball's centre, as an angle seen from the ball's centre"),
            Component("speed", "m/s", 5.0, 8.0, "foot speed at impact, along the swing direction"),
            Component("duration", "s", 0.52, 0.62,
                      "duration of the minimum-jerk stroke (back-swing to follow-through)"),
        ),
        nominal=DEMONSTRATIONS["stand"][0][1],
    ),
    "rolling": ParameterSpace(
        components=(
            Component("timing", "s", -0.03, 0.03,
                      "planned impact time minus the ball's predicted arrival at the kick spot"),
            Component("yaw", "rad", -0.75, 0.45,
                      "direction of the foot's swing at impact, from +x toward +y (left)"),
            Component("loft", "rad", 0.25, 0.68,
                      "elevation of the planned contact normal (strike below the ball's centre)"),
            Component("speed", "m/s", 9.0, 16.0, "foot speed at impact, along the swing direction"),
            Component("duration", "s", 0.58, 0.68, "duration of the minimum-jerk stroke"),
        ),
        nominal=DEMONSTRATIONS["rolling"][0][1],
    ),
}


class PyBulletBackend(Backend):
    """The PyBullet world of the rolling and stand tasks.

    Parameters
    ----------
    task : Task
        A task of the rolling or the stand scene (:attr:`Task.scene <kickctl.tasks.Task.scene>`),
        its goal where the task puts it (:attr:`reach` says how far it may go).
    time_step : float
        Physics step (s) of the contact phase.
    approach_step : float
        Physics step (s) away from the contact (approach, fully stepped flight
        and roll); ``time_step`` must not exceed it.
    tracker_noise : bool
        Stand task: report the flight as a motion tracker would (:attr:`tracker`,
        needs an ``rng`` in :meth:`trial`): jitter and occasional marker
        misidentification, and a quadratic least-squares fit of the frames.
    gui : bool
        Open a live PyBullet window (needs a display).
    fast : bool
        Closed-form roll-in and RK4 flight (default); ``False`` steps PyBullet the
        whole way (the reference the fast path is tested against).
    """

    name = "pybullet"

    def __init__(self, task: Task, *, time_step: float = DEFAULT_TIME_STEP,
                 approach_step: float = DEFAULT_APPROACH_STEP, tracker_noise: bool = False,
                 gui: bool = False, fast: bool = True):
        super().__init__(task)
        if task.scene not in _H_SPACES or task.name not in DEMONSTRATIONS:
            raise ValueError(f"PyBulletBackend has no scene for task {task.name!r}")
        if not (math.isfinite(float(approach_step)) and float(approach_step) > 0.0):
            raise ValueError(f"approach_step must be a finite number of seconds > 0 (got {approach_step})")
        if not 0.0 < float(time_step) <= float(approach_step):
            raise ValueError(f"time_step must be in (0, {approach_step}] s, the approach step (got {time_step})")
        self.time_step = float(time_step)
        self.approach_step = float(approach_step)
        self.tracker_noise = bool(tracker_noise)
        self.gui = bool(gui)
        self.fast = bool(fast)
        self.limits = LIMITS[task.scene]
        self.scene = Scene(task, time_step=self.time_step, gui=self.gui)
        self.kin = Kinematics()
        self.ball = self.scene.ball_spec
        #: the tracker of ``tracker_noise``: frames at the tracker rate from the ball path's
        #: first sample (no random phase), 3 mm jitter, single-frame misidentifications by
        #: one ball diameter with probability 0.04, no dropped frames; it sees the ball from
        #: launch to half a frame after the crossing
        self.tracker = TrackerModel(rate_hz=TRACKER_RATE, jitter=0.003, dropout=0.0, misid=0.04,
                                    misid_jump=2.0 * self.ball.radius, misid_frames=1, random_phase=False)
        self._vlim = np.array(self.limits.velocity)
        self._last_planned = None  # ((x0, h) bytes, (plan, verdict)) of the last kick planned (_planned)
        self._tlim = np.array(self.limits.torque)
        self._qlo = np.array(self.limits.lower)
        self._qhi = np.array(self.limits.upper)
        self._restitution = self.ball.restitution
        self._friction = self.ball.lateral_friction * FOOT_FRICTION
        self._ground_restitution = self.ball.restitution * GROUND["restitution"]
        self._ground_friction = self.ball.lateral_friction * GROUND["lateral_friction"]
        orn = p.getBasePositionAndOrientation(self.scene.robot, physicsClientId=self.scene.client)[1]
        self._rot_base = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        self._last_impact = {}

    # -- the Backend interface ------------------------------------------------
    @property
    def h_space(self) -> ParameterSpace:
        return _H_SPACES[self.task.scene]

    @property
    def reach(self) -> Reach:
        """:data:`REACH` of the task's scene."""
        return REACH[self.task.scene]

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d.update({
            "time_step": self.time_step,
            "approach_step": self.approach_step,
            "fast": self.fast,
            "tracker_noise": self.tracker_noise,
            "robot": "kuka_iiwa (pybullet_data) hung from an A-frame, with a cylindrical kicking foot",
            "limits": self.limits.to_dict(),
            "ball": asdict(self.ball),
            "roll_time": ROLL_TIME if self.task.scene == "rolling" else None,
            "tracker_rate": TRACKER_RATE,
            "tracker": self.tracker.to_dict() if self.tracker_noise else None,
        })
        return d

    def demonstrations(self) -> list[Demonstration]:
        """The working kicks of :mod:`~kickctl.backends.pybullet.demonstrations` whose ``x0`` lies
        inside the task's ranges (all of them for the task's own; a regimen's narrowed ranges may
        leave fewer, or none), the nominal first."""
        task = self.task
        return [Demonstration(tuple(x0), tuple(h), note) for x0, h, note in DEMONSTRATIONS[task.name]
                if all(c.contains(v) for v, c in zip(x0, task.x0))]

    def close(self) -> None:
        if getattr(self, "scene", None) is not None:
            self.scene.close()
            self.scene = None
        if getattr(self, "kin", None) is not None:
            self.kin.close()
            self.kin = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # -- conditions -------------------------------------------------------------
    def _ball_target(self) -> np.ndarray:
        r = self.ball.radius
        if self.task.scene == "stand":
            return np.array([0.0, 0.0, STAND_HEIGHT + r])
        return np.array([0.0, 0.0, r])

    @staticmethod
    def _direction(angle: float) -> np.ndarray:
        return np.array([-math.sin(angle), math.cos(angle), 0.0])

    # -- planning -----------------------------------------------------------------
    def plan(self, x0, h) -> KickPlan | None:
        """The kick that ``h`` asks for (``None``: impact pose out of reach)."""
        h = np.asarray(h, dtype=float)
        if self.task.scene == "stand":
            yaw, loft, speed, duration = h
            t_impact = 0.5 * duration
        else:
            timing, yaw, loft, speed, duration = h
            t_impact = ROLL_TIME + timing
        return plan_kick(self.kin, self._ball_target(), yaw=yaw, loft=loft, speed=speed,
                         duration=duration, t_impact=t_impact, ball_radius=self.ball.radius,
                         velocity_limits=self._vlim)

    def check_limits(self, plan: KickPlan, n: int = 41) -> dict[str, Any]:
        """Planned peaks of |q| margin, |qd| and inverse-dynamics torque over the stroke."""
        t = np.linspace(plan.t_start, plan.t_end, n)
        q, qd, qdd = plan.q(t), plan.qd(t), plan.qdd(t)
        tau = np.empty_like(q)
        for i in range(n):
            tau[i] = self.kin.inverse_dynamics(q[i].tolist(), qd[i].tolist(), qdd[i].tolist())
        pos_ok = bool(np.all(q >= self._qlo) and np.all(q <= self._qhi))
        peak_qd = np.abs(qd).max(axis=0)
        peak_tau = np.abs(tau).max(axis=0)
        return {
            "positions_ok": pos_ok,
            "velocity_ok": bool(np.all(peak_qd <= _LIMIT_MARGIN * self._vlim)),
            "torque_ok": bool(np.all(peak_tau <= _LIMIT_MARGIN * self._tlim)),
            "planned_peak_speed": peak_qd.tolist(),
            "planned_peak_torque": peak_tau.tolist(),
        }

    # -- the public trial API ---------------------------------------------------------
    def _planned(self, x0, h) -> tuple[KickPlan | None, Feasibility]:
        """The plan of ``h`` and the verdict on it: the one check both :meth:`feasibility` and a trial
        refuse by ("limits": the impact pose out of reach, or the planned stroke out of the joints'
        position, velocity or torque limits).

        The plan is a pure function of ``(x0, h)``, so the last one is kept: the episode checks a kick
        before it sends it, and the trial that follows does not plan it again."""
        key = (np.asarray(x0, float).tobytes(), np.asarray(h, float).tobytes())
        if self._last_planned is not None and self._last_planned[0] == key:
            return self._last_planned[1]
        plan = self.plan(x0, h)
        if plan is None:
            result = None, Feasibility(False, "limits", {"limit": "impact pose out of reach"})
        else:
            lim = self.check_limits(plan)
            ok = lim["positions_ok"] and lim["velocity_ok"] and lim["torque_ok"]
            result = plan, Feasibility(True, None, lim) if ok else Feasibility(False, "limits", lim)
        self._last_planned = (key, result)
        return result

    def _feasibility(self, x0, h) -> Feasibility:
        """The plan and its limits (:meth:`_planned`), about 0.4 ms; nothing is stepped."""
        return self._planned(x0, h)[1]

    def _trial(self, x0, h, rng, record) -> TrialOutcome:
        plan, verdict = self._planned(x0, h)
        if not verdict.ok:
            return TrialOutcome(feasible=False, reason=verdict.reason, info=verdict.info)
        lim = verdict.info
        out = self._execute(x0, plan.q, plan.qd, plan.qdd, plan.t_end, rng, record=record,
                            t_swing=plan.t_start, t_begin=plan.t_impact - PRE_IMPACT)
        out.info.update({k: v for k, v in lim.items() if k.startswith("planned")})
        return out

    def joint_trajectory(self, x0, h, rate_hz: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
        """The timed joint trajectory a kick commands, sampled at ``rate_hz``.

        Returns
        -------
        t : ndarray (n,)
            Seconds from trial start (the rolling task's ball is released at 0 and
            reaches the kick spot at ``ROLL_TIME``).
        q : ndarray (n, 7)
            Commanded joint angles (rad).

        Raises
        ------
        ValueError
            For a bad ``x0`` or ``h`` of the wrong length (as :meth:`trial`), or an
            impact pose out of the robot's reach.
        """
        x0 = self.check_x0(x0)
        plan = self.plan(x0, self.check_h(h))
        if plan is None:
            raise ValueError("the impact pose of this h is out of the robot's reach")
        n = int(math.floor(plan.t_end * rate_hz + 1e-9)) + 1
        t = np.arange(n) / rate_hz
        return t, plan.q(t)

    def execute_joint_trajectory(self, x0, t, q, rng: np.random.Generator | None = None, *,
                                 record: bool = True) -> TrialOutcome:
        """Run an arbitrary commanded joint trajectory ``q(t)`` in the scene.

        Targets between samples are linearly interpolated (velocity targets are
        the finite differences); after the last sample the last pose is held.
        ``x0`` is validated as by :meth:`trial`.
        """
        x0 = self.check_x0(x0)
        t = np.asarray(t, float)
        q = np.asarray(q, float)
        if t.ndim != 1 or q.shape != (t.shape[0], N_JOINTS) or t.shape[0] < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("t must be increasing, shape (n,), and q shape (n, 7), n >= 2")
        qd_s = np.gradient(q, t, axis=0)
        qdd_s = np.gradient(qd_s, t, axis=0)

        def q_of(tt):
            tt = np.asarray(tt, float)
            return np.stack([np.interp(tt, t, q[:, j]) for j in range(N_JOINTS)], axis=-1)

        def qd_of(tt):
            tt = np.asarray(tt, float)
            inside = (tt >= t[0]) & (tt <= t[-1])
            return np.stack([np.where(inside, np.interp(tt, t, qd_s[:, j]), 0.0)
                             for j in range(N_JOINTS)], axis=-1)

        def qdd_of(tt):
            tt = np.asarray(tt, float)
            inside = (tt >= t[0]) & (tt <= t[-1])
            return np.stack([np.where(inside, np.interp(tt, t, qdd_s[:, j]), 0.0)
                             for j in range(N_JOINTS)], axis=-1)

        # the swing starts where the command first moves
        moving = np.nonzero(np.any(np.abs(np.diff(q, axis=0)) > 1e-12, axis=1))[0]
        t_swing = float(t[moving[0]]) if moving.size else float(t[0])
        return self._execute(x0, q_of, qd_of, qdd_of, float(t[-1]), rng, record=record,
                             t_swing=t_swing)

    def render(self, x0, h, gif_path: str, *, frames_dir: str | None = None, width: int = 320,
               height: int = 240, fps: float = 25.0) -> list[str]:
        """Render one kick offscreen to an animated GIF (and PNG frames); returns the paths."""
        from kickctl.backends.pybullet.render import render_kick

        return render_kick(self, x0, h, gif_path, frames_dir=frames_dir, width=width,
                           height=height, fps=fps)

    def joint_limits(self) -> dict:
        """Position lower/upper (rad), velocity (rad/s) and torque (N m) per joint, with names
        (:meth:`JointLimits.to_dict <kickctl.backends.limits.JointLimits.to_dict>` of :attr:`limits`)."""
        return self.limits.to_dict()

    def foot_position(self, q) -> np.ndarray:
        """Forward kinematics: world position (m) of the foot cylinder's centre."""
        return self.kin.foot_position(np.asarray(q, float))

    def ball_state(self, x0, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ball's position (m), velocity (m/s) and spin (rad/s) at trial time ``t``
        (s) before it is struck: the rolling task's closed-form roll-in (released at 0,
        at the kick spot at ``ROLL_TIME``), the stand task's ball at rest on the stand.
        ``x0`` is validated as by :meth:`trial`."""
        x0 = self.check_x0(x0)
        if self.task.scene == "stand":
            return self._ball_target(), np.zeros(3), np.zeros(3)
        speed, angle = x0[0], x0[1]  # every rolling task's x0 starts (speed, angle)
        return roll_state(self.ball, self._direction(angle), speed, ROLL_TIME, t)

    # -- execution ----------------------------------------------------------------------
    def _computed_torque(self, js, qr, qdr, qddr, tlim) -> list[float]:
        """Computed-torque control: inverse dynamics of the reference acceleration plus
        PD feedback (``CONTROL_KP``, ``CONTROL_KD``) at the measured state, clipped to
        the torque limits."""
        q = [j[0] for j in js]
        qd = [j[1] for j in js]
        acc = [qddr[i] + CONTROL_KP * (qr[i] - q[i]) + CONTROL_KD * (qdr[i] - qd[i])
               for i in range(N_JOINTS)]
        tau = self.kin.inverse_dynamics(q, qd, acc)
        return [min(max(tau[i], -tlim[i]), tlim[i]) for i in range(N_JOINTS)]

    def _execute(self, x0, q_of, qd_of, qdd_of, t_stroke_end: float, rng, *, record: bool,
                 t_swing: float, t_begin: float | None = None) -> TrialOutcome:
        sc = self.scene
        c, robot, ballid = sc.client, sc.robot, sc.ball
        dt_c, dt_f = self.approach_step, self.time_step
        plane, offset = self.task.goal_plane(x0)  # the goal plane in the kicker's (the scene's) frame
        # where the stepped simulation begins: the fast path starts shortly before the
        # planned impact, with the arm on its plan (it tracks it to within 0.01 rad/s)
        # and the ball on its closed-form roll-in; the reference steps from t = 0
        t0 = 0.0
        if self.fast and t_begin is not None:
            t0 = max(0.0, math.floor(t_begin / dt_c) * dt_c)
        bpos, bvel, bomega = self.ball_state(x0, t0)
        sc.reset(q_of(t0), qd_of(t0), bpos, bvel, bomega)
        if self.task.draws_goal:
            sc.place_goal(plane, -offset)
        sc.set_step(dt_c)
        joints = list(range(N_JOINTS))
        tlim = self._tlim.tolist()
        cd = self.ball.drag_kg_per_m
        keep_path = record or self.tracker_noise or not self.fast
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
            tau = self._computed_torque(js, qr, qdr, qddr, tlim)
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
                gap, _ = self._gap(pos)
                if phase == "approach":
                    if gap < _CONTACT_GAP:
                        phase = "contact"
                        sc.set_step(dt_f)
                    elif t > stop_at:
                        break         # the swing is over and the foot never came near the ball
                elif gap <= 0.0:
                    frac = g_prev / (g_prev - gap) if g_prev is not None and g_prev > 0 else 1.0
                    launch = self._strike(pos, self._foot(velocity=True), (1.0 - frac) * dt)
                    contact, t_contact = True, t - (1.0 - frac) * dt
                    t_launch = t
                    if self.fast:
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
            info.update(self._last_impact)
        if launch is None:
            return self._outcome(False, None, None, None, "missed", peak_qd, peak_tau, info,
                                 bt, bp, jt, jq, record, rng, t_launch, plane, offset)
        if self.fast:
            pos, _ = p.getBasePositionAndOrientation(ballid, physicsClientId=c)
            vel, omega = p.getBaseVelocity(ballid, physicsClientId=c)
            fl = fly_bounce_roll(self.ball, pos, vel, omega, plane,
                                 restitution=self._ground_restitution, friction=self._ground_friction,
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
        return self._outcome(True, launch, crossing, t_cross, None, peak_qd, peak_tau, info,
                             bt, bp, jt, jq, record, rng, t_launch, plane, offset)

    def _foot(self, velocity: bool = False):
        """The foot link's state (with its velocity only if asked: the strike needs it, the gap
        checked at every step does not)."""
        return p.getLinkState(self.scene.robot, FOOT_LINK, computeLinkVelocity=int(velocity),
                              computeForwardKinematics=1, physicsClientId=self.scene.client)

    def _gap(self, ball_pos):
        """Surface gap (m) between foot and ball, and the foot's link state (no velocity)."""
        st = self._foot()
        x, y, z, w = st[5]
        axis = (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))
        gap = cylinder_sphere_gap(st[4], axis, FOOT_RADIUS, FOOT_LENGTH, ball_pos, self.ball.radius)
        return gap, st

    def _strike(self, ball_pos, st, rewind: float) -> np.ndarray:
        """Apply the foot's impact to ball and arm; returns the ball's launch velocity.

        ``rewind`` (s) is how long ago, within the last step, the surfaces met: the
        ball is moved back by that much relative motion so that the impact is
        resolved with the geometry of the moment of contact.
        """
        sc = self.scene
        c, robot, ballid = sc.client, sc.robot, sc.ball
        b = self.ball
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
        jac = self._rot_base @ np.array(jl)
        mass = np.array(p.calculateMassMatrix(robot, q, physicsClientId=c))
        minv_jt = np.linalg.solve(mass, jac.T)
        k_foot = jac @ minv_jt
        eye = np.eye(3)
        k_ball = eye / b.mass + (r * r / b.inertia) * (eye - np.outer(n, n))
        imp = impact_impulse(u, n, k_ball + k_foot, self._restitution, self._friction)
        vb_new = vb + imp / b.mass
        wb_new = wb + cross3(-r * n, imp) / b.inertia
        qd_new = qd - minv_jt @ imp
        orn = p.getBasePositionAndOrientation(ballid, physicsClientId=c)[1]
        p.resetBasePositionAndOrientation(ballid, bpos.tolist(), orn, physicsClientId=c)
        p.resetBaseVelocity(ballid, vb_new.tolist(), wb_new.tolist(), physicsClientId=c)
        for j in range(N_JOINTS):
            p.resetJointState(robot, j, q[j], float(qd_new[j]), physicsClientId=c)
        self._last_impact = {"impulse": imp.tolist(), "normal": n.tolist(),
                             "approach_speed": float(-u @ n), "qd_before": qd.tolist(),
                             "foot_velocity": vfoot.tolist()}
        return vb_new

    # -- outcome, tracker ------------------------------------------------------------------
    def _outcome(self, contact, launch, crossing, t_cross, reason, peak_qd, peak_tau, info,
                 bt, bp, jt, jq, record, rng, t_launch, plane, offset) -> TrialOutcome:
        """The outcome; the ball's path (``record``) is in the scene's frame, the crossing in the
        world frame (``offset`` added to its ``y``: a kick spot along the ball's path)."""
        goal = self.task.goal
        lv = np.full(3, np.nan) if launch is None else np.asarray(launch, float)
        cr = np.full(2, np.nan) if crossing is None else np.asarray(crossing, float)
        reached = crossing is not None
        if reason is None and not reached:
            reason = "no_crossing"
        ball_t = np.asarray(bt, float)
        ball_pos = np.asarray(bp, float)
        if self.tracker_noise and rng is not None and reached and launch is not None:
            info["true_launch_velocity"] = lv.tolist()
            info["true_crossing"] = cr.tolist()
            ft, fp, _ = simulate_frames(ball_t, ball_pos, self.tracker, rng,
                                        window=(t_launch, t_cross + 0.5 / self.tracker.rate_hz))
            fit = plain_fit(ft, fp, plane_x=plane, launch_time=t_launch, model="quadratic")
            lv, cr = fit.launch_velocity, fit.crossing
            if not fit.feasible:
                reason, reached = "tracking", False
        if record:
            info["ball_t"], info["ball_pos"], _ = simulate_frames(ball_t, ball_pos, self.tracker, None)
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
