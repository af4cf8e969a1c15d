"""The Backend protocol: what the learner may ask of a world that kicks.

A backend executes one trial at a time: initial conditions ``x0`` (see
:mod:`kickctl.tasks`) and a trajectory parameter vector ``h`` (the backend's
own parameterisation, described by :attr:`Backend.h_space`) go in, a
:class:`TrialOutcome` comes out. The learner knows nothing of how a backend
kicks; a backend knows nothing of the learner.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field
from functools import cached_property
from pathlib import PurePath
from typing import Any

import numpy as np

from kickctl.tasks import Component, Task

__all__ = ["Backend", "Demonstration", "TrialOutcome", "ParameterSpace", "INFEASIBLE_REASONS", "jsonable"]

#: Reasons a trial is infeasible (never scored as if it were a kick).
INFEASIBLE_REASONS = {
    "missed": "the foot did not touch the ball",
    "no_crossing": "the ball never reached the goal plane",
    "limits": "the trajectory breaks a joint limit (refused before execution)",
    "refused": "the safety envelope refused the trajectory",
    "tracking": "the ball's flight could not be measured",
    "out_of_range": "h lies outside the parameter space",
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

    def contains(self, h: np.ndarray) -> bool:
        h = np.asarray(h, dtype=float)
        return bool(np.all(np.isfinite(h)) and np.all(h >= self.low) and np.all(h <= self.high))

    def clip(self, h: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(h, dtype=float), self.low, self.high)


@dataclass(frozen=True)
class Demonstration:
    """A known working kick, used to seed a memory (learning from demonstration)."""

    x0: tuple[float, ...]
    h: tuple[float, ...]
    note: str = ""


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


def jsonable(obj):
    """Plain JSON types from numpy scalars/arrays, tuples, paths and NaN (-> None)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, PurePath):
        return str(obj)
    if hasattr(obj, "to_record"):
        return jsonable(obj.to_record())
    return obj


class Backend(ABC):
    """A world in which a robot kicks a ball: executes trials for one task.

    Implementations must be deterministic: the same ``(x0, h, rng state)`` gives
    a bit-identical outcome, in one process, after other trials and in a fresh
    process. Measurement noise, where a backend models it, is drawn only from the
    ``rng`` passed to :meth:`trial` (``None`` means noise-free).
    """

    #: short name used on the command line: "analytic", "pybullet", "hardware"
    name: str = "base"

    def __init__(self, task: Task):
        self.task = task

    @property
    @abstractmethod
    def h_space(self) -> ParameterSpace:
        """Meaning, unit and range of each trajectory parameter."""

    @abstractmethod
    def trial(self, x0: np.ndarray, h: np.ndarray, rng: np.random.Generator | None = None,
              *, record: bool = False) -> TrialOutcome:
        """Execute one kick. With ``record=True`` the outcome's ``info`` carries
        the ball's sampled trajectory (``ball_t``, ``ball_pos``) and, where the
        backend has a robot, the joint trajectory actually followed."""

    @abstractmethod
    def demonstrations(self) -> list[Demonstration]:
        """A handful of working kicks for this task (the paper's LfD seed)."""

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

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
