"""The Backend contract: what the learner may ask of a world that kicks (one contract: its records, base, capabilities).

A backend executes one trial at a time: initial conditions ``x0`` (see
:mod:`kickctl.tasks`) and a trajectory parameter vector ``h`` (the backend's
own parameterisation, described by :attr:`Backend.h_space`) go in, a
:class:`TrialOutcome` comes out. The learner knows nothing of how a backend
kicks; a backend knows nothing of the learner.

Bad input
---------
:meth:`Backend.trial` validates ``x0`` and ``h`` once, for every backend, before
the backend's own step (:meth:`Backend._trial`) sees them:

=========================================  =============================================
what is wrong                              outcome
=========================================  =============================================
``x0`` of the wrong length, or not finite  ``ValueError`` naming the task's ``x0``
                                           components and what was got
``x0`` outside the task's declared ranges  ``ValueError``: an initial condition is the
                                           world's, not the learner's choice
``h`` of the wrong length                  ``ValueError``: a programming error, not a kick
``h`` not finite, or outside ``h_space``   an infeasible :class:`TrialOutcome` with
                                           reason ``"out_of_range"`` (nothing is executed)
=========================================  =============================================

Every other public entry of a backend that takes ``x0`` validates it with the
same :meth:`Backend.check_x0`.

Feasibility
-----------
:meth:`Backend.feasibility` says, for free (no physics stepped, nothing moved,
nothing sent), whether :meth:`Backend.trial` would execute a kick or refuse it
before moving; :meth:`Backend.feasible_many` asks it of many ``h`` at one ``x0``.
By default a kick is feasible when ``h`` lies inside :attr:`Backend.h_space`; a
backend that refuses more (PyBullet's plan and joint limits, the hardware cell's
safety envelope) overrides :meth:`Backend._feasibility`, and its :meth:`_trial`
refuses by the very same function, so the check and the trial cannot disagree. A
kick that is executed and misses the ball is feasible here: only the world knows.

Reach
-----
A backend declares the goals its world supports (:attr:`Backend.reach`, a
:class:`Reach`): how near and how far its goal plane may stand and how large
the goal mouth may be. A regimen that moves or resizes its goal is checked
against it before any trial (:func:`kickctl.regimen.load.check_against_backend`).
A backend that declares nothing supports its task's own goal only.

Optional capabilities
---------------------
Some backends can do more than execute trials. Each such capability is a
runtime-checkable :class:`typing.Protocol`, so a caller asks
``isinstance(backend, Renderer)`` instead of probing for attributes:
:class:`Renderer` (pictures of a kick), :class:`TrajectoryChecker` (the safety
envelope's verdict on what a trial would send), :class:`TrajectoryGenerator`
(``h`` to a timed joint trajectory), :class:`TrajectoryExecutor` (running an
arbitrary joint trajectory), :class:`ForwardKinematics` (where the foot is) and
:class:`JointLimited` (the robot's joint limits). A backend that builds another's
world (the emulated cell's :class:`~kickctl.backends.hardware.world.PyBulletWorld`)
asks the registry for it by name and uses these capabilities only.

The recorded trial
------------------
With ``record=True`` (:meth:`Backend.trial`,
:meth:`TrajectoryExecutor.execute_joint_trajectory`) a trial's
:attr:`TrialOutcome.info` carries what was sampled (:data:`RECORDED`): the
ball's path ``ball_t`` (n,) (s) and ``ball_pos`` (n, 3) (m, world frame), and,
where the backend has a robot and the kick was executed, the joint trajectory
actually followed, ``joint_t`` (m,) (s) and ``joint_q`` (m, joints) (rad).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field
from functools import cached_property
from typing import Any, Protocol, runtime_checkable

import numpy as np

from kickctl.backends.limits import JointLimits
from kickctl.io import jsonable
from kickctl.tasks import Component, Task, get_task

__all__ = ["Backend", "Demonstration", "TrialOutcome", "ParameterSpace", "Reach", "Feasibility",
           "INFEASIBLE_REASONS", "RECORDED",
           "Renderer", "TrajectoryChecker", "TrajectoryGenerator", "TrajectoryExecutor", "ForwardKinematics",
           "JointLimited"]

#: Reasons a trial is infeasible (never scored as if it were a kick).
INFEASIBLE_REASONS = {
    "missed": "the foot did not touch the ball",
    "no_crossing": "the ball never reached the goal plane",
    "limits": "the trajectory breaks a joint limit (refused before execution)",
    "refused": "the safety envelope refused the trajectory",
    "tracking": "the ball's flight could not be measured",
    "out_of_range": "h lies outside the parameter space",
    "no_feasible_kick": "no kick the model found would be executed (an evaluation condition; nothing was sent)",
}

#: What a trial run with ``record=True`` carries in its outcome's ``info`` (see the module docstring):
#: key -> what it holds. The ball's path is always there; the joints' where the backend has a robot
#: and the kick was executed.
RECORDED: dict[str, str] = {
    "ball_t": "times of the ball's sampled path (n,), s",
    "ball_pos": "the ball's centre (n, 3), m, world frame",
    "joint_t": "times of the joint trajectory followed (m,), s (a backend with a robot)",
    "joint_q": "the joint angles followed (m, joints), rad (a backend with a robot)",
}


@dataclass(frozen=True)
class ParameterSpace:
    """The trajectory parameterisation of a backend: one Component per entry of h."""

    components: tuple[Component, ...]
    nominal: tuple[float, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.components)

    @property
    def dim(self) -> int:
        return len(self.components)

    @cached_property
    def low(self) -> np.ndarray:
        a = np.array([c.low for c in self.components], dtype=float)
        a.flags.writeable = False
        return a

    @cached_property
    def high(self) -> np.ndarray:
        a = np.array([c.high for c in self.components], dtype=float)
        a.flags.writeable = False
        return a

    @cached_property
    def _bounds(self) -> tuple[tuple[float, float], ...]:
        return tuple((float(c.low), float(c.high)) for c in self.components)

    def contains(self, h: np.ndarray) -> bool:
        """True when ``h`` has :attr:`dim` finite components, each inside its range."""
        values = np.asarray(h, dtype=float).ravel().tolist()
        if len(values) != self.dim:
            return False
        for v, (lo, hi) in zip(values, self._bounds):
            if not lo <= v <= hi:   # also NaN
                return False
        return True

    def clip(self, h: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(h, dtype=float), self.low, self.high)


@dataclass(frozen=True)
class Reach:
    """The goals a backend's world supports.

    ``distance`` is the nearest and the farthest goal plane (m from the kick
    spot) it can place and kick to; ``width`` and ``height`` bound the goal
    mouth (m). ``note`` says what was measured to set them.
    """

    distance: tuple[float, float]
    width: float
    height: float
    note: str = ""

    def problems(self, task: Task) -> dict[str, str]:
        """What of ``task``'s goal lies out of reach: ``{"distance" | "width" | "height": message}``.

        The distances checked are every goal plane ``task`` can ask for
        (:meth:`~kickctl.tasks.Task.plane_range`).
        """
        out = {}
        lo, hi = task.plane_range()
        if lo < self.distance[0] or hi > self.distance[1]:
            got = f"{lo:g} m" if lo == hi else f"{lo:g}-{hi:g} m"
            out["distance"] = f"goal planes {self.distance[0]:g}-{self.distance[1]:g} m from the kick spot (got {got})"
        g = task.goal
        if g.width > self.width:
            out["width"] = f"goal mouths at most {self.width:g} m wide (got {g.width:g} m)"
        if g.height > self.height:
            out["height"] = f"goal mouths at most {self.height:g} m high (got {g.height:g} m)"
        return out


@dataclass(frozen=True)
class Demonstration:
    """A known working kick, used to seed a memory (learning from demonstration)."""

    x0: tuple[float, ...]
    h: tuple[float, ...]
    note: str = ""


@dataclass(frozen=True)
class Feasibility:
    """Whether a backend would execute a kick (:meth:`Backend.feasibility`).

    ``ok`` False means :meth:`Backend.trial` refuses the kick before anything
    moves, with ``reason`` (a key of :data:`INFEASIBLE_REASONS`: ``"out_of_range"``,
    ``"limits"``, ``"refused"``); ``info`` says what the check found (what the
    refused trial's outcome carries in its ``info``).
    """

    ok: bool
    reason: str | None = None
    info: dict[str, Any] = field(default_factory=dict)


def _nan3() -> np.ndarray:
    return np.full(3, np.nan)


def _nan2() -> np.ndarray:
    return np.full(2, np.nan)


@dataclass
class TrialOutcome:
    """What one executed (or refused) trial produced.

    ``launch_velocity`` is the ball's velocity (m/s, world frame) just after it
    leaves the foot; ``crossing`` is ``(y, z)`` where the ball's centre crosses
    the goal plane. Either is NaN when it does not exist (no contact, ball never
    reached the plane). ``feasible`` is False for a miss, a ball that never
    reaches the plane or a refused trajectory; ``reason`` then says which.
    ``info`` holds what the backend adds; a trial run with ``record=True`` adds
    the sampled paths of :data:`RECORDED` (``ball_t``, ``ball_pos`` and, with a
    robot, ``joint_t``, ``joint_q``).
    """

    feasible: bool
    launch_velocity: np.ndarray = field(default_factory=_nan3)
    crossing: np.ndarray = field(default_factory=_nan2)
    contact: bool = False
    reached_plane: bool = False
    in_goal: bool = False
    reason: str | None = None
    peak_joint_speed: list[float] | None = None
    peak_joint_torque: list[float] | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def xf(self) -> np.ndarray:
        """Final conditions in task order: vx, vy, vz, y, z."""
        return np.concatenate([np.asarray(self.launch_velocity, float),
                               np.asarray(self.crossing, float)])

    def score(self, task: Task, goal) -> tuple[bool, float]:
        """How an evaluation scores this kick, aimed at goal point ``goal`` (y, z) of ``task``.

        Returns
        -------
        feasible : bool
            The backend's verdict, and a goal-plane crossing exists.
        error : float
            The distance (m) in the goal plane between the crossing and the goal point; a kick
            that is not feasible is a miss, scored with :meth:`Task.miss_error
            <kickctl.tasks.Task.miss_error>` (the farthest corner of the goal mouth).
        """
        y, z = (float(v) for v in self.crossing)     # xf's y and z (see xf)
        if not (self.feasible and math.isfinite(y) and math.isfinite(z)):
            return False, task.miss_error(goal)
        return True, float(math.hypot(y - float(goal[0]), z - float(goal[1])))

    def to_record(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN becomes None). Large arrays in ``info`` are kept as lists."""
        d = asdict(self)
        d["launch_velocity"] = _finite_list(self.launch_velocity)
        d["crossing"] = _finite_list(self.crossing)
        d["info"] = jsonable(self.info)
        return d

    @classmethod
    def from_record(cls, d: dict[str, Any]) -> "TrialOutcome":
        d = dict(d)
        d["launch_velocity"] = np.array([np.nan if v is None else v for v in d["launch_velocity"]], float)
        d["crossing"] = np.array([np.nan if v is None else v for v in d["crossing"]], float)
        return cls(**d)


def _finite_list(a) -> list[float | None]:
    return [None if (v is None or not math.isfinite(v)) else float(v) for v in np.asarray(a, float).ravel()]


class Backend(ABC):
    """A world in which a robot kicks a ball: executes trials for one task.

    Implementations must be deterministic: the same ``(x0, h, rng state)`` gives
    a bit-identical outcome, in one process, after other trials and in a fresh
    process. Measurement noise, where a backend models it, is drawn only from the
    ``rng`` passed to :meth:`trial` (``None`` means noise-free).

    A backend implements :attr:`h_space`, :meth:`_trial` and
    :meth:`demonstrations`; :meth:`trial` validates its input (see the module
    docstring) and calls :meth:`_trial`.
    """

    #: short name used on the command line: "analytic", "pybullet", "hardware"
    name: str = "base"

    def __init__(self, task: Task):
        self.task = task

    @property
    @abstractmethod
    def h_space(self) -> ParameterSpace:
        """Meaning, unit and range of each trajectory parameter."""

    @property
    def reach(self) -> Reach:
        """The goals this backend's world supports; by default its task's own goal only."""
        g = get_task(self.task.name).goal
        return Reach((g.distance, g.distance), g.width, g.height, "the task's own goal only")

    def check_x0(self, x0) -> np.ndarray:
        """``x0`` as a float array of the task's components, or ``ValueError``.

        Raises
        ------
        ValueError
            If ``x0`` has the wrong length, is not finite, or lies outside the
            task's declared ranges.
        """
        task = self.task
        a = np.asarray(x0, dtype=float).ravel()
        values = a.tolist()
        if len(values) != len(task.x0) or not all(math.isfinite(v) for v in values):
            names = ", ".join(task.x0_names) or "none"
            raise ValueError(f"x0 of task {task.name!r} must be {len(task.x0)} finite numbers "
                             f"({names}); got {values}")
        for v, c in zip(values, task.x0):
            if not c.contains(v):
                raise ValueError(f"x0 {c.name} = {v} {c.unit} lies outside task {task.name!r}'s range "
                                 f"[{c.low}, {c.high}] {c.unit}")
        return a

    def check_h(self, h) -> np.ndarray:
        """``h`` as a float array of :attr:`h_space`'s length, or ``ValueError``.

        Its values are not checked: an ``h`` outside the space is an infeasible
        trial, not an error.
        """
        space = self.h_space
        a = np.asarray(h, dtype=float).ravel()
        if a.shape[0] != space.dim:
            raise ValueError(f"h of the {self.name} backend must have {space.dim} components "
                             f"({', '.join(space.names)}); got {a.shape[0]}")
        return a

    def trial(self, x0, h, rng: np.random.Generator | None = None, *, record: bool = False) -> TrialOutcome:
        """Execute one kick.

        With ``record=True`` the outcome's ``info`` carries the ball's sampled
        trajectory (``ball_t``, ``ball_pos``) and, where the backend has a robot,
        the joint trajectory actually followed (``joint_t``, ``joint_q``; :data:`RECORDED`).

        Raises
        ------
        ValueError
            For a bad ``x0`` or an ``h`` of the wrong length (see the module
            docstring). An ``h`` outside :attr:`h_space` is not an error: the
            outcome is infeasible with reason "out_of_range".
        """
        x0 = self.check_x0(x0)
        h = self.check_h(h)
        if not self.h_space.contains(h):
            return TrialOutcome(feasible=False, reason="out_of_range")
        return self._trial(x0, h, rng, record)

    def feasibility(self, x0, h) -> Feasibility:
        """Whether :meth:`trial` would execute the kick ``(x0, h)``, asked for free: no physics
        stepped, nothing moved or sent (see the module docstring).

        Raises
        ------
        ValueError
            For a bad ``x0`` or an ``h`` of the wrong length, as :meth:`trial`.
        """
        x0 = self.check_x0(x0)
        h = self.check_h(h)
        if not self.h_space.contains(h):
            return Feasibility(False, "out_of_range", {"h": "outside h_space"})
        return self._feasibility(x0, h)

    def feasible_many(self, x0, H) -> np.ndarray:
        """:meth:`feasibility`'s ``ok`` for each row of ``H`` (k, h dim) at one ``x0``: a bool array (k,)."""
        x0 = self.check_x0(x0)
        H = np.asarray(H, dtype=float).reshape(-1, self.h_space.dim)
        return np.array([self.feasibility(x0, h).ok for h in H], dtype=bool)

    def _feasibility(self, x0: np.ndarray, h: np.ndarray) -> Feasibility:
        """The backend's own check of a kick whose ``x0`` and ``h`` are valid and ``h`` inside the space:
        by default every such kick is executed."""
        return Feasibility(True)

    @abstractmethod
    def _trial(self, x0: np.ndarray, h: np.ndarray, rng: np.random.Generator | None,
               record: bool) -> TrialOutcome:
        """The backend's own step: execute a kick whose ``x0`` and ``h`` are valid."""

    @abstractmethod
    def demonstrations(self) -> list[Demonstration]:
        """A handful of working kicks for this task (the paper's LfD seed), every ``x0`` inside
        the task's ranges (a regimen's narrowed ones included): derived there, or those of a
        fixed table that lie inside (possibly none; the regimen's check then refuses it)."""

    def describe(self) -> dict[str, Any]:
        """Limits, parameterisation and settings, for the run's record."""
        return {
            "backend": self.name,
            "task": self.task.name,
            "h": [asdict(c) for c in self.h_space.components],
            "h_nominal": list(self.h_space.nominal),
        }

    def close(self) -> None:
        """Release resources (physics clients, sockets)."""

    def __deepcopy__(self, memo):
        """The backend itself: it is a handle on a world (a physics client, a connection to a cell),
        which a copy cannot duplicate. So a structure that holds one, such as the keyword arguments
        that Gymnasium's environment specs copy, copies without a second handle that would close
        the world when it is collected."""
        return self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


# ---------------------------------------------------------------------------
# optional capabilities
# ---------------------------------------------------------------------------
@runtime_checkable
class Renderer(Protocol):
    """Renders one kick offscreen to an animated GIF (and PNG frames)."""

    def render(self, x0, h, gif_path: str, *, frames_dir: str | None = None, width: int = 320,
               height: int = 240, fps: float = 25.0) -> list[str]:
        """Render the kick ``(x0, h)``; returns the written paths, the GIF first."""


@runtime_checkable
class TrajectoryChecker(Protocol):
    """Checks what a trial would send against a safety envelope, without sending it."""

    def check_trajectory(self, x0, h) -> Any:
        """The verdict on ``trial(x0, h)``'s trajectory: an object with ``ok``, ``reason``
        and ``to_dict()`` (:class:`kickctl.backends.hardware.envelope.EnvelopeCheck`)."""


@runtime_checkable
class TrajectoryGenerator(Protocol):
    """Turns a parameter vector ``h`` into the timed joint trajectory of a kick."""

    @property
    def h_space(self) -> ParameterSpace:
        """The parameterisation of ``h``."""

    def demonstrations(self) -> list[Demonstration]:
        """Working kicks in this parameterisation."""

    def joint_trajectory(self, x0, h, rate_hz: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
        """Times ``t`` (n,) from the trial's start (s) and joint angles ``q`` (n, joints) (rad),
        sampled at ``rate_hz``."""

    def close(self) -> None:
        """Release resources."""


@runtime_checkable
class TrajectoryExecutor(Protocol):
    """Runs an arbitrary commanded joint trajectory in its world."""

    def execute_joint_trajectory(self, x0, t, q, rng: np.random.Generator | None = None, *,
                                 record: bool = True) -> TrialOutcome:
        """Follow ``q(t)`` and report what the ball did; with ``record=True`` the outcome's ``info``
        holds the sampled paths of :data:`RECORDED`."""


@runtime_checkable
class ForwardKinematics(Protocol):
    """Knows where the foot is for given joint angles."""

    def foot_position(self, q) -> np.ndarray:
        """World position (m) of the foot for joint angles ``q`` (rad)."""


@runtime_checkable
class JointLimited(Protocol):
    """A backend whose robot has joint limits it keeps to (the PyBullet scene's own)."""

    @property
    def limits(self) -> JointLimits:
        """The robot's joint limits (:class:`~kickctl.backends.limits.JointLimits`)."""
