"""A closed-form toy cell: protocol, envelope and fit tests without PyBullet.

:class:`ToyGenerator` maps ``h = (yaw, loft)`` to a 0.4 s minimum-jerk move of
joints 1 and 2 away from :data:`HOME` (it starts and ends at rest).
:class:`ToyWorld` follows a commanded trajectory exactly and launches the ball
from rest at ``T_KICK`` with a velocity that depends only on the final pose
(:func:`toy_velocity`), on a drag-free arc, so its crossing has a closed form
(:func:`toy_crossing`). Nothing here is physics; it is ground truth for tests.
"""
import math
import numpy as np
from kickctl.backends.contract import Demonstration, ParameterSpace
from kickctl.backends.hardware.emulator import World
from kickctl.backends.limits import JointLimits
from kickctl.backends.physics import GRAVITY
from kickctl.tasks import Component

HOME = np.array([0.0, 0.3, 0.0, -0.6, 0.0, 0.3, 0.0])
REST = np.array([0.0, 0.0, 0.2])
T_KICK = 0.3


def quintic(s):
    return 10 * s**3 - 15 * s**4 + 6 * s**5


__all__ = ["HOME", "REST", "T_KICK", "ToyGenerator", "ToyWorld", "toy_velocity", "toy_crossing"]


class ToyGenerator:
    """h = (yaw, loft): a 0.4 s minimum-jerk move of joints 0 and 1 from HOME."""
    h_space = ParameterSpace((Component("yaw", "rad", -0.3, 0.3), Component("loft", "rad", -0.3, 0.3)), (0.0, 0.0))

    def demonstrations(self):
        return [Demonstration((), (0.0, 0.0)), Demonstration((), (0.1, 0.05)), Demonstration((), (-0.1, 0.1))]

    def joint_trajectory(self, x0, h, rate_hz=1000.0):
        n = int(round(0.4 * rate_hz)) + 1
        t = np.arange(n) / rate_hz
        s = quintic(t / t[-1])
        A = np.zeros(7); A[0], A[1] = h[0], h[1]
        return t, HOME + np.outer(s, A)

    def close(self):
        pass

    def foot_position(self, q):
        return np.array([0.3 * math.sin(q[1]), 0.3 * math.sin(q[0]), 0.5 + 0.1 * math.cos(q[1])])


def toy_velocity(q_end):
    d = np.asarray(q_end) - HOME
    return np.array([6.0, 4.0 * d[0], 3.0 + 3.0 * d[1]])


def toy_crossing(q_end, D=3.0):
    v = toy_velocity(q_end)
    tc = (D - REST[0]) / v[0]
    return np.array([REST[1] + v[1] * tc, REST[2] + v[2] * tc - 0.5 * GRAVITY * tc**2])


class ToyWorld(World):
    name = "toy"
    limits = JointLimits(tuple(f"j{i}" for i in range(7)), np.full(7, -2.9), np.full(7, 2.9), np.full(7, 3.0),
                         np.full(7, 50.0), np.full(7, 2000.0), source="toy cell")
    home_q = HOME
    tracker_window = 1.0

    def __init__(self):
        self.executed = []

    def execute(self, t, q):
        self.executed.append((np.array(t), np.array(q)))
        v = toy_velocity(q[-1])
        bt = np.arange(0, T_KICK + 1.0, 0.001)
        tau = np.clip(bt - T_KICK, 0, None)
        bp = REST + np.outer(tau, v) + np.outer(0.5 * tau**2, [0, 0, -GRAVITY])
        return {"ball_t": bt, "ball_pos": bp, "joint_t": t, "joint_q": q,
                "truth": {"crossing": toy_crossing(q[-1]).tolist()}}
