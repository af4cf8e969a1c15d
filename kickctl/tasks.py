"""Condition spaces, goal geometry and error metrics of the kicking tasks.

A *task* fixes what a trial's initial conditions ``x0`` and final conditions
``xf`` mean, independent of the backend that executes it. Each task is played
in one of two *scenes* (:attr:`Task.scene`): ``rolling`` (a ball rolled at the
robot, a FIFA goal) and ``stand`` (a ball on a stand, a small goal). The
registry :data:`TASKS` holds the 4-D rolling task, the stand task and two
harder rolling tasks:

* ``rolling-5d``: the rolling task with the goal distance drawn per goal, as a
  third x0 component ``distance`` (6-12 m);
* ``rolling-6d``: ``rolling-5d`` and the kick spot along the ball's path, a
  fourth x0 component ``spot`` (-0.5..0.5 m; see below).

A regimen may move or resize its task's goal and narrow its x0 ranges
(:meth:`Task.with_goal`, :meth:`Task.with_ranges`); :func:`task_of` is the one
place that applies them.

Frames and conventions (shared by every backend)
-------------------------------------------------
* World frame: ``x`` points from the kick spot to the goal, ``z`` up, ``y`` to
  the robot's left. The kick spot (where the ball is struck) is at the origin
  of the ground plane.
* Goal plane: the vertical plane ``x = goal.distance``. A crossing point is
  ``(y, z)``: ``y`` lateral offset from the goal's centre line, ``z`` height
  above the ground. The goal mouth spans ``|y| <= width / 2``,
  ``0 <= z <= height``.
* Rolling task initial conditions: ``speed`` is the ball's ground speed (m/s)
  when it reaches the kick spot's neighbourhood (the backend rolls it in from
  further out so that it arrives with this speed); ``angle`` (rad) is the
  direction of travel, measured from ``+y`` toward ``-x``: at ``angle = 0`` the
  ball rolls across in front of the robot from its right to its left, at
  ``+pi/4`` it comes partly from the goal side, at ``-pi/4`` partly from behind.
* Goal distance (rolling-5d, rolling-6d): the goal plane is ``x = distance``
  for that trial; ``goal.distance`` is then the reference distance (9 m) that
  the demonstrations aim at.
* Kick spot (rolling-6d): the robot takes the ball ``spot`` metres along its
  path from the reference kick spot, i.e. at world ``spot * (-sin angle,
  cos angle)`` (it stands there). In the kicker's frame, whose origin is the
  spot, the ball arrives exactly as at the reference spot and the goal has
  moved: its plane is at ``distance + spot * sin(angle)`` and its centre line
  at ``y = -spot * cos(angle)`` (:meth:`Task.goal_plane`). Crossings are
  reported in the world frame.
* Final conditions, in this order: the launch velocity ``vx, vy, vz`` (m/s,
  the ball's velocity just after it leaves the foot) and the goal-plane
  crossing ``y, z`` (m). Stages 1 and 2 of the paper are judged on the launch
  velocity (tolerances in m/s), stages 3 and 4 on the crossing (metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

__all__ = ["Component", "Goal", "Task", "TASKS", "get_task", "task_of", "ROLLING", "STAND", "ROLLING_5D",
           "ROLLING_6D"]


@dataclass(frozen=True)
class Component:
    """One named, bounded component of a condition or parameter vector."""

    name: str
    unit: str
    low: float
    high: float
    doc: str = ""

    @property
    def span(self) -> float:
        return self.high - self.low

    def contains(self, value: float) -> bool:
        return self.low <= value <= self.high


@dataclass(frozen=True)
class Goal:
    """A goal mouth standing on the ground in the plane ``x = distance``."""

    distance: float
    width: float
    height: float

    def contains(self, y: float, z: float) -> bool:
        return abs(y) <= self.width / 2 and 0.0 <= z <= self.height

    @property
    def y_range(self) -> tuple[float, float]:
        return (-self.width / 2, self.width / 2)

    @property
    def z_range(self) -> tuple[float, float]:
        return (0.0, self.height)


#: x0 components that move the goal plane (see the module docstring)
GOAL_COMPONENTS = ("distance", "spot")


@dataclass(frozen=True)
class Task:
    """A kicking task: its condition spaces, its goal and the scene it is played in."""

    name: str
    doc: str
    x0: tuple[Component, ...]
    xf: tuple[Component, ...]
    goal: Goal
    ball_radius: float
    ball_mass: float
    scene: str
    """The world the backends build for it: ``"rolling"`` or ``"stand"``."""

    # -- names and indices ------------------------------------------------
    @property
    def x0_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.x0)

    @property
    def xf_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.xf)

    def component(self, name: str) -> Component:
        for c in self.x0 + self.xf:
            if c.name == name:
                return c
        raise KeyError(f"task {self.name!r} has no condition component {name!r}; "
                       f"it has {', '.join(self.x0_names + self.xf_names)}")

    def x0_index(self, names) -> list[int]:
        return [self.x0_names.index(n) for n in names]

    def error_unit(self, names) -> str:
        """The unit of a stage's error over the xf components ``names`` (Euclidean over them, in their
        physical units): their common unit, or ``mixed units`` when they differ."""
        units = {self.component(n).unit for n in names}
        return units.pop() if len(units) == 1 else "mixed units"

    def xf_index(self, names) -> list[int]:
        return [self.xf_names.index(n) for n in names]

    # -- normalisation ----------------------------------------------------
    def x0_scale(self) -> np.ndarray:
        return np.array([c.span for c in self.x0], dtype=float)

    def xf_scale(self) -> np.ndarray:
        return np.array([c.span for c in self.xf], dtype=float)

    # -- the goal -----------------------------------------------------------
    @property
    def draws_goal(self) -> bool:
        """Whether the goal plane depends on ``x0`` (a ``distance`` or ``spot`` component)."""
        return any(n in GOAL_COMPONENTS for n in self.x0_names)

    def goal_plane(self, x0) -> tuple[float, float]:
        """The goal plane for initial conditions ``x0``, in the kicker's frame.

        Returns
        -------
        distance : float
            The plane's ``x`` (m) from the kick spot: ``goal.distance``, or the
            ``distance`` component, plus ``spot * sin(angle)`` for a kick spot
            moved along the ball's path.
        offset : float
            What to add to a crossing's ``y`` in the kicker's frame to get it
            in the world frame: ``spot * cos(angle)`` (0 without a spot).
        """
        names = self.x0_names
        distance = float(x0[names.index("distance")]) if "distance" in names else self.goal.distance
        if "spot" not in names:
            return distance, 0.0
        px, py = self.kick_spot(x0)
        return distance - px, py

    def kick_spot(self, x0) -> tuple[float, float]:
        """World ``(x, y)`` (m) where the ball is struck: the origin, or ``spot`` metres along
        the ball's path ``(-sin angle, cos angle)``."""
        names = self.x0_names
        if "spot" not in names:
            return 0.0, 0.0
        spot, angle = float(x0[names.index("spot")]), float(x0[names.index("angle")])
        return -spot * math.sin(angle), spot * math.cos(angle)

    def plane_range(self) -> tuple[float, float]:
        """The nearest and farthest goal plane (m) over the x0 ranges (see :meth:`goal_plane`)."""
        if "distance" not in self.x0_names:
            lo = hi = self.goal.distance
        else:
            c = self.component("distance")
            lo, hi = c.low, c.high
        if "spot" in self.x0_names:
            s, a = self.component("spot"), self.component("angle")
            reach = max(abs(s.low), abs(s.high)) * max(abs(math.sin(a.low)), abs(math.sin(a.high)))
            lo, hi = lo - reach, hi + reach
        return lo, hi

    def x0_at(self, **values: float) -> tuple[float, ...]:
        """An ``x0`` from its components by name; ``distance`` defaults to the goal's
        distance and ``spot`` to 0 (the reference kick spot), the others must be given."""
        defaults = {"distance": self.goal.distance, "spot": 0.0}
        unknown = set(values) - set(self.x0_names)
        if unknown:
            raise KeyError(f"task {self.name!r} has no x0 component {', '.join(sorted(unknown))}")
        return tuple(float(values[n] if n in values else defaults[n]) for n in self.x0_names)

    def x0_inside(self, **values: float) -> tuple[float, ...]:
        """:meth:`x0_at`, each component then moved to the nearest value inside its range: the
        reference conditions of the demonstrations (2.5 m/s, angle 0, the goal's distance, the
        reference spot) as near as a regimen's narrowed ranges allow (unchanged for the task's own)."""
        return tuple(min(max(v, c.low), c.high) for v, c in zip(self.x0_at(**values), self.x0))

    def goal_demonstration_x0(self) -> list[tuple[float, ...]]:
        """Where a task whose goal moves adds demonstrations (aimed at the goal's centre):
        a 2.5 m/s ball at angle 0 at each end of the ``distance`` range, then at each end of
        the ``spot`` range (at the reference distance), each inside the ranges
        (:meth:`x0_inside`). Empty for a task whose goal stands still."""
        out = []
        for name in GOAL_COMPONENTS:
            if name in self.x0_names:
                c = self.component(name)
                out += [self.x0_inside(speed=2.5, angle=0.0, **{name: v}) for v in (c.low, c.high)]
        return out

    # -- what a regimen may change ---------------------------------------------
    def with_goal(self, distance: float | None = None, width: float | None = None,
                  height: float | None = None) -> "Task":
        """This task with its goal moved or resized; the ``y`` and ``z`` ranges follow the
        goal mouth (``|y| <= width / 2``, ``0 <= z <= height``).

        Components not given keep their value; the launch-velocity ranges stay as
        they are (they cover what the robot can launch, wherever the goal is).

        Raises
        ------
        ValueError
            For a size that is not a positive, finite number, or a distance for a
            task that draws its goal distance per goal (its ``distance`` component).
        """
        g = self.goal
        for label, v in (("distance", distance), ("width", width), ("height", height)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"goal {label} must be a finite number > 0 (got {v})")
        if distance is not None and "distance" in self.x0_names:
            raise ValueError(f"task {self.name!r} draws its goal distance per goal (x0 component 'distance'); "
                             "narrow that range instead")
        new = Goal(g.distance if distance is None else float(distance), g.width if width is None else float(width),
                   g.height if height is None else float(height))
        if new == g:
            return self
        xf = tuple(replace(c, low=-new.width / 2, high=new.width / 2) if c.name == "y" and new.width != g.width
                   else replace(c, low=0.0, high=new.height) if c.name == "z" and new.height != g.height
                   else c for c in self.xf)
        return replace(self, goal=new, xf=xf)

    def with_ranges(self, ranges: Mapping[str, tuple[float, float]]) -> "Task":
        """This task with x0 ranges narrowed to ``{name: (low, high)}``.

        Raises
        ------
        ValueError
            For a name that is not an x0 component, or an interval that is empty or
            not inside the component's range.
        """
        if not ranges:
            return self
        for name, (lo, hi) in ranges.items():
            if name not in self.x0_names:
                raise ValueError(f"task {self.name!r} has no x0 component {name!r} to narrow "
                                 f"(its x0 components: {', '.join(self.x0_names) or 'none'})")
            c = self.component(name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi and c.contains(lo) and c.contains(hi)):
                raise ValueError(f"{name}: a narrowed range must be an interval inside [{c.low:g}, {c.high:g}] "
                                 f"{c.unit} (got [{lo:g}, {hi:g}])")
        x0 = tuple(replace(c, low=float(ranges[c.name][0]), high=float(ranges[c.name][1])) if c.name in ranges
                   else c for c in self.x0)
        return replace(self, x0=x0)

    # -- error metric -----------------------------------------------------
    def goal_error(self, xf: np.ndarray, xf_target: np.ndarray) -> float:
        """Distance in the goal plane (m) between achieved and wanted crossing."""
        iy, iz = self.xf_index(("y", "z"))
        return float(math.hypot(xf[iy] - xf_target[iy], xf[iz] - xf_target[iz]))

    def miss_error(self, goal):
        """The error (m) a miss aimed at goal point ``goal`` (y, z) is scored with: the distance
        from the goal point to the farthest corner of the goal mouth, so that a miss is at least
        as bad as the worst kick into the goal (see :meth:`TrialOutcome.score
        <kickctl.backends.contract.TrialOutcome.score>`).

        ``goal`` may be an array of goal points, shape ``(..., 2)``: the result is then an array
        of shape ``(...)``; for one goal point it is a float.
        """
        corners = np.array([(sy * self.goal.width / 2, z) for sy in (-1, 1) for z in (0, self.goal.height)])
        g = np.asarray(goal, dtype=float)
        far = np.max(np.hypot(corners[:, 0] - g[..., 0, None], corners[:, 1] - g[..., 1, None]), axis=-1)
        return float(far) if far.ndim == 0 else far


