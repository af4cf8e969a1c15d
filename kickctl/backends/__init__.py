"""Backends: worlds that execute kicks.

The package serves the contract's core names (:mod:`kickctl.backends.contract`: what a backend
is, what a trial returns) and the registry's (:mod:`kickctl.backends.registry`: the backends by
name and :func:`make_backend`). The concrete backends (``analytic``, ``pybullet/``,
``hardware/``) are reached through the registry; :mod:`kickctl.layers` says which modules may
import one directly.
"""

from __future__ import annotations

from kickctl.backends.contract import Backend, Demonstration, ParameterSpace, Reach, TrialOutcome
from kickctl.backends.registry import BACKENDS, make_backend

__all__ = ["Backend", "Demonstration", "ParameterSpace", "Reach", "TrialOutcome", "BACKENDS", "make_backend"]
