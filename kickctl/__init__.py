"""kickctl: memory-based learning of kicking motion primitives in a few hundred trials.

The Python API (:mod:`kickctl.api`), one function per use case, each taking its command's options as
keyword arguments and returning what it made::

    import kickctl

    trained = kickctl.train("regimens/stand-kick.yaml", backend="analytic", seed=17, episodes=2)
    table = kickctl.evaluate(trained.run)              # each episode's evaluation
    kickctl.compare(trained.run, "runs/other").rows    # statistics per run, rank tests between them

:func:`train`, :func:`resume` (a run or a sweep), :func:`evaluate`, :func:`sweep`, :func:`compare`;
and the estimator :class:`LocallyWeightedRegression` (scikit-learn's interface).
"""

import sys as _sys
import types as _types

__version__ = "0.1.0"

__all__ = ["train", "resume", "evaluate", "sweep", "compare", "LocallyWeightedRegression", "__version__"]

#: the API's functions, served from kickctl.api
_API = ("train", "resume", "evaluate")
#: the API's functions that share their name with a module of the package: the module, callable
_MODULES_TOO = ("sweep", "compare")


class _UseCaseModule(_types.ModuleType):
    """A module whose name is also one of the API's functions (:mod:`kickctl.sweep`, :mod:`kickctl.compare`):
    calling it calls that function of :mod:`kickctl.api`, so ``kickctl.sweep(...)`` is
    :func:`kickctl.api.sweep` and ``from kickctl import sweep`` still gives the module its code imports.
    (The import system sets ``kickctl.sweep`` to the module whenever it is loaded; a plain function
    of the same name here would not survive that.)"""

    def __call__(self, *args, **kwargs):
        from kickctl import api

        return getattr(api, self.__name__.rpartition(".")[2])(*args, **kwargs)


class _Package(_types.ModuleType):
    """The package, which makes :mod:`kickctl.sweep` and :mod:`kickctl.compare` callable as the import
    system binds them here (it does when either is first loaded, by whatever import)."""

    def __setattr__(self, name, value):
        if name in _MODULES_TOO and isinstance(value, _types.ModuleType):
            value.__class__ = _UseCaseModule
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package

# the Gymnasium environments' ids, registered when gymnasium is (or gets) imported; imports neither
import kickctl.gym  # noqa: E402,F401


def __getattr__(name):
    # Imported on first use so that `import kickctl` (the CLI's start-up) stays cheap.
    if name in _API:
        from kickctl import api

        return getattr(api, name)
    if name in _MODULES_TOO:
        import importlib

        return importlib.import_module(f"kickctl.{name}")
    if name == "LocallyWeightedRegression":
        from kickctl.learning.estimator import LocallyWeightedRegression

        return LocallyWeightedRegression
    raise AttributeError(f"module 'kickctl' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
