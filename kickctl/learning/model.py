"""The trained model: the frozen stack of an episode's stage learners, and its rebuild from a trial log.

A :class:`TrainedModel` maps initial conditions and a wanted outcome to
trajectory parameters. It is what an episode leaves behind
(:func:`kickctl.training.episode.train_episode`), what an evaluation kicks with,
and what ``--init-from`` carries into another run. It learns from trial
records in log order (:meth:`TrainedModel.extend`), exactly as the live episode
did, so the model rebuilt from a log's first t records is the episode's model
after t trials.

It knows no backend and no run: the parameter space it clips to is any object
with a :class:`~kickctl.backends.contract.ParameterSpace`'s ``names``, ``low``,
``high``, ``nominal``, ``dim`` and ``clip``, and a record is any object with a
:class:`~kickctl.record.TrialRecord`'s fields; the caller turns parsed log lines
into records (:func:`kickctl.record.as_records`).
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from kickctl.learning.stages import StagePlan, StageStack, bind_demonstrated, full_target, make_plans
from kickctl.regimen.schema import Regimen
from kickctl.tasks import Task

__all__ = ["TrainedModel", "demonstrated_outcomes", "carried_demonstrations"]


def demonstrated_outcomes(model: "TrainedModel") -> list[np.ndarray]:
    """The full xf of the feasible first-stage demonstrations ``model`` learned from."""
    mem = model.stack.memories[0]
    return [np.array(mem.meta(r).xf, float) for r in range(len(mem))
            if mem.meta(r).kind == "demo" and mem.meta(r).xf is not None]


def carried_demonstrations(stack: StageStack) -> list[np.ndarray]:
    """The full xf of the first-stage demonstrations of the run a stack starts from (``--init-from``):
    those the prior model learned from, or those among the carried experiences; none for a stack
    trained from scratch."""
    if stack.prior is not None:
        return demonstrated_outcomes(stack.prior)
    if stack.source is not None:
        return list(stack.source.demonstrated)
    return []


class TrainedModel:
    """The frozen stack of stage learners: maps (x0, wanted xf) to h.

    Parameters
    ----------
    regimen : Regimen
    task : Task
        The regimen's task (:func:`kickctl.tasks.task_of`).
    h_space : ParameterSpace
        The backend's trajectory parameters (:attr:`kickctl.backends.contract.Backend.h_space`).
    stack : StageStack, optional
        The stages' memories and learners; by default empty ones for the regimen.
    prior : TrainedModel or CarriedExperiences, optional
        What the episode started from (see :class:`~kickctl.learning.stages.StageStack`).
    """

    def __init__(self, regimen: Regimen, task: Task, h_space,
                 stack: StageStack | None = None, prior: "TrainedModel | None" = None):
        self.regimen, self.task, self.h_space = regimen, task, h_space
        self.stack = stack if stack is not None else StageStack(make_plans(regimen, task), h_space, prior)

    @property
    def plans(self) -> list[StagePlan]:
        return self.stack.plans

    @classmethod
    def from_records(cls, regimen: Regimen, task: Task, h_space, records: Iterable,
                     prior: "TrainedModel | None" = None) -> "TrainedModel":
        """Rebuild the memories and learners from a trial log's records (:class:`~kickctl.record.TrialRecord`,
        in log order); ``prior``: the model the episode was trained on (``train_episode``'s).

        The conditions ``demonstrated`` are bound to the mean outcome of the
        first stage's feasible demonstrations among ``records`` (else the prior's).
        """
        model = cls(regimen, task, h_space, prior=prior)
        records = list(records)
        demo_xf = [r.xf for r in records if r.kind == "demo" and r.stage == 0 and r.feasible]
        if not demo_xf:
            demo_xf = carried_demonstrations(model.stack)
        if demo_xf:
            bind_demonstrated(model.stack.plans, np.array(demo_xf))
        model.extend(records)
        return model

    def extend(self, records: Iterable) -> None:
        """Learn from further trial records (:class:`~kickctl.record.TrialRecord`), in log order, as the
        episode did: each feasible one stored in its stage's memory, every one shown to its stage's learner,
        and the hyper-parameter refits it logged (``model``) taken as they are, not optimised again
        (:meth:`~kickctl.learning.stages.StageStack.keep`; a log without them re-optimises)."""
        for rec in records:
            self.stack.keep(getattr(rec, "model", None))
            i = rec.stage
            plan = self.stack.plans[i]
            u = plan.input_of(rec.x0, rec.xf) if rec.feasible else None
            if u is not None:
                stored = self.stack.correction(i, rec.x0, rec.xf_target, rec.xf, rec.h, rec.h_stage, rec.aim)
                self.stack.store(i, u, stored, trial=rec.trial, kind=rec.kind, stage=i, x0=rec.x0, xf=rec.xf)
            self.stack.observe(i, rec.kind, plan.input_of(rec.x0, rec.xf_target), u, rec.h_stage, rec.error)

    @property
    def usable(self) -> bool:
        """Whether the model can kick: it starts from another run (``--init-from``), or its first stage
        (absolute trajectories) has experiences."""
        return self.stack.carries or len(self.stack.memories[0]) > 0

    def full_target(self, target: dict[str, float] | Sequence[float]) -> np.ndarray:
        """Full xf vector: given components, the rest from the last stage's conditions (centres)."""
        return full_target(self.plans[-1], self.task, target)

    def predict(self, x0, target) -> np.ndarray:
        """Trajectory parameters for initial conditions ``x0`` and a wanted outcome.

        ``target`` maps xf component names to wanted values (e.g. ``{"y": 0.5, "z": 1.2}``), or is
        a full xf vector with NaN for components left to the stages' conditions.
        """
        xf = self.full_target(target)
        n = len(self.plans)
        h = self.stack.base(n, np.asarray(x0, float), xf)
        return self.h_space.clip(h)

    def predict_feasible(self, x0, target, feasible) -> tuple[np.ndarray | None, dict]:
        """:meth:`predict` restricted to kicks the world executes: ``feasible(x0, H) -> bool array`` says
        which full kicks (rows of H) it would (a backend's ``feasible_many``). The last stage solves, or
        projects its answer, on the frozen stages' base (:meth:`StageStack.stage_output
        <kickctl.learning.stages.StageStack.stage_output>` with ``feasible``); where :meth:`predict`'s kick
        is executable it is the answer.

        Returns
        -------
        h : ndarray or None
            The kick, clipped to the parameter space; None when no executable kick was found.
        info : dict
            The last stage's prediction info (``feasible``, ``constrained``, ``checks``, ...).
        """
        xf = self.full_target(target)
        x0 = np.asarray(x0, float)
        i = len(self.plans) - 1
        saved, self.stack.feasible = self.stack.feasible, feasible
        try:
            out, info = self.stack.stage_output(i, x0, xf, feasible=True)
        finally:
            self.stack.feasible = saved
        if info.get("feasible") is False:
            return None, info
        return self.stack.kick(i, x0, xf, out)[0], info
