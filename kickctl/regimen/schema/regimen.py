"""The regimen itself (:class:`Regimen`): its task, backend, learner, stages, evaluation (:class:`EvaluationSpec`)
and goal (:class:`GoalSpec`), and the rules that span stages (a stage's learner inheriting the regimen's kind,
a peer's single stage)."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, model_validator

from kickctl.backends import BACKENDS
from kickctl.regimen.schema.base import _Model, _at_most, _registered
from kickctl.regimen.schema.learners import DEFAULT_LEARNER_KIND, LearnerChoice, RL_KINDS, default_learner
from kickctl.regimen.schema.stages import DemonstrationSpec, POLICY_SEARCHES, StageSpec
from kickctl.tasks import TASKS

__all__ = ["EvaluationSpec", "GoalSpec", "Regimen"]


#: the backend a regimen runs on unless it says otherwise
_DEFAULT_BACKEND = "pybullet"
_MAX_CONDITIONS = _at_most(100_000, "each condition is a kick of every episode's model; more than 100000 would take "
                                    "hours per evaluation")


class EvaluationSpec(_Model):
    """How a trained model is judged: kicks with the memory frozen."""

    conditions: Annotated[int, Field(ge=1), _MAX_CONDITIONS] = 50
    """Number of evaluation kicks per episode."""
    mode: Literal["random", "grid", "points"] = "random"
    """How the evaluation goals are placed: drawn at random, on a grid, or at the given ``points``."""
    points: tuple[tuple[float, float], ...] = ()
    """Goal-plane points (y, z) for ``mode: points`` (x0 drawn over the task's ranges)."""
    margin: Annotated[float, Field(ge=0)] = 0.0
    """Goal points are kept this far (m) inside the goal mouth."""
    seed: int = 12345
    """Seed of the evaluation conditions (the same for every episode and run, so runs are compared on the same kicks)."""
    tolerance: Annotated[float, Field(gt=0)] | None = None
    """A kick within this goal-plane error (m) counts as a success; default: the last stage's tolerance."""


class GoalSpec(_Model):
    """The task's goal, moved or resized: any field not given keeps the task's value.

    The loader fills in every field it can (a task that draws its goal distance
    per goal has none), so a run's resolved regimen records the geometry it was
    trained on. ``y`` and ``z`` ranges follow the goal mouth.
    """

    distance: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    """Distance (m) of the goal plane from the kick spot."""
    width: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    """Width (m) of the goal mouth, centred on the line ``y = 0``."""
    height: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    """Height (m) of the goal mouth above the ground."""


class Regimen(_Model):
    """A training programme for one task."""

    task: Annotated[str, _registered(TASKS)]
    """A task of :data:`kickctl.tasks.TASKS`."""
    backend: Annotated[str, _registered(BACKENDS, first=_DEFAULT_BACKEND)] = _DEFAULT_BACKEND
    """A backend of :data:`kickctl.backends.BACKENDS`."""
    backend_options: dict[str, Union[float, int, str, bool]] = Field(default_factory=dict)
    """Options handed to the backend (for instance the hardware ``bridge`` address)."""
    description: str = ""
    """One line saying what the regimen is for."""
    seed: int = 0
    """Root seed: the episodes' seeds are ``SeedSequence(seed).spawn(episodes)``."""
    budget: Annotated[int, Field(ge=1)] = 2000
    """Trials at most per episode, demonstrations included."""
    learner: LearnerChoice = Field(default_factory=default_learner)
    """The stages' learner (``kind`` and its options; default the GP forward model, :data:`DEFAULT_LEARNER_KIND`)."""
    demonstrations: DemonstrationSpec | None = None
    """Demonstrations of the first stage (a stage's own ``demonstrations`` wins)."""
    stages: tuple[StageSpec, ...] = Field(min_length=1)
    """The stages, learned in order, each correcting the stack of those before it."""
    evaluation: EvaluationSpec = EvaluationSpec()
    """How a trained model is judged (memory frozen)."""
    goal: GoalSpec | None = None
    """The task's goal, moved or resized (default: the task's own); checked against what the backend can reach."""
    ranges: dict[str, tuple[float, float]] = Field(default_factory=dict)
    """x0 ranges narrowed, ``{component: [low, high]}`` inside the task's: ``range`` draws and the evaluation use them."""

    @model_validator(mode="before")
    @classmethod
    def _stage_learners_inherit_kind(cls, data):
        # a stage's learner that names no kind overrides fields of the regimen's learner, of its kind
        if not (isinstance(data, dict) and isinstance(data.get("stages"), (list, tuple))):
            return data
        top = data.get("learner")
        kind = top.get("kind", DEFAULT_LEARNER_KIND) if isinstance(top, dict) \
            else getattr(top, "kind", DEFAULT_LEARNER_KIND)
        stages = [{**st, "learner": {**st["learner"], "kind": kind}}
                  if isinstance(st, dict) and isinstance(st.get("learner"), dict) and "kind" not in st["learner"]
                  else st for st in data["stages"]]
        return {**data, "stages": stages}

    @model_validator(mode="after")
    def _peer_has_one_stage(self):
        # an RL or ES peer (kickctl.training.rl) learns the whole task in one stage: its conditions,
        # xf and tolerance say where its kicks are aimed and what a success is
        if self.learner.kind in RL_KINDS:
            st = self.stages[0]
            if len(self.stages) != 1:
                raise ValueError(f"learner kind {self.learner.kind!r} learns the whole task in one stage "
                                 f"(this regimen has {len(self.stages)})")
            if st.strategy in POLICY_SEARCHES or st.learner is not None:
                raise ValueError(f"learner kind {self.learner.kind!r} drives the episode itself: its stage has no "
                                 "strategy creps/gpreps and no learner of its own")
            if set(st.xf) != {"y", "z"}:
                raise ValueError(f"learner kind {self.learner.kind!r} aims at goal points: its stage's xf is [y, z] "
                                 f"(got {list(st.xf)})")
            if "demonstrated" in st.conditions.values():
                raise ValueError(f"learner kind {self.learner.kind!r} runs no demonstrations: its stage's "
                                 "conditions cannot be 'demonstrated'")
        elif any(st.learner is not None and st.learner.kind in RL_KINDS for st in self.stages):
            raise ValueError(f"learner kinds {' and '.join(RL_KINDS)} are the regimen's learner, not a stage's")
        return self

    def demonstrations_for(self, i: int) -> DemonstrationSpec | None:
        """Stage ``i``'s own demonstrations, else (first stage only) the regimen's; None if neither."""
        own = self.stages[i].demonstrations
        return own if own is not None else (self.demonstrations if i == 0 else None)

    def learner_for(self, stage: StageSpec):
        """The regimen's learner settings with the fields ``stage`` gives replaced, or the stage's own
        learner when it is of another kind (not re-checked here: the loader checks each stage's
        merged settings with their ``check()``)."""
        if stage.learner is None:
            return self.learner
        if stage.learner.kind != self.learner.kind:
            return stage.learner
        return self.learner.model_copy(update=stage.learner.model_dump(exclude_unset=True))
