"""The refit schedule: the data sizes at which the hyper-parameters are optimised.

A hyper-parameter optimisation costs O(N^3) per likelihood evaluation and
takes tens to hundreds of them, so it runs only at the *refit sizes*
``s_0 = refit_start`` and ``s_{j+1} = max(s_j + 1, ceil(refit_growth * s_j))``
(:func:`refit_sizes`; with the defaults 8, 10, 13, 17, 22, 28, 35, 44, ...).
The model for N experiences uses the kernel optimised on the first
``s = last_refit_size(N)`` of them and the posterior of all N under that
kernel (one Cholesky factorisation, :class:`~kickctl.learning.gp.posterior._Factor`).
Below ``refit_start`` the initial kernel is used unoptimised. The optimisation
at ``s_j`` starts from the optimum at ``s_{j-1}`` and from the initial kernel
(the chain of all refit sizes up to s is run when a model is built from
scratch, each step cached per data prefix:
:class:`~kickctl.learning.gp.likelihood.RefitCache`); the first one's restarts
are drawn from a seed derived from the model's seed, the refit size and the
output, so:

    the model for N experiences is a pure function of (seed, first
    ``last_refit_size(N)`` experiences, all N experiences).

A model fitted once on the first t experiences of a log therefore predicts
bit for bit what the model fed those experiences one at a time predicted after
the t-th (tested). ``fit`` keeps the last optimised kernel while the data keep
the same first ``s`` rows, so feeding a growing memory costs one Cholesky
update per trial plus an optimisation at each refit size.
"""

from __future__ import annotations

import math
from numbers import Integral

__all__ = ["refit_sizes", "last_refit_size", "carried_refit_sizes", "check_schedule"]
def refit_sizes(n: int, *, start: int = 8, growth: float = 1.25) -> list[int]:
    """Data sizes up to ``n`` at which the hyper-parameters are optimised.

    ``s_0 = start``, ``s_{j+1} = max(s_j + 1, ceil(growth * s_j))``.

    Parameters
    ----------
    n : int
        Largest data size of interest.
    start : int, default 8
        First optimisation size (>= 1).
    growth : float, default 1.25
        Factor by which the data must grow before the next optimisation (> 1).

    Returns
    -------
    list of int
        Ascending, all ``<= n`` (empty if ``n < start``).

    Examples
    --------
    >>> refit_sizes(50)
    [8, 10, 13, 17, 22, 28, 35, 44]
    """
    check_schedule(start, growth)
    sizes, s = [], int(start)
    while s <= n:
        sizes.append(s)
        s = max(s + 1, math.ceil(growth * s))
    return sizes


def last_refit_size(n: int, *, start: int = 8, growth: float = 1.25) -> int | None:
    """The largest refit size ``<= n`` (:func:`refit_sizes`), or None if ``n < start``."""
    sizes = refit_sizes(n, start=start, growth=growth)
    return sizes[-1] if sizes else None


def carried_refit_sizes(n: int, carried: int, *, start: int = 8, growth: float = 1.25) -> list[int]:
    """Refit sizes up to ``n`` of a model whose first ``carried`` experiences come from another run
    (``--init-from``): :func:`refit_sizes` of the carried ones and ``carried`` itself, then
    ``carried + refit_sizes(n - carried, start=1)``, so that the hyper-parameters (among them how much
    the two worlds agree) are optimised again after each of the first own experiences, not only when the
    carried and own data together have grown by ``growth``.

    Examples
    --------
    >>> carried_refit_sizes(40, 20)
    [8, 10, 13, 17, 20, 21, 22, 23, 24, 25, 27, 29, 32, 35, 39]
    >>> carried_refit_sizes(30, 0) == refit_sizes(30)
    True
    """
    if carried <= 0:
        return refit_sizes(n, start=start, growth=growth)
    sizes = refit_sizes(min(n, carried), start=start, growth=growth)
    if n >= carried and (not sizes or sizes[-1] != carried):
        sizes.append(carried)
    return sizes + [carried + k for k in refit_sizes(n - carried, start=1, growth=growth)]


def check_schedule(start, growth) -> None:
    """Raise ValueError unless ``start`` is a whole number >= 1 and ``growth`` a number > 1."""
    if isinstance(start, bool) or not isinstance(start, Integral) or start < 1:
        raise ValueError(f"refit_start must be a whole number >= 1 (got {start!r})")
    if not (isinstance(growth, (int, float)) and math.isfinite(growth) and growth > 1):
        raise ValueError(f"refit_growth must be a number > 1 (got {growth!r})")
