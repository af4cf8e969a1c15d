"""The PyBullet world: ground, goal, A-frame, stand, ball and the kicker.

Built once per process in a DIRECT (or GUI) client; a trial restores the saved
initial state and resets the robot and ball, never reloads.

Collision filtering: the robot collides with nothing inside PyBullet (the foot's
strike on the ball is an impulsive impact computed by the backend, see
``impact.py``; the foot passes through the ground and the stand, so the stand
never disturbs a kick); the goal frame and the A-frame are visual geometry (a
shot is judged at the goal plane from the ball centre's crossing point).
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pybullet as p

from kickctl.backends.physics import GRAVITY
from kickctl.backends.pybullet.flight import Ball
from kickctl.backends.pybullet.robot import FOOT_LINK, HIP_HEIGHT, N_JOINTS, load_kicker
from kickctl.tasks import Task

__all__ = ["BALLS", "STAND_HEIGHT", "STAND_RADIUS", "GROUND", "FOOT_FRICTION", "Scene"]

#: The two balls. The FIFA size-5 ball: thin-shell inertia, Cd 0.25 (a ball at
#: 10-25 m/s, past the drag crisis), rolling resistance 0.4 m/s^2 (cut grass).
#: The stand task's red rubber ball (hardware trial): same size, 0.30 kg, Cd 0.47
#: (smooth ball below the drag crisis), livelier bounce.
#: Keyed by scene (:attr:`Task.scene <kickctl.tasks.Task.scene>`).
BALLS: dict[str, Ball] = {
    "rolling": Ball("FIFA size 5", radius=0.11, mass=0.43, inertia_ratio=2.0 / 3.0,
                    drag_coefficient=0.25, rolling_friction=0.0075, restitution=0.8,
                    lateral_friction=0.6),
    "stand": Ball("red rubber ball", radius=0.11, mass=0.30, inertia_ratio=2.0 / 3.0,
                  drag_coefficient=0.47, rolling_friction=0.0030, restitution=0.85,
                  lateral_friction=0.8),
}

#: Ground contact: lateral friction 1 (so the ball's rolling friction is the
#: rolling coefficient), no rolling friction of its own (PyBullet combines
#: rolling friction as r_a f_b + f_a r_b), restitution 0.75 (x 0.8 ball = 0.6, grass).
GROUND = {"lateral_friction": 1.0, "rolling_friction": 0.0, "restitution": 0.75}

STAND_HEIGHT = 0.05   # m, top of the stand (ball centre at STAND_HEIGHT + r)
STAND_RADIUS = 0.03   # m

CONTACT_BREAKING_THRESHOLD = 1e-4   # m
FOOT_FRICTION = 0.5
_FOOT_RESTITUTION = 1.0   # combined = the ball's restitution


class Scene:
    """One physics client holding the whole scene of a task."""

    def __init__(self, task: Task, *, time_step: float, gui: bool = False):
        self.task = task
        self.ball_spec = BALLS[task.scene]
        self.time_step = float(time_step)     # the step the scene is built with
        if gui:
            if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
                raise RuntimeError("gui=True needs a display (DISPLAY is not set); "
                                   "use gui=False and render() for pictures")
            self.client = p.connect(p.GUI)
            if self.client < 0:
                raise RuntimeError("PyBullet could not open a GUI window (no display?); "
                                   "use gui=False")
        else:
            self.client = p.connect(p.DIRECT)
        c = self.client
        p.resetSimulation(physicsClientId=c)
        # contactBreakingThreshold (a process-wide Bullet global): with the default
        # 0.02 m, contacts are created that far ahead of touching and Bullet's
        # speculative-contact term eats the restitution, the more so the smaller the
        # step (a 0.64 bounce comes out 0.17 at 1 ms)
        p.setPhysicsEngineParameter(fixedTimeStep=self.time_step, deterministicOverlappingPairs=1,
                                    contactBreakingThreshold=CONTACT_BREAKING_THRESHOLD,
                                    physicsClientId=c)
        p.setGravity(0, 0, -GRAVITY, physicsClientId=c)
        # ground (the collision plane is infinite; the turf drawn reaches past the farthest goal)
        turf = max(12.0, task.plane_range()[1] + 1.5)
        self.ground = p.createMultiBody(
            0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c),
            p.createVisualShape(p.GEOM_BOX, halfExtents=[turf, 8, 0.001], rgbaColor=[0.25, 0.55, 0.25, 1],
                                physicsClientId=c),
            basePosition=[0, 0, 0], physicsClientId=c)
        p.changeDynamics(self.ground, -1, lateralFriction=GROUND["lateral_friction"],
                         rollingFriction=GROUND["rolling_friction"], spinningFriction=0.0,
                         restitution=GROUND["restitution"], physicsClientId=c)
        self._build_goal()
        self._build_frame()
        # robot
        self.robot = load_kicker(c)
        for j in range(-1, FOOT_LINK + 1):
            p.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0, physicsClientId=c)
            p.setCollisionFilterPair(self.robot, self.ground, j, -1, 0, physicsClientId=c)
        p.changeDynamics(self.robot, FOOT_LINK, lateralFriction=FOOT_FRICTION,
                         restitution=_FOOT_RESTITUTION, rollingFriction=0.0, spinningFriction=0.0,
                         physicsClientId=c)
        # the motors of every joint start disabled; trials command them
        for j in range(N_JOINTS):
            p.setJointMotorControl2(self.robot, j, p.VELOCITY_CONTROL, force=0.0, physicsClientId=c)
        # ball
        b = self.ball_spec
        self.ball = p.createMultiBody(
            b.mass, p.createCollisionShape(p.GEOM_SPHERE, radius=b.radius, physicsClientId=c),
            p.createVisualShape(p.GEOM_SPHERE, radius=b.radius,
                                rgbaColor=[0.95, 0.95, 0.95, 1] if task.scene == "rolling" else [0.85, 0.1, 0.1, 1],
                                physicsClientId=c),
            basePosition=[0, 0, b.radius + 2.0], physicsClientId=c)
        p.changeDynamics(self.ball, -1, linearDamping=0.0, angularDamping=0.0,
                         lateralFriction=b.lateral_friction, rollingFriction=b.rolling_friction,
                         spinningFriction=0.0, restitution=b.restitution,
                         localInertiaDiagonal=[b.inertia] * 3, physicsClientId=c)
        # no link of the robot collides with the ball inside PyBullet: the foot's
        # strike is an impulsive impact applied by the backend (see impact.py)
        for j in range(-1, FOOT_LINK + 1):
            p.setCollisionFilterPair(self.robot, self.ball, j, -1, 0, physicsClientId=c)
        # stand
        self.stand = None
        if task.scene == "stand":
            self.stand = p.createMultiBody(
                0, p.createCollisionShape(p.GEOM_CYLINDER, radius=STAND_RADIUS, height=STAND_HEIGHT,
                                          physicsClientId=c),
                p.createVisualShape(p.GEOM_CYLINDER, radius=STAND_RADIUS, length=STAND_HEIGHT,
                                    rgbaColor=[0.3, 0.3, 0.35, 1], physicsClientId=c),
                basePosition=[0, 0, STAND_HEIGHT / 2], physicsClientId=c)
            p.changeDynamics(self.stand, -1, lateralFriction=0.3, restitution=0.0,
                             rollingFriction=0.0, physicsClientId=c)
            p.setCollisionFilterPair(self.robot, self.stand, FOOT_LINK, -1, 0, physicsClientId=c)
        self.initial_state = p.saveState(physicsClientId=c)

    # -- static geometry ---------------------------------------------------
    def _visual(self, shapeType, pos, orn=(0, 0, 0, 1), **kw) -> int:
        vis = p.createVisualShape(shapeType, physicsClientId=self.client, **kw)
        return p.createMultiBody(0, -1, vis, basePosition=pos, baseOrientation=orn,
                                 physicsClientId=self.client)

    def _goal_parts(self, distance: float, centre: float) -> list[tuple[list[float], tuple]]:
        """Position and orientation of each part of the goal frame (posts, crossbar, goal line)
        for a goal plane at ``x = distance`` centred on ``y = centre``."""
        g = self.task.goal
        post = self._post
        bar = p.getQuaternionFromEuler([math.pi / 2, 0, 0])
        return [([distance + post, centre + y, g.height / 2], (0, 0, 0, 1))
                for y in (-g.width / 2 - post, g.width / 2 + post)] + [
            ([distance + post, centre, g.height + post], bar),
            ([distance, centre, 0.002], (0, 0, 0, 1))]

    def _build_goal(self) -> None:
        g = self.task.goal
        self._post = post = 0.06 if self.task.scene == "rolling" else 0.03
        white = [1, 1, 1, 1]
        shapes = [dict(shapeType=p.GEOM_CYLINDER, radius=post, length=g.height)] * 2 + [
            dict(shapeType=p.GEOM_CYLINDER, radius=post, length=g.width + 4 * post),
            # a goal line on the ground
            dict(shapeType=p.GEOM_BOX, halfExtents=[0.03, g.width / 2 + 1.0, 0.001])]
        self.goal_parts = [self._visual(pos=pos, orn=orn, rgbaColor=white, **shape)
                           for shape, (pos, orn) in zip(shapes, self._goal_parts(g.distance, 0.0))]

    def _build_frame(self) -> None:
        grey = [0.55, 0.57, 0.6, 1]
        top = HIP_HEIGHT + 0.36 + 0.06
        x = -0.45
        for y in (-0.65, 0.65):
            self._visual(p.GEOM_BOX, [x, y, top / 2], halfExtents=[0.04, 0.04, top / 2], rgbaColor=grey)
        self._visual(p.GEOM_BOX, [x, 0, top], halfExtents=[0.05, 0.7, 0.05], rgbaColor=grey)
        self._visual(p.GEOM_BOX, [x / 2, 0, top], halfExtents=[-x / 2 + 0.12, 0.06, 0.05],
                     rgbaColor=grey)

    # -- state ---------------------------------------------------------------
    def apply_drag(self, drag_kg_per_m: float, pos=None) -> None:
        """Air drag ``-c |v| v`` on the ball for the next step (a world-frame force at its centre).

        ``pos``: the ball's position as PyBullet last reported it, when the caller has it (the
        stepping loop queries it after every step); None: it is queried here.
        """
        c = self.client
        v = p.getBaseVelocity(self.ball, physicsClientId=c)[0]
        s = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        if s > 0.0:
            if pos is None:
                pos = p.getBasePositionAndOrientation(self.ball, physicsClientId=c)[0]
            k = -drag_kg_per_m * s
            p.applyExternalForce(self.ball, -1, [k * v[0], k * v[1], k * v[2]], pos, p.WORLD_FRAME,
                                 physicsClientId=c)

    def place_goal(self, distance: float, centre: float) -> None:
        """Move the goal frame (visual only) to the plane ``x = distance``, centred on ``y = centre``:
        the goal of a trial whose goal moves (:meth:`Task.goal_plane <kickctl.tasks.Task.goal_plane>`)."""
        for body, (pos, orn) in zip(self.goal_parts, self._goal_parts(distance, centre)):
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self.client)

    def set_step(self, dt: float) -> None:
        """Change the physics step (deterministic: part of the command sequence)."""
        p.setPhysicsEngineParameter(fixedTimeStep=float(dt), physicsClientId=self.client)

    def reset(self, q, qd, ball_pos, ball_vel, ball_omega) -> None:
        """Restore the initial state, then put the robot and ball where a trial starts."""
        c = self.client
        p.restoreState(self.initial_state, physicsClientId=c)
        for j in range(N_JOINTS):
            p.resetJointState(self.robot, j, float(q[j]), float(qd[j]), physicsClientId=c)
        p.resetBasePositionAndOrientation(self.ball, [float(v) for v in ball_pos], [0, 0, 0, 1],
                                          physicsClientId=c)
        p.resetBaseVelocity(self.ball, [float(v) for v in ball_vel], [float(v) for v in ball_omega],
                            physicsClientId=c)

    def pose(self, q, ball_pos) -> None:
        """Put the robot at joint angles ``q`` (at rest) and the ball at ``ball_pos``, for a picture."""
        c = self.client
        for j in range(N_JOINTS):
            p.resetJointState(self.robot, j, float(q[j]), 0.0, physicsClientId=c)
        p.resetBasePositionAndOrientation(self.ball, [float(v) for v in ball_pos], [0, 0, 0, 1],
                                          physicsClientId=c)

    def snapshot(self, width: int, height: int, view, projection) -> np.ndarray:
        """An offscreen picture (TinyRenderer, no display): RGB array of shape (height, width, 3).

        ``view`` and ``projection`` are PyBullet's 4x4 camera matrices
        (``computeViewMatrix...``, ``computeProjectionMatrix...``).
        """
        img = p.getCameraImage(width, height, view, projection, renderer=p.ER_TINY_RENDERER,
                               physicsClientId=self.client)
        return np.reshape(np.asarray(img[2], dtype=np.uint8), (height, width, 4))[:, :, :3]

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None