# Launch-velocity ranges cover what the backends' parameter boxes produce (measured
# over them: PyBullet rolling vy -7.9..10.1, vz -0.4..10.0 m/s); they scale distances.
_LAUNCH = (
    Component("vx", "m/s", 0.0, 25.0, "launch velocity toward the goal"),
    Component("vy", "m/s", -12.0, 12.0, "launch velocity to the left"),
    Component("vz", "m/s", -1.0, 12.0, "launch velocity upward"),
)

ROLLING = Task(
    name="rolling",
    doc="A ball rolled along the ground at 1-4 m/s from a 90 degree arc is kicked "
        "into a FIFA goal (7.32 m x 2.44 m) whose plane is 9 m from the kick spot.",
    x0=(
        Component("speed", "m/s", 1.0, 4.0, "incoming ground speed at the kick spot"),
        Component("angle", "rad", -math.pi / 4, math.pi / 4,
                  "incoming direction of travel, from +y toward -x"),
    ),
    xf=_LAUNCH + (
        Component("y", "m", -3.66, 3.66, "goal-plane crossing, lateral"),
        Component("z", "m", 0.0, 2.44, "goal-plane crossing, height"),
    ),
    goal=Goal(distance=9.0, width=7.32, height=2.44),
    ball_radius=0.11,
    ball_mass=0.43,
    scene="rolling",
)

