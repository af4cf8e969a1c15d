"""numba's on-disk cache of the GP's compiled functions, filled once before the test processes start
(a plain helper, called by ``tests/conftest.py``).

The four functions (:mod:`kickctl.learning.gp.compiled`, :mod:`kickctl.learning.gp.compiled_likelihood`)
compile in about 9 s of one core, once per installation: every later process loads them. In a fresh clone
the cache is empty, and each process that fits or solves a GP before the first compile has written it (the
two test workers and the CLI processes their first tests start) compiled them all again, about 20 s of the
suite's wall time. Filling it first, in one process, makes that one compile. A checkout whose cache is
current pays only the check.
"""

from __future__ import annotations


def _functions():
    from kickctl.learning.gp.compiled import _eigh, proximal_newton
    from kickctl.learning.gp.compiled_likelihood import lml_gradient, lml_kernel

    return proximal_newton, _eigh, lml_kernel, lml_gradient


def is_current() -> bool:
    """Whether every function has a cached compile for its source as it is now (numba's index of the file:
    it is empty when the source's stamp changed). Any doubt reads as not current."""
    try:
        return all(len(f._cache._cache_file._load_index()) > 0 for f in _functions())
    except Exception:  # numba's cache internals moved: warm anyway, which is always correct
        return False


def fill() -> None:
    """Compile (and so cache) the functions with the argument types the learners pass: a GP forward model
    fitted (the likelihood) and solved (the proximal Newton rounds, their eigensolver), each output layout."""
    import numpy as np

    import kickctl.learning.gp as gp
    from tests.support.gp_data import gp_data

    X0, H, XF = gp_data(16, seed=0)
    for outputs in ("separate", "shared"):
        model = gp.GPForward(outputs=outputs, seed=0).fit(X0, H, XF)
        model.solve(X0[0], XF[0], np.zeros(4), np.ones(4), rng=np.random.default_rng(0))


def ensure() -> None:
    if not is_current():
        fill()
