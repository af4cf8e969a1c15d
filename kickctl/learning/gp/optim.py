"""The optimiser both models share: projected Newton over boxes, many problems advanced together.

:func:`box_newton` polishes the likelihood's optimum (:mod:`kickctl.learning.gp.likelihood`)
and is the numpy reference of the forward model's solve (:mod:`kickctl.learning.gp.forward`,
compiled in :func:`kickctl.learning.gp.compiled.proximal_newton`); :func:`first_of_tied` is
how the starts of either compete.
"""

from __future__ import annotations

import numpy as np

__all__ = ["box_newton", "first_of_tied", "TIE"]

#: Starts whose J (without the regulariser) are within ``TIE[0] + TIE[1] * |J_min|`` of the least are tied:
#: the first of them (data starts before random ones, in their order) wins, so rounding cannot flip the choice.
#: Starts that end in one valley stop at different points of it (each nearest its own start), whose J differ
#: by ~1e-8 relative; rounding moves J by ~1e-12 relative, so with 1e-9 another BLAS flipped a condition's
#: winner (h 1e-5 apart). 1e-6 calls them tied; a flip then needs J differences within 1e-12 of 1e-6.
#: The hyper-parameter optimisation's starts compete the same way.
TIE = (1e-12, 1e-6)


def first_of_tied(values: np.ndarray) -> int:
    """The index of the first of ``values`` (1-D) tied with the least (:data:`TIE`)."""
    best = values.min()
    return int(np.flatnonzero(values <= best + TIE[0] + TIE[1] * abs(best))[0])


def box_newton(fun, X, low, high, *, maxiter: int, xtol: float, halvings: int, max_step: float, floor: float,
                near: float):
    """Minimise m independent smooth functions over boxes by projected Newton (Bertsekas 1982), together.

    ``fun(idx, X, order)`` gives, for the rows ``idx`` at the points X (k, e),
    the values (k,), and with ``order`` 2 the gradients (k, e) and Hessians
    (k, e, e). Each row: the components at a bound with the gradient pushing
    out are held; on the others the step is ``-H^-1 g`` with H's eigenvalues
    replaced by their absolute values, floored at ``floor`` (so the step
    descends where the function is not convex), shortened to at most
    ``max_step`` in every component (the box is the unit cube in normalised h),
    projected into the box and halved until Armijo's condition holds -- or,
    for a step shorter than ``near`` (where the function's decrease is below
    what rounding lets it show), if the projected gradient's squared norm
    falls by 4 (one try: it fails only at the minimiser, to rounding).
    A row stops when its step is below ``xtol`` (max norm), it does not move or
    the step search fails: a Newton iteration then ends at its minimiser to
    rounding, not at a tolerance's distance from it.

    Returns the points (m, e), their values (m,) and the iterations of each row (m,).
    """
    m, e = X.shape
    X = np.clip(X, low, high)
    f, g, H = fun(np.arange(m), X, 2)
    running = np.ones(m, bool)
    iterations = np.zeros(m, int)
    diag = np.arange(e)

    def pgrad(x, gr, lo, hi):
        return np.einsum("me,me->m", *(2 * [x - np.clip(x - gr, lo, hi)]))

    for _ in range(maxiter):
        idx = np.flatnonzero(running)
        if idx.size == 0:
            break
        x, fi, gi, Hi, lo, hi = X[idx], f[idx], g[idx], H[idx], low[idx], high[idx]
        held = ((x <= lo) & (gi > 0)) | ((x >= hi) & (gi < 0))
        free = ~held
        Hm = np.where(free[:, :, None] & free[:, None, :], Hi, 0.0)
        Hm[:, diag, diag] += held
        lam, Q = np.linalg.eigh(Hm)
        lam = np.maximum(np.abs(lam), floor)
        step = -np.einsum("mij,mj->mi", Q, np.einsum("mji,mj->mi", Q, np.where(free, gi, 0.0)) / lam)
        step[held] = 0.0
        longest = np.abs(step).max(axis=1)
        step *= np.where(longest > max_step, max_step / np.maximum(longest, 1e-300), 1.0)[:, None]
        converged = np.abs(np.clip(x + step, lo, hi) - x).max(axis=1) <= xtol
        pg = pgrad(x, gi, lo, hi)
        t_len = np.ones(len(idx))
        accepted = np.zeros(len(idx), bool)
        nx, nf, ng, nH = x.copy(), fi.copy(), gi.copy(), Hi.copy()
        failed = np.zeros(len(idx), bool)
        for _ in range(halvings):
            t = np.flatnonzero(~converged & ~accepted & ~failed)
            if t.size == 0:
                break
            xt = np.clip(x[t] + t_len[t, None] * step[t], lo[t], hi[t])
            ft, gt, Ht = fun(idx[t], xt, 2)
            dx = xt - x[t]
            ok = ft <= fi[t] + 1e-4 * np.einsum("me,me->m", gi[t], dx)
            short = np.abs(dx).max(axis=1) <= near
            ok |= short & (pgrad(xt, gt, lo[t], hi[t]) <= 0.25 * pg[t])
            a = t[ok]
            nx[a], nf[a], ng[a], nH[a] = xt[ok], ft[ok], gt[ok], Ht[ok]
            accepted[a] = True
            failed[t[~ok & short]] = True  # at the minimiser to rounding: halving would not help
            t_len[t[~ok]] *= 0.5
        iterations[idx[accepted]] += 1
        X[idx], f[idx], g[idx], H[idx] = nx, nf, ng, nH
        moved = np.abs(nx - x).max(axis=1) > 0
        running[idx[converged | ~accepted | ~moved]] = False
    return X, f, iterations
