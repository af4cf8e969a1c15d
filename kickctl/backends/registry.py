"""The registry of backends: their names (:data:`BACKENDS`) and :func:`make_backend`.

Code outside the backends asks the registry for a backend by name and programs against the
contract (:mod:`kickctl.backends.contract`); it imports no concrete backend (the layer check,
:mod:`kickctl.layers`, says who may). The registry itself names the backends by string and
imports one on first use, so that, say, the analytic backend works without pybullet's import
cost.
"""

from __future__ import annotations

import inspect
from importlib import import_module

from kickctl.backends.contract import Backend
from kickctl.tasks import Task, get_task

__all__ = ["BACKENDS", "make_backend", "options_of"]

#: backend name -> "module:Class"; imported lazily so that, say, the analytic
#: backend works without pybullet's import cost.
BACKENDS: dict[str, str] = {
    "analytic": "kickctl.backends.analytic:AnalyticBackend",
    "pybullet": "kickctl.backends.pybullet:PyBulletBackend",
    "hardware": "kickctl.backends.hardware:HardwareBackend",
}


def make_backend(name: str, task: Task | str, **options) -> Backend:
    """Create backend ``name`` for ``task``: a :class:`~kickctl.tasks.Task` (a regimen's, as
    :func:`kickctl.tasks.task_of` gives it: its goal moved, its ranges narrowed) or the name of
    one of :data:`kickctl.tasks.TASKS`."""
    try:
        target = BACKENDS[name]
    except KeyError:
        raise ValueError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}") from None
    module, cls = target.split(":")
    klass = getattr(import_module(module), cls)
    known = options_of(klass)
    for key in options:
        if known is not None and key not in known:
            raise ValueError(f"backend_options.{key}: the {name} backend has no option {key!r} "
                             f"(its options: {', '.join(sorted(known))})")
    return klass(get_task(task) if isinstance(task, str) else task, **options)


def options_of(klass) -> set[str] | None:
    """The keyword options a backend class takes (``ACCEPTED_OPTIONS`` adds those it tolerates
    through ``**kwargs``); None if it takes any."""
    params = inspect.signature(klass.__init__).parameters
    names = {n for n, p in params.items() if n not in ("self", "task")
             and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        extra = getattr(klass, "ACCEPTED_OPTIONS", None)
        return None if extra is None else names | set(extra)
    return names