STAND = Task(
    name="stand",
    doc="A ball resting on a stand in front of the foot is kicked into a 2 m x 1 m "
        "goal whose plane is 3 m from the kick spot (the paper's hardware trial).",
    x0=(),
    xf=(
        Component("vx", "m/s", 0.0, 12.0, "launch velocity toward the goal"),
        Component("vy", "m/s", -5.0, 5.0, "launch velocity to the left"),
        Component("vz", "m/s", 0.0, 6.0, "launch velocity upward"),
        Component("y", "m", -1.0, 1.0, "goal-plane crossing, lateral"),
        Component("z", "m", 0.0, 1.0, "goal-plane crossing, height"),
    ),
    goal=Goal(distance=3.0, width=2.0, height=1.0),
    ball_radius=0.11,
    ball_mass=0.30,
    scene="stand",
)

ROLLING_5D = replace(
    ROLLING,
    name="rolling-5d",
    doc="The rolling task with the goal's distance drawn per goal: its plane 6-12 m from the kick spot "
        "(the reference, which the demonstrations aim at, 9 m).",
    x0=ROLLING.x0 + (Component("distance", "m", 6.0, 12.0, "distance of the goal plane from the kick spot"),),
)

ROLLING_6D = replace(
    ROLLING_5D,
    name="rolling-6d",
    doc="rolling-5d with the kick spot drawn per goal: the robot takes the ball up to 0.5 m either side "
        "of the reference spot along its path, which moves the goal in the kicker's frame by up to "
        "0.5 m sideways and 0.35 m in depth.",
    x0=ROLLING_5D.x0 + (Component("spot", "m", -0.5, 0.5,
                                  "where the ball is struck, along its path from the reference kick spot"),),
)

TASKS: dict[str, Task] = {t.name: t for t in (ROLLING, STAND, ROLLING_5D, ROLLING_6D)}


def get_task(name: str) -> Task:
    try:
        return TASKS[name]
    except KeyError:
        raise KeyError(f"unknown task {name!r}; expected one of {', '.join(TASKS)}") from None


def task_of(regimen) -> Task:
    """The task a regimen trains: the one place that turns a regimen into its :class:`Task`.

    Every module that needs a regimen's condition spaces or goal asks this
    function, never the registry directly, so that what a regimen may change about
    its task is applied in one place: its ``ranges`` narrow the x0 ranges
    (:meth:`Task.with_ranges`) and its ``goal`` moves or resizes the goal
    (:meth:`Task.with_goal`; unset fields keep the task's values).

    Raises
    ------
    ValueError
        If the regimen's goal or ranges do not fit the task (the regimen loader
        reports these at their line first).
    """
    task = get_task(regimen.task).with_ranges(dict(regimen.ranges))
    goal = regimen.goal
    if goal is None:
        return task
    return task.with_goal(goal.distance, goal.width, goal.height)

