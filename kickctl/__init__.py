"""kickctl: memory-based learning of kicking motion primitives in a few hundred trials."""

__version__ = "0.1.0"

from kickctl.learning.lwr import LocallyWeightedRegression  # noqa: E402

__all__ = ["LocallyWeightedRegression", "__version__"]
