"""What stands behind an emulated cell: a robot, a ball and a goal (:class:`World`), by default the
PyBullet stand scene (:class:`PyBulletWorld`), which executes joint trajectories.

A world is built and used in the cell's physics thread only (a PyBullet client must not be shared
between threads).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from kickctl.backends.contract import JointLimited, TrajectoryExecutor, TrajectoryGenerator
from kickctl.backends.hardware.envelope import DEFAULT_WORKSPACE, LBR4_LIMITS, Workspace
from kickctl.backends.limits import JointLimits
from kickctl.backends.physics import GRAVITY

__all__ = ["World", "PyBulletWorld"]


class World:
    """What stands behind an emulated cell: a robot, a ball and a goal.

    Subclasses set the attributes and implement :meth:`execute`.
    """

    name = "world"
    limits: JointLimits = LBR4_LIMITS
    controller_rate_hz: float = 1000.0
    workspace: Workspace = DEFAULT_WORKSPACE
    goal: dict[str, float] = {"distance": 3.0, "width": 2.0, "height": 1.0}
    ball_radius: float = 0.11
    ball_rest: tuple[float, float, float] = (0.0, 0.0, 0.11)
    home_q: np.ndarray = np.zeros(7)

    def execute(self, t: np.ndarray, q: np.ndarray) -> dict[str, Any]:
        """Run a commanded trajectory; return ``ball_t``, ``ball_pos`` (true, world frame),
        ``joint_t``, ``joint_q`` (followed), and ``truth`` (a JSON-ready dict of the
        true outcome, for the record only)."""
        raise NotImplementedError

    def close(self) -> None:
        pass


class PyBulletWorld(World):
    """The PyBullet stand scene (:class:`kickctl.backends.pybullet.PyBulletBackend`).

    The cell reports the scene's own joint limits (position, velocity and torque,
    the backend's ``limits``); acceleration and jerk limits, which the URDF does not
    have, are those of ``acceleration`` and ``jerk`` (rad/s^2, rad/s^3; scalars or
    per joint), sized so that the scene's own kicks pass with a margin: over the
    corners of the stand scene's h box its strokes need at most 46 rad/s^2 and
    1320 rad/s^3 (joint 2), so the defaults are 80 and 3000. The robot's home
    pose is the nominal kick's start pose; after each trial the robot returns
    there while the ball is put back. The scene follows the ball only up to the
    goal plane; the emulated tracker sees it ``after_plane`` seconds longer
    (free motion from its last velocity), as a real tracker would.

    The scene is the registry's ``pybullet`` backend, used through the contract
    only (:mod:`kickctl.backends.contract`): its joint limits
    (:class:`~kickctl.backends.contract.JointLimited`), its kick as a joint
    trajectory (:class:`~kickctl.backends.contract.TrajectoryGenerator`) and any
    joint trajectory executed with the recorded paths
    (:class:`~kickctl.backends.contract.TrajectoryExecutor`, ``record=True``:
    :data:`~kickctl.backends.contract.RECORDED`).
    """

    name = "pybullet-stand"

    def __init__(self, *, acceleration: float | np.ndarray = 80.0, jerk: float | np.ndarray = 3000.0,
                 tracker_window: float = 1.5, after_plane: float = 0.15):
        from kickctl.backends import make_backend
        from kickctl.tasks import STAND

        self.backend = make_backend("pybullet", STAND)   # by name: the hardware package imports no sibling
        needs = (JointLimited, TrajectoryGenerator, TrajectoryExecutor)
        if not all(isinstance(self.backend, need) for need in needs):
            self.backend.close()
            raise TypeError(f"the pybullet backend must be {', '.join(n.__name__ for n in needs)} "
                            "to stand behind an emulated cell")
        scene = self.backend.limits
        self.limits = replace(scene, acceleration=np.broadcast_to(np.asarray(acceleration, float), (scene.n,)),
                              jerk=np.broadcast_to(np.asarray(jerk, float), (scene.n,)),
                              source="emulated cell (PyBullet stand scene)")
        t, q = self.backend.joint_trajectory((), np.asarray(self.backend.h_space.nominal), rate_hz=1000.0)
        self.home_q = np.asarray(q[0], float).copy()
        self.goal = {"distance": STAND.goal.distance, "width": STAND.goal.width,
                     "height": STAND.goal.height}
        self.ball_radius = STAND.ball_radius
        self.tracker_window = tracker_window
        self.after_plane = after_plane
        self.workspace = DEFAULT_WORKSPACE

    def execute(self, t, q):
        out = self.backend.execute_joint_trajectory((), t, q, rng=None, record=True)
        info = out.info
        truth = {"feasible": out.feasible, "reason": out.reason,
                 "launch_velocity": _list(out.launch_velocity), "crossing": _list(out.crossing),
                 "contact": out.contact, "reached_plane": out.reached_plane}
        bt, bp = _continue_path(np.asarray(info["ball_t"], float), np.asarray(info["ball_pos"], float),
                                self.ball_radius, self.after_plane)
        return {"ball_t": bt, "ball_pos": bp,
                "joint_t": np.asarray(info["joint_t"], float), "joint_q": np.asarray(info["joint_q"], float),
                "truth": truth}

    def close(self):
        self.backend.close()


def _continue_path(bt: np.ndarray, bp: np.ndarray, radius: float, extra: float):
    """Extend a ball path that stops at the goal plane by ``extra`` seconds of free motion.

    The scene stops following the ball where it crosses the plane; a real
    tracker keeps seeing it (into the net). The continuation keeps the last
    sampled velocity, under gravity if the ball is in the air; a ball at rest
    stays put.
    """
    if extra <= 0 or len(bt) < 2:
        return bt, bp
    dt = float(bt[-1] - bt[-2])
    v = (bp[-1] - bp[-2]) / dt
    if not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-6 or dt <= 0:
        return bt, bp
    airborne = bp[-1, 2] > radius + 1e-3 or v[2] > 1e-3
    tau = np.arange(1, int(math.ceil(extra / dt)) + 1) * dt
    ext = bp[-1] + np.outer(tau, v)
    if airborne:
        ext[:, 2] -= 0.5 * GRAVITY * tau**2
        ext[:, 2] = np.maximum(ext[:, 2], radius)
    return np.concatenate([bt, bt[-1] + tau]), np.vstack([bp, ext])


def _list(a):
    return [None if not math.isfinite(float(v)) else float(v) for v in np.asarray(a, float).ravel()]
