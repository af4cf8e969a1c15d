"""kickctl: memory-based learning of kicking motion primitives in a few hundred trials."""

__version__ = "0.1.0"

__all__ = ["LocallyWeightedRegression", "__version__"]

# the Gymnasium environments' ids, registered when gymnasium is (or gets) imported; imports neither
import kickctl.gym  # noqa: E402,F401


def __getattr__(name):
    # Imported on first use so that `import kickctl` (the CLI's start-up) stays cheap.
    if name == "LocallyWeightedRegression":
        from kickctl.learning.estimator import LocallyWeightedRegression

        return LocallyWeightedRegression
    raise AttributeError(f"module 'kickctl' has no attribute {name!r}")
