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

This module holds the scene's settings, step 1 (the plan and its limits) and the backend's
interface; steps 2-4, the trial loop, are :func:`.trial.execute`.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np
import pybullet as p

from kickctl.backends.contract import Backend, Demonstration, Feasibility, ParameterSpace, Reach, TrialOutcome
from kickctl.backends.pybullet.demonstrations import DEMONSTRATIONS
from kickctl.backends.pybullet.flight import roll_state
from kickctl.backends.pybullet.robot import LIMITS, N_JOINTS, Kinematics
from kickctl.backends.pybullet.scene import FOOT_FRICTION, GROUND, STAND_HEIGHT, Scene
from kickctl.backends.pybullet.trajectory import KickPlan, plan_kick
from kickctl.backends.pybullet.trial import execute
from kickctl.backends.tracking import TrackerModel
from kickctl.tasks import Component, Task

__all__ = ["PyBulletBackend", "DEFAULT_TIME_STEP", "DEFAULT_APPROACH_STEP", "ROLL_TIME", "TRACKER_RATE", "REACH"]

#: physics step (s) of the contact phase, chosen by the convergence check in docs/scene.md
DEFAULT_TIME_STEP = 1.0 / 2000.0
#: default physics step (s) away from the foot-ball contact (approach, stepped flight and roll)
DEFAULT_APPROACH_STEP = 1.0 / 1000.0
#: the fast path of trial() starts stepping this long (s) before the planned impact
PRE_IMPACT = 0.06
#: the rolling task's ball is released this long (s) before it reaches the kick spot
ROLL_TIME = 2.0
#: the stand task's tracker (OptiTrack V120:Trio) rate, Hz; also the rate of ``ball_t``
TRACKER_RATE = 120.0
_LIMIT_MARGIN = 1.0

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
        out = execute(self, x0, plan.q, plan.qd, plan.qdd, plan.t_end, rng, record=record,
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
        return execute(self, x0, q_of, qd_of, qdd_of, float(t[-1]), rng, record=record, t_swing=t_swing)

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
