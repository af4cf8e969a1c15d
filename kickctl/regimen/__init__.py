"""Regimens: training programmes, their schema and their files.

* :mod:`kickctl.regimen.schema` -- the pydantic models (:class:`Regimen`,
  :class:`StageSpec`, ...); what the learning layer imports. No YAML.
* :mod:`kickctl.regimen.load` -- reading regimen files, a package of four
  parts: YAML with source marks and input limits (``source``), ``extends:`` and
  ``--set`` (``compose``), errors as ``file:line:col`` (``messages``), checks
  against the task and the backend (``checks``); :func:`dump_regimen`.

Every public name of both is available here. The models are imported at once;
the loader (and with it PyYAML) only when one of its names is first asked for,
so that importing the schema, or this package, stays light.
"""

from __future__ import annotations

from kickctl.regimen.schema import (
    GOAL_LOOP_FIELDS, LEARNERS, POLICY_SEARCHES, BackendDemos, BoTorchSpec, ConditionValue, CREPSSpec, DemonstrationSpec, EvaluationSpec,
    ExplicitDemo, GoalSpec, GPForwardSpec, GPInverseSpec, GPREPSSpec, LearnerChoice, LearnerSpec, PerturbDemos, Regimen,
    RL_KINDS, SB3_ALGOS, CMAESSpec, SB3Spec, StageSpec,
)

__all__ = [
    "LearnerSpec", "GPInverseSpec", "GPForwardSpec", "BoTorchSpec", "LearnerChoice", "LEARNERS", "CREPSSpec",
    "GPREPSSpec", "POLICY_SEARCHES", "PerturbDemos", "ExplicitDemo", "BackendDemos", "DemonstrationSpec", "StageSpec", "EvaluationSpec", "Regimen",
    "ConditionValue", "GoalSpec", "SB3Spec", "CMAESSpec", "RL_KINDS", "SB3_ALGOS", "GOAL_LOOP_FIELDS",
    # served by kickctl.regimen.load, imported on first use (see __getattr__)
    "Source", "RegimenError", "RegimenIssue", "ResolvedRegimen", "format_path", "load_regimen",
    "resolve_regimen", "regimen_from_text", "check_against_backend", "parse_set", "dump_regimen",
]


def __getattr__(name: str):
    # only called for names not bound above, i.e. the loader's
    if name in __all__:
        from kickctl.regimen import load

        value = globals()[name] = getattr(load, name)
        return value
    raise AttributeError(f"module 'kickctl.regimen' has no attribute {name!r}")
