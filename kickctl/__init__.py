"""kickctl: memory-based learning of kicking motion primitives in a few hundred trials."""

__version__ = "0.1.0"

__all__ = ["LocallyWeightedRegression", "__version__"]


def __getattr__(name):
    # Imported on first use so that `import kickctl` (the CLI's start-up) stays cheap.
    if name == "LocallyWeightedRegression":
        from kickctl.learning.estimator import LocallyWeightedRegression

        return LocallyWeightedRegression
    raise AttributeError(f"module 'kickctl' has no attribute {name!r}")
