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

__version__ = "0.1.0"

__all__ = ["train", "resume", "evaluate", "sweep", "compare", "LocallyWeightedRegression", "__version__"]

#: the API's functions, served from kickctl.api
_API = ("train", "resume", "evaluate", "sweep", "compare")

# the Gymnasium environments' ids, registered when gymnasium is (or gets) imported; imports neither
import kickctl.gym  # noqa: E402,F401


def __getattr__(name):
    # Imported on first use so that `import kickctl` (the CLI's start-up) stays cheap.
    if name in _API:
        from kickctl import api

        return getattr(api, name)
    if name == "LocallyWeightedRegression":
        from kickctl.learning.estimator import LocallyWeightedRegression

        return LocallyWeightedRegression
    raise AttributeError(f"module 'kickctl' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
