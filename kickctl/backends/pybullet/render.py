"""Offscreen pictures of a kick: PNG frames and an animated GIF (TinyRenderer, no display).

The trial is run once with ``record=True``; each frame then poses the scene
from the record (the joints as measured up to the strike and as commanded after
it, the ball as sampled) and takes a picture (:meth:`Scene.snapshot
<kickctl.backends.pybullet.scene.Scene.snapshot>`). Only the backend's public
methods are used.
"""

from __future__ import annotations

import os

import numpy as np
import pybullet as p

from kickctl.backends.pybullet.robot import N_JOINTS

__all__ = ["render_kick", "render_setup", "camera"]


def camera(task, width: int, height: int):
    """View and projection matrices framing robot, ball and goal."""
    d = task.goal.distance
    if task.scene == "stand":
        target, dist, yaw, pitch = [1.3, 0.0, 0.45], 4.2, -58.0, -16.0
    else:
        target, dist, yaw, pitch = [3.8, 0.0, 0.8], 9.5, -60.0, -16.0
    target[0] = min(target[0], d)
    view = p.computeViewMatrixFromYawPitchRoll(target, dist, yaw, pitch, 0.0, 2)
    proj = p.computeProjectionMatrixFOV(50.0, width / height, 0.05, 60.0)
    return view, proj


def _snap(backend, width, height):
    return backend.scene.snapshot(width, height, *camera(backend.task, width, height))


def render_setup(backend, path: str, *, width: int = 480, height: int = 360) -> str:
    """A picture of the task's setup: robot at the start of the nominal kick, ball, goal."""
    from PIL import Image

    x0 = backend.demonstrations()[0].x0
    h = np.asarray(backend.h_space.nominal, float)
    t, q = backend.joint_trajectory(x0, h, rate_hz=100.0)
    ball = backend.ball_state(x0, backend.plan(x0, h).t_impact - 0.6)[0]   # 0.6 s before the strike
    backend.scene.pose(q[0], ball)
    Image.fromarray(_snap(backend, width, height)).save(path)
    return path


def render_kick(backend, x0, h, gif_path: str, *, frames_dir: str | None = None,
                width: int = 320, height: int = 240, fps: float = 25.0,
                lead: float = 0.6, tail: float = 0.3) -> list[str]:
    """Render one kick to an animated GIF (and PNG frames in ``frames_dir``).

    Parameters
    ----------
    lead : float
        Seconds shown before the strike (the rolling task's roll-in).
    tail : float
        Seconds shown after the ball reaches the goal plane.

    Returns
    -------
    list of str
        The written paths (the GIF first).
    """
    from PIL import Image

    x0 = backend.check_x0(x0)
    out = backend.trial(x0, h, record=True)
    if out.reason in ("out_of_range", "limits"):
        raise ValueError(f"cannot render a refused kick ({out.reason})")
    plan = backend.plan(x0, h)
    info = out.info
    bt, bpos = np.asarray(info["ball_t"]), np.asarray(info["ball_pos"])
    jt, jq = np.asarray(info["joint_t"]), np.asarray(info["joint_q"])
    t_hit = info["t_contact"] if info.get("t_contact") is not None else plan.t_impact
    t_a = max(0.0, t_hit - lead)
    t_cross = info.get("t_cross")
    t_b = (t_cross if t_cross is not None else bt[-1]) + tail
    times = np.arange(t_a, t_b + 1e-9, 1.0 / fps)
    paths = []
    frames = []
    if frames_dir:
        os.makedirs(frames_dir, exist_ok=True)
    for i, tf in enumerate(times):
        if tf <= jt[-1]:
            q = np.array([np.interp(tf, jt, jq[:, j]) for j in range(N_JOINTS)])
        else:
            q = plan.q(tf)
        if tf < bt[0]:       # before the record starts: the roll-in (or the ball at rest)
            ball = backend.ball_state(x0, tf)[0]
        else:
            ball = [np.interp(min(tf, bt[-1]), bt, bpos[:, k]) for k in range(3)]
        backend.scene.pose(q, ball)
        img = Image.fromarray(_snap(backend, width, height))
        frames.append(img.convert("P", palette=Image.ADAPTIVE, colors=128))
        if frames_dir:
            fp = os.path.join(frames_dir, f"frame_{i:04d}.png")
            img.save(fp)
            paths.append(fp)
    frames[0].save(gif_path, save_all=True, append_images=frames[1:],
                   duration=int(round(1000.0 / fps)), loop=0, optimize=True)
    return [gif_path] + paths
