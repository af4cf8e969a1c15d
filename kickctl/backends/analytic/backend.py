"""The analytic backend: one closed-form kick model, run forward (a trial) and inverted (its demonstrations).

:class:`AnalyticBackend` kicks with its ``_kick``, and :meth:`~AnalyticBackend.solve` inverts that
same function by Newton's method for the demonstrations. The model, its parameters ``h`` and its
noise are described in :mod:`kickctl.backends.analytic`; the ball's flight after launch is
:mod:`kickctl.backends.analytic.flight`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from kickctl.backends.analytic.flight import FLIGHT_STEPS, fly_to_plane
from kickctl.backends.contract import Backend, Demonstration, ParameterSpace, Reach, TrialOutcome
from kickctl.backends.physics import AIR_DENSITY, GRAVITY, drag_per_m
from kickctl.tasks import Component, Task

__all__ = ["AnalyticBackend", "KickConstants", "DEMO_LAUNCH_VELOCITY", "REACH"]

#: rolling task: the launch velocity (m/s) shared by the demonstrations (stage 1 of the paper);
#: it crosses the goal plane about 2 cm above the goal centre
DEMO_LAUNCH_VELOCITY = (16.0, 0.0, 5.0)


@dataclass(frozen=True)
class KickConstants:
    """Physical constants of the kick model (see :mod:`kickctl.backends.analytic`)."""

    foot_radius: float = 0.5            #: curvature radius of the striking face (m)
    foot_half_width: float = 0.07       #: half-width of the striking face (m)
    foot_mass: float = 2.5              #: effective mass of the foot at the sweet spot (kg)
    foot_gyration: float = 0.06         #: radius of gyration of the foot about the sweet spot (m)
    restitution: float = 0.75           #: ball-foot coefficient of restitution
    grip: float = 0.4                   #: fraction of relative tangential velocity removed (sticking shell: 2/5)
    rolling_deceleration: float = 0.35  #: ball rolling on the ground (m/s^2)
    landing_retention: float = 0.7      #: fraction of horizontal speed kept on landing
    stand_height: float = 0.16          #: ball centre height on the stand (m)
    yaw_timing: float = 0.01            #: rolling: timing shift per rad of yaw (s/rad), x coupling
    yaw_height: float = 0.02            #: stand: impact height shift per rad of yaw (m/rad), x coupling


# ---------------------------------------------------------------------------
# Per-task parameterisation
# ---------------------------------------------------------------------------

#: The goals the model supports, per scene (see :class:`~kickctl.backends.contract.Reach`), from
#: ``python -m kickctl.backends.pybullet.calibrate --reach --analytic`` (x0 at the corners and
#: the centre of the x0 box, 20 points of the goal mouth one ball radius inside it).
REACH = {
    "rolling": Reach((5.0, 13.0), 7.32, 2.44,
                     "share of (x0, goal point) pairs kicked to within 0.1 m: 100% at 5-9 m, 96% at 12 m, 91% "
                     "at 13 m (fast balls from behind aimed at the top corners); at most the FIFA goal"),
    "stand": Reach((2.0, 5.0), 2.0, 1.0, "every goal point kicked to within 0.01 m from 2 m to 5 m; at most 2 m x 1 m"),
}

_ROLLING_H = ParameterSpace(
    components=(
        Component("timing", "s", -0.02, 0.04,
                  "foot's arrival at the kick spot minus the ball's (late > 0)"),
        Component("swing_speed", "m/s", 6.0, 16.0, "speed of the foot's sweet spot at impact"),
        Component("yaw", "rad", -0.8, 0.8, "swing direction from +x toward +y"),
        Component("loft", "rad", -0.1, 0.6, "swing direction's elevation above the ground"),
    ),
    nominal=(0.011, 11.0, -0.095, 0.30),
)

_STAND_H = ParameterSpace(
    components=(
        Component("impact_height", "m", -0.1, 0.1,
                  "height of the foot's sweet spot above the ball's centre at impact"),
        Component("swing_speed", "m/s", 3.5, 7.0, "speed of the foot's sweet spot at impact"),
        Component("yaw", "rad", -0.5, 0.5, "swing direction from +x toward +y"),
        Component("loft", "rad", -0.1, 0.7, "swing direction's elevation above the ground"),
    ),
    nominal=(0.0, 5.5, 0.0, 0.33),
)


class AnalyticBackend(Backend):
    """Closed-form kick with drag-integrated flight, for the rolling and stand tasks.

    Parameters
    ----------
    task : Task
        ``kickctl.tasks.ROLLING`` or ``kickctl.tasks.STAND``.
    noise : float
        Std (m) of the measurement noise on the reported crossing; the launch
        velocity gets a proportional noise of ``noise / goal distance`` (see
        :mod:`kickctl.backends.analytic`). Drawn only from the ``rng`` given to :meth:`trial`.
    outlier_rate : float
        Probability that a reported crossing is off by one ball diameter.
    coupling : float
        Scale of the explicit yaw -> timing (rolling) / impact height (stand) coupling.
    drag_coefficient : float
        Air drag coefficient of the ball (0 switches drag off).
    flight_steps : int
        RK4 steps of the flight.
    """

    name = "analytic"

    def __init__(self, task: Task, *, noise: float = 0.0, outlier_rate: float = 0.0,
                 coupling: float = 1.0, drag_coefficient: float = 0.25,
                 flight_steps: int = FLIGHT_STEPS):
        super().__init__(task)
        if task.scene == "rolling":
            self._h = _ROLLING_H
        elif task.scene == "stand":
            self._h = _STAND_H
        else:
            raise ValueError(f"the analytic backend has no model of task {task.name!r}")
        for label, value in (("noise", noise), ("outlier_rate", outlier_rate),
                             ("drag_coefficient", drag_coefficient)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{label} must be a finite number >= 0 (got {value})")
        if outlier_rate > 1:
            raise ValueError(f"outlier_rate must be <= 1 (got {outlier_rate})")
        if not math.isfinite(coupling):
            raise ValueError(f"coupling must be finite (got {coupling})")
        if int(flight_steps) != flight_steps or flight_steps < 1:
            raise ValueError(f"flight_steps must be a positive integer (got {flight_steps})")
        self.noise = float(noise)
        self.outlier_rate = float(outlier_rate)
        self.coupling = float(coupling)
        self.drag_coefficient = float(drag_coefficient)
        self.flight_steps = int(flight_steps)
        self.constants = KickConstants()
        self.k = drag_per_m(task.ball_radius, task.ball_mass, self.drag_coefficient)
        self._rolling = task.scene == "rolling"

    # -- protocol ----------------------------------------------------------
    @property
    def h_space(self) -> ParameterSpace:
        return self._h

    # Feasibility: the model has no robot, so no joint limits and nothing that refuses a kick
    # before it moves; every h inside h_space is executed (the default
    # :meth:`~kickctl.backends.contract.Backend.feasibility`). A kick that misses the ball or never
    # reaches the goal plane is the world's answer ("missed", "no_crossing"), known only by kicking.

    @property
    def reach(self) -> Reach:
        """:data:`REACH` of the task's scene."""
        return REACH[self.task.scene]

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        c = self.constants
        d.update({
            "model": "sphere-cap foot, restitution impulse, RK4 flight with quadratic drag",
            "noise": self.noise,
            "outlier_rate": self.outlier_rate,
            "coupling": self.coupling,
            "drag_coefficient": self.drag_coefficient,
            "drag_constant": self.k,
            "air_density": AIR_DENSITY,
            "gravity": GRAVITY,
            "flight_steps": self.flight_steps,
            "bounce": "none: a landed ball rolls on along the ground",
            "constants": {f: getattr(c, f) for f in c.__dataclass_fields__},
            "demo_launch_velocity": list(self.demo_launch_velocity()) if self._rolling else None,
        })
        return d

    def _trial(self, x0, h, rng, record) -> TrialOutcome:
        """Execute one kick (see :mod:`kickctl.backends.analytic` for the model)."""
        x0 = x0.tolist()
        h = h.tolist()
        reason, launch, crossing, info = self._kick(x0, h, record)
        if reason is not None:
            return TrialOutcome(feasible=False, contact=reason != "missed", reason=reason,
                                launch_velocity=np.array(launch if launch else (np.nan,) * 3),
                                info=info)
        vx, vy, vz = launch
        y, zc = crossing
        if rng is not None and (self.noise > 0.0 or self.outlier_rate > 0.0):
            if self.noise > 0.0:
                ey, ez = rng.normal(0.0, self.noise, 2)
                y += float(ey)
                zc += float(ez)
                sv = self.noise / self.task.goal_plane(x0)[0] * math.sqrt(vx * vx + vy * vy + vz * vz)
                ex, ey, ez = rng.normal(0.0, sv, 3)
                vx, vy, vz = vx + float(ex), vy + float(ey), vz + float(ez)
            if self.outlier_rate > 0.0 and rng.random() < self.outlier_rate:
                phi = 2.0 * math.pi * rng.random()
                dia = 2.0 * self.task.ball_radius
                y += dia * math.cos(phi)
                zc += dia * math.sin(phi)
                info["outlier"] = True
        return TrialOutcome(
            feasible=True,
            launch_velocity=np.array((vx, vy, vz)),
            crossing=np.array((y, zc)),
            contact=True,
            reached_plane=True,
            in_goal=self.task.goal.contains(y, zc),
            info=info,
        )

    # -- the model -----------------------------------------------------------
    def _kick(self, x0, h, record: bool):
        """Noise-free kick: (reason, launch velocity, crossing, info).

        ``reason`` is None for a feasible kick, else "missed" (launch and
        crossing None) or "no_crossing" (crossing None).
        """
        c = self.constants
        r = self.task.ball_radius
        if self._rolling:
            tau, speed, yaw, loft = h
            s, ang = x0[0], x0[1]  # every rolling task's x0 starts (speed, angle)
            bvx, bvy = -s * math.sin(ang), s * math.cos(ang)
            bz = r
            zeta = 0.0
            tau += self.coupling * c.yaw_timing * yaw
        else:
            zeta, speed, yaw, loft = h
            bvx = bvy = 0.0
            bz = c.stand_height
            tau = 0.0
            zeta += self.coupling * c.yaw_height * yaw
        cl = math.cos(loft)
        dx, dy, dz = cl * math.cos(yaw), cl * math.sin(yaw), math.sin(loft)
        rf = c.foot_radius
        rho = r + rf
        # relative position of ball centre and face-sphere centre: p + w u, u = time after t_b
        # ball: (0, 0, bz) + vb u ; sweet spot: (0, 0, bz + zeta) + S d (u - tau) ; sphere centre = sweet spot - rf d
        px = (rf + speed * tau) * dx
        py = (rf + speed * tau) * dy
        pz = (rf + speed * tau) * dz - zeta
        wx, wy, wz = bvx - speed * dx, bvy - speed * dy, -speed * dz
        ww = wx * wx + wy * wy + wz * wz
        pw = px * wx + py * wy + pz * wz
        pp = px * px + py * py + pz * pz
        disc = pw * pw - ww * (pp - rho * rho)
        if disc < 0.0 or ww == 0.0:
            return "missed", None, None, {}
        u = (-pw - math.sqrt(disc)) / ww
        nx, ny, nz = (px + wx * u) / rho, (py + wy * u) / rho, (pz + wz * u) / rho
        cos_phi = nx * dx + ny * dy + nz * dz
        # |n x d|, not sqrt(1 - cos^2): a central hit (phi = 0) gives 0 to rounding instead of
        # the 2^-27 that sqrt of 1 - cos^2's last-bit error makes of it
        sin_phi = math.sqrt((ny * dz - nz * dy) ** 2 + (nz * dx - nx * dz) ** 2 + (nx * dy - ny * dx) ** 2)
        delta = rf * sin_phi  # contact point's distance from the sweet spot
        # signed offsets on the face (left, up): the normal's components along
        # the face's lateral axis (-sin yaw, cos yaw, 0) and its upward axis
        lateral = rf * (ny * math.cos(yaw) - nx * math.sin(yaw))
        vertical = rf * (nz * cl - (nx * math.cos(yaw) + ny * math.sin(yaw)) * dz)
        info = {"contact_offset": delta, "contact_lateral": lateral, "contact_vertical": vertical,
                "contact_time": u}
        if cos_phi <= 0.0 or delta > c.foot_half_width:
            return "missed", None, None, info
        # impulse
        m = self.task.ball_mass
        m_eff = c.foot_mass / (1.0 + (delta / c.foot_gyration) ** 2)
        mu = m_eff / (m_eff + m)
        ux, uy, uz = speed * dx, speed * dy, speed * dz
        rvx, rvy, rvz = bvx - ux, bvy - uy, -uz          # ball relative to foot
        vn = -(rvx * nx + rvy * ny + rvz * nz)           # approach speed along n (> 0)
        tx, ty, tz = rvx + vn * nx, rvy + vn * ny, rvz + vn * nz  # tangential relative velocity
        j = (1.0 + c.restitution) * mu * vn
        g = c.grip
        vx = bvx + j * nx - g * tx
        vy = bvy + j * ny - g * ty
        vz = max(0.0, j * nz - g * tz)
        # flight from the ball's position at contact, to the goal plane in the kicker's frame
        pos = (bvx * u, bvy * u, bz)
        samples = [] if record else None
        plane, offset = self.task.goal_plane(x0)
        fl = fly_to_plane(pos, (vx, vy, vz), plane, self.k, r,
                          rolling_deceleration=c.rolling_deceleration,
                          landing_retention=c.landing_retention,
                          steps=self.flight_steps, samples=samples)
        info["launch_position"] = list(pos)
        if record:
            info.update(self._record(pos, (bvx, bvy), u, samples))
        if fl is None:
            return "no_crossing", (vx, vy, vz), None, info
        y, z, t, landed = fl
        if offset:
            y += offset  # the crossing in the world frame (a kick spot along the ball's path)
        info["flight_time"] = t
        info["landed"] = landed
        return None, (vx, vy, vz), (y, z), info

    def _record(self, pos, ball_velocity, u, samples):
        """``ball_t`` (s; 0 = the ball at the kick spot) and ``ball_pos`` (n, 3):
        the last 0.5 s of the roll-in (rolling task; the stand's ball rests),
        then the flight (and roll) to the goal plane."""
        pts = []
        bvx, bvy = ball_velocity
        s = math.hypot(bvx, bvy)
        a = self.constants.rolling_deceleration if s > 0 else 0.0
        ex, ey = (bvx / s, bvy / s) if s > 0 else (0.0, 0.0)
        for i in range(10, 0, -1):
            dt = 0.05 * i  # time before contact; the ball was faster then
            back = s * dt + 0.5 * a * dt * dt
            pts.append((u - dt, pos[0] - ex * back, pos[1] - ey * back, pos[2]))
        for t, x, y, z in samples:
            if u + t > pts[-1][0]:  # a ball landing at once repeats its launch point
                pts.append((u + t, x, y, z))
        arr = np.array(pts, dtype=float)
        return {"ball_t": arr[:, 0], "ball_pos": arr[:, 1:]}

    # -- demonstrations --------------------------------------------------------
    def demo_launch_velocity(self) -> tuple[float, float, float]:
        """The rolling demonstrations' common launch velocity (m/s).

        :data:`DEMO_LAUNCH_VELOCITY`, a round vector that sends the ball close
        to the goal centre, so a regimen's stage-1 target can be written down
        exactly (``vx: 16.0, vy: 0.0, vz: 5.0``).
        """
        if not self._rolling:
            raise ValueError("only the rolling task has a common demonstration launch velocity")
        return DEMO_LAUNCH_VELOCITY

    def demonstrations(self) -> list[Demonstration]:
        """Working kicks, derived for the task's ranges (a regimen's narrowed ones too): rolling,
        five speeds evenly over the speed range (1, 1.75, 2.5, 3.25 and 4 m/s for the task's own)
        at angle 0 (or the angle of the range nearest it), all launched along
        :meth:`demo_launch_velocity`, each struck on the sweet spot (at the reference distance
        and kick spot, or the nearest inside the ranges), then, for a task whose goal moves, a
        kick into the goal's centre at each of
        :meth:`Task.goal_demonstration_x0 <kickctl.tasks.Task.goal_demonstration_x0>`;
        stand, four kicks near the goal centre."""
        demos = []
        task = self.task
        if self._rolling:
            v = self.demo_launch_velocity()
            c = task.component("speed")
            for f in (0.0, 0.25, 0.5, 0.75, 1.0):
                s = c.low + f * (c.high - c.low)
                x0 = task.x0_inside(speed=s, angle=0.0)
                h = self.solve(x0, launch=v)
                demos.append(Demonstration(x0=x0, h=h, note=f"speed {s} m/s, angle {x0[1]:g}, launch {v}"))
            centre = (0.0, task.goal.height / 2)
            for x0 in task.goal_demonstration_x0():
                h = self.solve(x0, crossing=centre, free=(1, 2, 3))
                demos.append(Demonstration(x0=x0, h=h, note=f"x0 {x0} into the goal's centre {centre}"))
        else:
            gz = self.task.goal.height / 2
            for y, z in ((0.0, gz), (-0.3, gz), (0.3, gz), (0.0, gz + 0.2)):
                h = self.solve((), crossing=(y, z))
                demos.append(Demonstration(x0=(), h=h, note=f"aimed at y={y} m, z={z} m"))
        return demos

    # -- inverse model (an oracle for demonstrations and research) -------------
    def solve(self, x0, *, launch=None, crossing=None, free=None, h0=None,
              iterations: int = 40, tol: float = 1e-9) -> tuple[float, ...]:
        """An ``h`` that gives a wanted launch velocity or crossing, by Newton's method.

        Parameters
        ----------
        x0 : sequence of float
            Initial conditions.
        launch : sequence of 3 floats, optional
            Wanted launch velocity (m/s). The rolling task also asks for the
            hit to be on the sweet spot sideways (a fourth equation).
        crossing : sequence of 2 floats, optional
            Wanted goal-plane crossing ``(y, z)`` (m). Exactly one of
            ``launch`` and ``crossing`` must be given.
        free : sequence of int, optional
            Indices of the h components solved for (the others stay at
            ``h0``); default all four for ``launch``, yaw and loft for
            ``crossing``.
        h0 : sequence of float, optional
            Starting point; default the nominal h.
        iterations, tol : int, float
            Newton iterations at most; convergence when every residual is
            below ``tol`` (m/s or m).

        Returns
        -------
        tuple of float
            The solution, inside :attr:`h_space`.

        Raises
        ------
        RuntimeError
            If the iteration leaves the feasible region or does not converge.
        """
        if (launch is None) == (crossing is None):
            raise ValueError("give exactly one of launch= and crossing=")
        target = ("launch", np.asarray(launch, float)) if launch is not None else \
            ("crossing", np.asarray(crossing, float))
        if free is None:
            free = (0, 1, 2, 3) if launch is not None else (2, 3)
        free = list(free)
        h = np.array(self._h.nominal if h0 is None else h0, dtype=float)
        lo, hi = self._h.low, self._h.high
        x0 = [float(v) for v in x0]
        for _ in range(iterations):
            r0 = self._residual(x0, h, target)
            if r0 is None:
                raise RuntimeError(f"solve left the feasible region at h={h.tolist()}")
            if np.max(np.abs(r0)) < tol:
                return tuple(float(v) for v in h)
            jac = np.empty((len(r0), len(free)))
            for col, i in enumerate(free):
                step = 1e-6 * (hi[i] - lo[i])
                hp = h.copy()
                hp[i] += step if hp[i] + step <= hi[i] else -step
                rp = self._residual(x0, hp, target)
                if rp is None:
                    raise RuntimeError(f"solve reached the edge of the feasible region at h={h.tolist()}")
                jac[:, col] = (rp - r0) / (hp[i] - h[i])
            h[free] += np.linalg.lstsq(jac, -r0, rcond=None)[0]
            h = np.clip(h, lo, hi)
        raise RuntimeError(f"solve did not converge in {iterations} iterations (h={h.tolist()})")

    def _residual(self, x0, h, target):
        kind, want = target
        reason, launch, crossing, info = self._kick(x0, [float(v) for v in h], False)
        if reason is not None:
            return None
        if kind == "crossing":
            return np.array(crossing) - want
        out = np.array(launch) - want
        if self._rolling:  # and the contact point's sideways offset on the face
            out = np.append(out, info["contact_lateral"])
        return out
