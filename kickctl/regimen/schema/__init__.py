"""The regimen schema: a training programme as pydantic models.

A regimen file is YAML; :func:`kickctl.regimen.load.load_regimen` reads it
with ``extends:`` and ``--set`` overrides and reports errors as
``file:line:col field.path: message``. The models here are the single source of
truth for what a regimen may say; the learning layer reads them directly (this
module imports no YAML).

Condition values
----------------
Every stage says, in ``conditions``, how each condition component (the task's
x0 components and xf components, see :mod:`kickctl.tasks`) is set for a trial:

* a number: held fixed at that value;
* ``[low, high]``: drawn uniformly from that interval for every goal;
* ``range``: drawn uniformly from the task's declared range;
* ``demonstrated`` (xf components only): held fixed at the mean outcome of the
  first stage's feasible demonstrations, e.g. "kick along the outbound velocity
  the demonstrations share" (the paper's stages 1 and 2), whatever the backend.

Components the stage *sees* (its ``x0`` and ``xf`` projections) define the
stage's goal points; the others are the unseen components the stage must learn
to average over. A component a stage does not mention inherits the previous
stage's setting; the first stage must set every x0 component it uses.
An xf component nobody sets and no stage sees is free (not targeted).

Learners and strategies
-----------------------
``learner`` picks a stage's learner by its ``kind`` (:data:`LEARNERS`): ``lwr``
(locally weighted regression, the paper's), ``gp-inverse`` or ``gp-forward``
(Gaussian-process models; ``gp-forward`` is the default, :data:`DEFAULT_LEARNER_KIND`) or ``botorch``
(contextual Bayesian optimisation in BoTorch, the ``bo`` extra); each kind has its own options and a field of another
kind is an error. A stage's own ``learner`` overrides the regimen's: fields
given replace the regimen's when it names the same kind (or none), and the
whole learner when it names another. ``strategy: creps`` makes a stage a
model-free policy search (contextual REPS) instead of goal-by-goal learning,
with its options under ``creps``; the fields of the goal loops are then errors.

The package's modules, each one thing, every public name served here: :mod:`~kickctl.regimen.schema.base`
(the strict model base and its validators), :mod:`~kickctl.regimen.schema.learners` (one settings model per
learner kind), :mod:`~kickctl.regimen.schema.stages` (a stage: conditions, demonstrations, stopping rule,
policy search) and :mod:`~kickctl.regimen.schema.regimen` (the regimen, its evaluation and goal).
"""

from __future__ import annotations

from kickctl.regimen.schema.learners import (BoTorchSpec, CMAESSpec, DEFAULT_LEARNER_KIND, GPForwardSpec,
                                             GPInverseSpec, LEARNERS, LearnerChoice, LearnerSpec, RL_KINDS, SB3Spec,
                                             SB3_ALGOS, default_learner)
from kickctl.regimen.schema.stages import (BackendDemos, CREPSSpec, ConditionValue, DemonstrationSpec, ExplicitDemo,
                                           GOAL_LOOP_FIELDS, GPREPSSpec, POLICY_SEARCHES, PerturbDemos, PredictedErrorStop, ProwessStop,
                                           StageSpec, StopCalibration, StopChoice)
from kickctl.regimen.schema.regimen import EvaluationSpec, GoalSpec, Regimen

__all__ = [
    "LearnerSpec", "GPInverseSpec", "GPForwardSpec", "BoTorchSpec", "LearnerChoice", "LEARNERS", "CREPSSpec",
    "GPREPSSpec", "POLICY_SEARCHES", "PerturbDemos", "ExplicitDemo", "BackendDemos", "DemonstrationSpec", "StageSpec", "EvaluationSpec", "Regimen",
    "ConditionValue", "GoalSpec", "SB3Spec", "CMAESSpec", "RL_KINDS", "SB3_ALGOS", "GOAL_LOOP_FIELDS",
]
