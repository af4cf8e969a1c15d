"""The forward model's solve compiled by numba: one function by design (numba compiles a nested one far slower).

:meth:`kickctl.learning.gp.GPForward.solve` minimises, from several starts,
``J(h) / unit + rho ||h - anchor||^2`` over a box, where ``J`` is the stacked
posterior's squared miss plus the weighted latent variance
(:meth:`kickctl.learning.gp.posterior._Stack.objective`), by proximal rounds of a
projected Newton method (:func:`kickctl.learning.gp.optim.box_newton`). Both are
written there in numpy, as the reference. At the sizes of a trial each numpy
call works on a few hundred numbers, so the numpy solve's time is interpreter
overhead, not arithmetic (docs/architecture.md, *Measurements behind the GP
models*).

:func:`proximal_newton` is the same computation, step by step, compiled by
numba: the same kernel rows, the same matrix products (BLAS, through numba's
``np.dot``, over all rows evaluated at once), the same held components,
eigenvalue floor, step cap, Armijo test and stopping rules, in the same order.
The order of some sums differs and the small eigenproblems are solved by
Jacobi rotations instead of LAPACK, so results agree with the reference to
rounding (tested: end points, values, gradients and Hessians of the two; the
recorded episodes replay trial by trial). ``benchmarks/bench_gp_forward.py``
times both paths in one run.

It is one function, its objective written once inside the loop (the row copies
inlined): numba re-optimises a called function's code inside every caller, so
the nested version took longer to compile. The compiled code is cached on disk
(``cache=True``: next to this file, or in the user's cache folder where that is
read-only), so a machine compiles it once per installation and every later
process loads it. :func:`_eigh` stays in this file: numba checks a cached
function against its own file only, so a callee in another file could change
without the caller being compiled again.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["proximal_newton"]


@njit(cache=True, nogil=True)
def _eigh(A):
    """Eigenvalues and eigenvectors (columns) of the small symmetric matrix A by cyclic Jacobi rotations
    (Golub & Van Loan, *Matrix Computations*, 4th ed., algorithm 8.5.3, with Rutishauser's stable rotation
    formulas), to full precision: rotations stop when every off-diagonal element is negligible next to its
    diagonal pair. A is left unchanged."""
    e = A.shape[0]
    a = np.empty((e, e))
    Q = np.empty((e, e))
    for p in range(e):
        for q in range(e):
            a[p, q] = A[p, q]
            Q[p, q] = 1.0 if p == q else 0.0
    for _sweep in range(100):
        off = 0.0
        for p in range(e):
            for q in range(p + 1, e):
                off = max(off, abs(a[p, q]))
        if off == 0.0:
            break
        rotated = False
        for p in range(e - 1):
            for q in range(p + 1, e):
                apq = a[p, q]
                if apq == 0.0 or abs(apq) <= 1e-300:
                    continue
                app, aqq = a[p, p], a[q, q]
                if abs(apq) <= 2.2e-16 * 1e-2 * math.sqrt(abs(app * aqq)) and app * aqq != 0.0:
                    a[p, q] = a[q, p] = 0.0
                    continue
                rotated = True
                theta = (aqq - app) / (2.0 * apq)
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                tau = s / (1.0 + c)
                a[p, p] = app - t * apq
                a[q, q] = aqq + t * apq
                a[p, q] = a[q, p] = 0.0
                for r in range(e):
                    if r != p and r != q:
                        arp, arq = a[r, p], a[r, q]
                        a[r, p] = a[p, r] = arp - s * (arq + tau * arp)
                        a[r, q] = a[q, r] = arq + s * (arp - tau * arq)
                for r in range(e):
                    qrp, qrq = Q[r, p], Q[r, q]
                    Q[r, p] = qrp - s * (qrq + tau * qrp)
                    Q[r, q] = qrq + s * (qrp - tau * qrq)
        if not rotated:
            break
    lam = np.empty(e)
    for p in range(e):
        lam[p] = a[p, p]
    return lam, Q


@njit(cache=True, nogil=True, inline="always")
def _put(f, x, g, H, i, f2, x2, g2, H2, j):
    """Row i of the point, value, gradient and Hessian arrays (f, x, g, H) := row j of (f2, x2, g2, H2)."""
    e = x.shape[1]
    f[i] = f2[j]
    for c in range(e):
        x[i, c] = x2[j, c]
        g[i, c] = g2[j, c]
        for c2 in range(e):
            H[i, c, c2] = H2[j, c, c2]


@njit(cache=True, nogil=True)
def proximal_newton(X, Linv, alpha, y_mean, y_std, s2, constant, length, X0, T, start, low, high, w, unit,
                    rho, rounds, maxiter, xtol, halvings, max_step, floor, near):
    """The solve's proximal rounds of :func:`kickctl.learning.gp.optim.box_newton` on the stacked objective.

    The posteriors: X (n, d) the inputs; per posterior p, ``Linv[p] = L^-1`` (n, n), ``alpha[p]`` (n, q),
    ``y_mean[p]`` and ``y_std[p]`` (q,), ``s2[p] = sum y_std[p]^2``, ``constant[p]`` and ``length[p]``
    (d,). Row i (a start of a condition) has the x0 ``X0[i]`` (d0,), the target ``T[i]`` (P q,) and the
    box ``low[i] .. high[i]`` (e,), e = d - d0, and begins at ``start[i]`` (clipped), anchored there;
    each round runs the projected Newton method to its end and re-anchors at the end point (but the
    last). ``maxiter=0`` evaluates at the starts.

    Returns the end points (m, e), the values there (m,) with their gradients (m, e) and Hessians
    (m, e, e), all of ``J / unit + rho ||h - anchor||^2`` at the last anchor (m, e), which is returned
    too, and the Newton iterations of each row over all rounds (m,)."""
    P, n, q = alpha.shape
    m, e = start.shape
    d0 = X0.shape[1]
    d = d0 + e
    Xr = np.empty((m, e))
    for i in range(m):
        for c in range(e):
            Xr[i, c] = min(max(start[i, c], low[i, c]), high[i, c])
    anchor = np.empty((m, e))
    for i in range(m):
        for c in range(e):
            anchor[i, c] = Xr[i, c]
    iterations = np.empty(m, np.int64)
    f = np.empty(m)
    g = np.empty((m, e))
    H = np.empty((m, e, e))
    # one Newton iteration's state, by row
    # (every element is written before it is read; np.empty alone keeps numba's compile time down)
    step = np.empty((m, e))
    held = np.empty((m, e), np.bool_)
    converged = np.empty(m, np.bool_)
    accepted = np.empty(m, np.bool_)
    failed = np.empty(m, np.bool_)
    active = np.empty(m, np.bool_)  # running at the iteration's start
    running = np.empty(m, np.bool_)
    pg = np.empty(m)
    t_len = np.empty(m)
    for i in range(m):
        iterations[i] = 0
    nx = np.empty((m, e))
    nf = np.empty(m)
    ng = np.empty((m, e))
    nH = np.empty((m, e, e))
    # the rows to evaluate next and their points
    rows = np.empty(m, np.int64)
    pts = np.empty((m, e))
    # the objective's work arrays
    Kz = np.empty((m, n))
    G = np.empty((m, n, e))
    r = np.empty((m, q))
    dmean = np.empty((m, e, q))
    Jb = np.empty(m)
    gb = np.empty((m, e))
    Hb = np.empty((m, e, e))
    for rnd in range(rounds):
        nr = m
        for i in range(m):
            rows[i] = i
            for c in range(e):
                pts[i, c] = Xr[i, c]
        at_start = True
        it = 0
        halving = 0
        while True:
            # ---- the objective, J / unit + rho ||h - anchor||^2, its gradient and Hessian at rows[:nr] ----
            Zb = np.empty((nr, d))
            for i in range(nr):
                for c in range(d0):
                    Zb[i, c] = X0[rows[i], c]
                for c in range(e):
                    Zb[i, d0 + c] = pts[i, c]
            for i in range(nr):
                Jb[i] = 0.0
                for c in range(e):
                    gb[i, c] = 0.0
                    for c2 in range(e):
                        Hb[i, c, c2] = 0.0
            for p in range(P):
                cp = constant[p]
                for i in range(nr):
                    for a in range(n):
                        acc = 0.0
                        for k in range(d):
                            t = (X[a, k] - Zb[i, k]) / length[p, k]
                            acc += t * t
                            if k >= d0:
                                G[i, a, k - d0] = t / length[p, k]
                        Kz[i, a] = cp * math.exp(-0.5 * acc)
                mu = np.empty((nr, q))
                for i in range(nr):
                    for j in range(q):
                        acc = 0.0
                        for a in range(n):
                            acc += Kz[i, a] * alpha[p, a, j]
                        mu[i, j] = acc
                for i in range(nr):
                    for j in range(q):
                        r[i, j] = y_mean[p, j] + y_std[p, j] * mu[i, j] - T[rows[i], p * q + j]
                        Jb[i] += r[i, j] * r[i, j]
                # typed on both branches, read only where w > 0 (which replaces them): empty placeholders
                VB = np.empty((0, 0))
                W = np.empty((0, 0))
                if w > 0:
                    # L^-1 [k, dk] in one product (Linv is read once: at N = 400 these products are bound
                    # by memory, not arithmetic): columns i of L^-1 k, then nr + i e + k of L^-1 dk
                    KD = np.empty((n, nr * (e + 1)))
                    for a in range(n):
                        for i in range(nr):
                            KD[a, i] = Kz[i, a]
                            for k in range(e):
                                KD[a, nr + i * e + k] = Kz[i, a] * G[i, a, k]
                    VB = np.dot(Linv[p], KD)
                    V = np.empty((n, nr))
                    for a in range(n):
                        for i in range(nr):
                            V[a, i] = VB[a, i]
                    W = np.dot(Linv[p].T, V)  # K^-1 k, (n, nr)
                    for i in range(nr):
                        acc = 0.0
                        for a in range(n):
                            acc += VB[a, i] * VB[a, i]
                        Jb[i] += w * s2[p] * max(cp - acc, 0.0)
                for i in range(nr):
                    # the mean's gradient, and its Hessian summed over the outputs first (as the reference)
                    for k in range(e):
                        for j in range(q):
                            dmean[i, k, j] = 0.0
                    rymu = 0.0
                    for j in range(q):
                        rymu += r[i, j] * y_std[p, j] * mu[i, j]
                    for a in range(n):
                        ca = 0.0
                        for j in range(q):
                            ca += r[i, j] * y_std[p, j] * alpha[p, a, j]
                        ca *= Kz[i, a]
                        for k in range(e):
                            dk = Kz[i, a] * G[i, a, k]
                            for j in range(q):
                                dmean[i, k, j] += dk * alpha[p, a, j]
                            gk = G[i, a, k] * ca
                            for k2 in range(e):
                                Hb[i, k, k2] += 2.0 * gk * G[i, a, k2]
                    for k in range(e):
                        acc = 0.0
                        for j in range(q):
                            dmean[i, k, j] *= y_std[p, j]
                            acc += dmean[i, k, j] * r[i, j]
                        gb[i, k] += 2.0 * acc
                        Hb[i, k, k] -= 2.0 * rymu / (length[p, d0 + k] * length[p, d0 + k])
                    for k in range(e):
                        for k2 in range(e):
                            acc = 0.0
                            for j in range(q):
                                acc += dmean[i, k, j] * dmean[i, k2, j]
                            Hb[i, k, k2] += 2.0 * acc
                if w > 0:
                    fw = 2.0 * w * s2[p]
                    for i in range(nr):
                        sk = 0.0
                        for a in range(n):
                            wk = W[a, i] * Kz[i, a]
                            sk += wk
                            for k in range(e):
                                gb[i, k] -= fw * Kz[i, a] * G[i, a, k] * W[a, i]
                                bk = VB[a, nr + i * e + k]
                                gk = G[i, a, k] * wk
                                for k2 in range(e):
                                    Hb[i, k, k2] -= fw * (bk * VB[a, nr + i * e + k2] + gk * G[i, a, k2])
                        for k in range(e):
                            Hb[i, k, k] += fw * sk / (length[p, d0 + k] * length[p, d0 + k])
            for i in range(nr):
                acc = 0.0
                for c in range(e):
                    dev = pts[i, c] - anchor[rows[i], c]
                    acc += dev * dev
                    gb[i, c] = gb[i, c] / unit + 2.0 * rho * dev
                    for c2 in range(c, e):
                        s = 0.5 * (Hb[i, c, c2] + Hb[i, c2, c]) / unit
                        Hb[i, c, c2] = s
                        Hb[i, c2, c] = s
                    Hb[i, c, c] += 2.0 * rho
                Jb[i] = Jb[i] / unit + rho * acc
            # ---- what the values are for ----
            if at_start:
                for i in range(m):
                    f[i] = Jb[i]
                    for c in range(e):
                        g[i, c] = gb[i, c]
                        for c2 in range(e):
                            H[i, c, c2] = Hb[i, c, c2]
                    running[i] = True
                at_start = False
                begin = True
            else:  # the step search's trial points
                for tt in range(nr):
                    i = rows[tt]
                    slope = 0.0
                    longest = 0.0
                    for c in range(e):
                        dx = pts[tt, c] - Xr[i, c]
                        slope += g[i, c] * dx
                        longest = max(longest, abs(dx))
                    ok = Jb[tt] <= f[i] + 1e-4 * slope
                    short = longest <= near
                    if short and not ok:
                        pgt = 0.0
                        for c in range(e):
                            u = pts[tt, c] - min(max(pts[tt, c] - gb[tt, c], low[i, c]), high[i, c])
                            pgt += u * u
                        ok = pgt <= 0.25 * pg[i]
                    if ok:
                        _put(nf, nx, ng, nH, i, Jb, pts, gb, Hb, tt)
                        accepted[i] = True
                    else:
                        if short:
                            failed[i] = True  # at the minimiser to rounding: halving would not help
                        t_len[i] *= 0.5
                halving += 1
                begin = False
            # ---- the next points to evaluate: the step search's, or a new iteration's ----
            nr = 0
            done = False
            while nr == 0:
                if begin:
                    nact = 0
                    for i in range(m):
                        active[i] = running[i]
                        nact += running[i]
                    if it >= maxiter or nact == 0:
                        done = True
                        break
                    it += 1
                    halving = 0
                    for i in range(m):
                        if not active[i]:
                            continue
                        Hm = np.empty((e, e))
                        for c in range(e):
                            held[i, c] = ((Xr[i, c] <= low[i, c]) and (g[i, c] > 0)) or \
                                ((Xr[i, c] >= high[i, c]) and (g[i, c] < 0))
                        for c in range(e):
                            for c2 in range(e):
                                Hm[c, c2] = H[i, c, c2] if not held[i, c] and not held[i, c2] else 0.0
                            if held[i, c]:
                                Hm[c, c] += 1.0
                        lam, Q = _eigh(Hm)
                        longest = 0.0
                        for c in range(e):
                            acc = 0.0
                            for j in range(e):
                                pj = 0.0
                                for c2 in range(e):
                                    if not held[i, c2]:
                                        pj += Q[c2, j] * g[i, c2]
                                acc += Q[c, j] * pj / max(abs(lam[j]), floor)
                            step[i, c] = 0.0 if held[i, c] else -acc
                            longest = max(longest, abs(step[i, c]))
                        if longest > max_step:
                            scale = max_step / max(longest, 1e-300)
                            for c in range(e):
                                step[i, c] *= scale
                        moved = 0.0
                        pgi = 0.0
                        for c in range(e):
                            moved = max(moved, abs(min(max(Xr[i, c] + step[i, c], low[i, c]), high[i, c]) - Xr[i, c]))
                            u = Xr[i, c] - min(max(Xr[i, c] - g[i, c], low[i, c]), high[i, c])
                            pgi += u * u
                        converged[i] = moved <= xtol
                        pg[i] = pgi
                        t_len[i] = 1.0
                        accepted[i] = False
                        failed[i] = False
                        _put(nf, nx, ng, nH, i, f, Xr, g, H, i)
                    begin = False
                if halving < halvings:
                    for i in range(m):
                        if active[i] and not (converged[i] or accepted[i] or failed[i]):
                            rows[nr] = i
                            for c in range(e):
                                pts[nr, c] = min(max(Xr[i, c] + t_len[i] * step[i, c], low[i, c]), high[i, c])
                            nr += 1
                if nr == 0:  # the iteration ends
                    for i in range(m):
                        if not active[i]:
                            continue
                        moved = 0.0
                        for c in range(e):
                            moved = max(moved, abs(nx[i, c] - Xr[i, c]))
                        if accepted[i]:
                            iterations[i] += 1
                        _put(f, Xr, g, H, i, nf, nx, ng, nH, i)
                        if converged[i] or not accepted[i] or not moved > 0:
                            running[i] = False
                    begin = True
            if done:
                break
        if rnd < rounds - 1:
            for i in range(m):
                for c in range(e):
                    anchor[i, c] = Xr[i, c]
    return Xr, f, g, H, anchor, iterations
