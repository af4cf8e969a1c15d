"""Backends: worlds that execute kicks. See :mod:`kickctl.backends.base`."""

from __future__ import annotations

from importlib import import_module

from kickctl.backends.base import Backend, Demonstration, ParameterSpace, TrialOutcome
from kickctl.tasks import get_task

__all__ = ["Backend", "Demonstration", "ParameterSpace", "TrialOutcome", "BACKENDS", "make_backend"]

#: backend name -> "module:Class"; imported lazily so that, say, the analytic
#: backend works without pybullet's import cost.
BACKENDS: dict[str, str] = {
    "analytic": "kickctl.backends.analytic:AnalyticBackend",
    "pybullet": "kickctl.backends.pybullet:PyBulletBackend",
    "hardware": "kickctl.backends.hardware:HardwareBackend",
}


def make_backend(name: str, task: str, **options) -> Backend:
    """Create backend ``name`` for task ``task`` ("rolling" or "stand")."""
    try:
        target = BACKENDS[name]
    except KeyError:
        raise ValueError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}") from None
    module, cls = target.split(":")
    return getattr(import_module(module), cls)(get_task(task), **options)
