"""What an environment kicks in, and how a kick's context and action are encoded for an agent.

Neither class here depends on Gymnasium, so that a learner adapter (an agent of another library
driven by kickctl's own episode machine) can encode and score kicks as the environments do:

* :class:`KickCodec`: the affine maps between a context (``x0`` and a goal point) or a
  trajectory parameter vector ``h`` in physical units and the agent's normalised vectors in
  ``[-1, 1]``, and the draw of a context.
* :class:`KickWorld`: a task, a backend, a success tolerance and a codec, set up from the
  keyword arguments of ``gymnasium.make`` (:meth:`KickWorld.build`); :meth:`KickWorld.kick`
  executes one kick and scores it as the evaluation does
  (:meth:`~kickctl.backends.contract.TrialOutcome.score`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from kickctl.backends import Backend, TrialOutcome, make_backend
from kickctl.learning.codec import KickCodec
from kickctl.tasks import Task, get_task, task_of

__all__ = ["KickCodec", "KickWorld", "DEFAULT_BACKEND", "DEFAULT_TOLERANCE", "GOAL_FIELDS"]

#: The success tolerance (m in the goal plane) of an environment given neither ``tolerance`` nor a
#: regimen: the rolling regimens' stage tolerance (one-stage-improved.yaml: 0.3 m) and
#: stand-kick.yaml's evaluation tolerance (0.1 m), per scene.
DEFAULT_TOLERANCE = {"rolling": 0.3, "stand": 0.1}

#: The backend of an environment given neither ``backend`` nor a regimen: the main world, as for a
#: regimen that names none (:mod:`kickctl.regimen.schema`).
DEFAULT_BACKEND = "pybullet"

#: The fields of the ``goal`` argument (a regimen's ``goal:``).
GOAL_FIELDS = ("distance", "width", "height")


@dataclass
class KickWorld:
    """A task, the backend that kicks for it, the success tolerance and the codec.

    ``owns_backend``: whether :meth:`close` closes the backend (it does for a backend
    :meth:`build` made, not for one it was handed).
    """

    task: Task
    backend: Backend
    tolerance: float
    codec: KickCodec
    owns_backend: bool = True

    @classmethod
    def build(cls, task_name: str, *, backend: str | Backend | None = None,
              backend_options: Mapping[str, Any] | None = None, bridge: str | None = None,
              regimen: Any = None, goal: Mapping[str, float] | None = None,
              ranges: Mapping[str, tuple[float, float]] | None = None, tolerance: float | None = None,
              margin: float | None = None) -> "KickWorld":
        """The world of one environment, from ``gymnasium.make``'s keyword arguments.

        Parameters
        ----------
        task_name : str
            A task of :data:`kickctl.tasks.TASKS` (the environment's).
        backend : str or Backend, optional
            ``"analytic"``, ``"pybullet"`` or ``"hardware"`` (default: the regimen's backend,
            else :data:`DEFAULT_BACKEND`), or a backend already built for the task (used as it
            is: ``goal``, ``ranges`` and options do not apply, and the environment does not
            close it).
        backend_options : mapping, optional
            The backend's options, over the regimen's ``backend_options`` when the backend is
            the regimen's (for instance ``{"noise": 0.02}`` for the analytic backend,
            ``{"tracker_noise": True}`` for PyBullet's stand scene).
        bridge : str, optional
            The hardware backend's bridge address (``tcp://HOST:PORT``), its ``bridge`` option.
        regimen : str, path or Regimen, optional
            A regimen file or a loaded regimen of this task: its goal geometry and x0 ranges,
            its backend and backend options, its evaluation margin and its success tolerance
            (the evaluation's, else the last stage's) are the defaults of the other arguments.
        goal : mapping, optional
            The goal moved or resized, as a regimen's ``goal:`` (``distance``, ``width``,
            ``height``; fields not given keep their value).
        ranges : mapping, optional
            x0 ranges narrowed, as a regimen's ``ranges:`` (``{component: (low, high)}``).
        tolerance : float, optional
            Success: a feasible kick within this goal-plane error (m). Default: the regimen's,
            else :data:`DEFAULT_TOLERANCE` of the task's scene.
        margin : float, optional
            Goal points are drawn (and must lie) this far (m) inside the goal mouth. Default:
            the regimen's evaluation margin, else 0.

        Raises
        ------
        ValueError
            For a regimen of another task, an unknown goal field, ranges or a goal that do not fit
            the task or that the backend cannot reach, bad options of the backend (and for a
            regimen file that is not valid: :class:`~kickctl.regimen.RegimenError`, a ValueError
            naming its file and line).
        """
        reg = _regimen(regimen)
        if reg is not None and reg.task != task_name:
            raise ValueError(f"the regimen trains task {reg.task!r}, not {task_name!r}: make the environment of "
                             f"task {reg.task!r}")
        if goal is not None and (not isinstance(goal, Mapping) or set(goal) - set(GOAL_FIELDS)):
            raise ValueError(f"goal must be a mapping of {', '.join(GOAL_FIELDS)} (m); got {goal!r}")
        if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0):
            raise ValueError(f"tolerance must be a number of metres > 0 (got {tolerance})")
        if isinstance(backend, Backend):
            if backend.task.name != task_name or goal or ranges or backend_options or bridge or regimen is not None:
                raise ValueError(f"a backend given built ({backend.name}, task {backend.task.name!r}) must be of "
                                 f"task {task_name!r} and comes with its own task settings and options: pass "
                                 "tolerance and margin only")
            task, be, owns = backend.task, backend, False
        else:
            task = task_of(reg) if reg is not None else get_task(task_name)
            task = task.with_ranges(dict(ranges or {}))
            if goal:
                task = task.with_goal(**{k: float(v) for k, v in goal.items()})
            name = backend or (reg.backend if reg is not None else DEFAULT_BACKEND)
            options = dict(reg.backend_options) if reg is not None and name == reg.backend else {}
            options.update(backend_options or {})
            if bridge is not None:
                if name != "hardware":
                    raise ValueError(f"bridge is the hardware backend's address; the {name} backend has none")
                options["bridge"] = bridge
            be, owns = make_backend(name, task, **options), True
            problems = be.reach.problems(task)
            if problems:
                be.close()
                raise ValueError(f"the {be.name} backend's world supports " + "; ".join(problems.values()))
        if tolerance is None:
            tolerance = DEFAULT_TOLERANCE[task.scene] if reg is None else \
                (reg.evaluation.tolerance or reg.stages[-1].tolerance)
        if margin is None:
            margin = 0.0 if reg is None else reg.evaluation.margin
        try:
            codec = KickCodec(task, be.h_space, float(margin))
        except ValueError:
            if owns:
                be.close()
            raise
        return cls(task, be, float(tolerance), codec, owns)

    def kick(self, x0, goal, h, rng: np.random.Generator | None) -> tuple[TrialOutcome, bool, float, bool]:
        """Execute the kick ``h`` for initial conditions ``x0`` aimed at goal point ``goal``.

        Returns
        -------
        outcome : TrialOutcome
            The backend's (measurement noise drawn from ``rng``, as :meth:`Backend.trial
            <kickctl.backends.contract.Backend.trial>` draws it).
        feasible, error
            :meth:`TrialOutcome.score <kickctl.backends.contract.TrialOutcome.score>`: the evaluation's.
        success : bool
            Feasible and ``error < tolerance``, as the evaluation counts a success.
        """
        outcome = self.backend.trial(x0, h, rng)
        feasible, error = outcome.score(self.task, goal)
        return outcome, feasible, error, feasible and error < self.tolerance

    def close(self) -> None:
        if self.owns_backend:
            self.backend.close()


def _regimen(regimen):
    """A loaded regimen from a path (loaded with the regimen loader), a Regimen, or None."""
    if regimen is None or not isinstance(regimen, (str, os.PathLike)):
        return regimen
    from kickctl.regimen import load_regimen

    return load_regimen(regimen)
