"""The likelihood's n^2 loops, compiled by numba: the kernel matrices and the gradient's sums.

:func:`kickctl.learning.gp.likelihood._neg_lml` calls them around LAPACK's
factorisation, solve and inverse; :func:`~kickctl.learning.gp.likelihood._neg_lml_numpy`
is the same in numpy, the reference they are tested against. Each element is
computed once, with no n^2 temporaries beyond the results, reading the inputs in
memory order. The compiled code is cached on disk (``cache=True``), as
:mod:`kickctl.learning.gp.compiled`'s.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["lml_kernel", "lml_gradient"]


@njit(cache=True, nogil=True)
def lml_kernel(theta, D, jitter):
    """``c exp(-sum_k D[k] / (2 l_k^2))`` (n, n) and the same plus ``(noise + jitter) I``, for the log
    hyper-parameters theta (log c, log l_1..d, log noise) and the squared input differences D (d, n, n):
    the kernel matrices of :func:`kickctl.learning.gp.likelihood._neg_lml`, each element computed once for both
    triangles (symmetric to the last bit)."""
    d, n, _ = D.shape
    c = math.exp(theta[0])
    noise = math.exp(theta[d + 1])
    inv_l2 = np.empty(d)
    for k in range(d):
        inv_l2[k] = math.exp(-2.0 * theta[1 + k])
    # the sums over k component by component, so that every pass reads D[k] in memory order
    acc = np.empty((n, n))
    for a in range(n):
        for b in range(a + 1):
            acc[a, b] = 0.0
    for k in range(d):
        f = inv_l2[k]
        for a in range(n):
            for b in range(a + 1):
                acc[a, b] += f * D[k, a, b]
    cE = np.empty((n, n))
    K = np.empty((n, n))
    for a in range(n):
        for b in range(a + 1):
            v = c * math.exp(-0.5 * acc[a, b])
            cE[a, b] = v
            cE[b, a] = v
            K[a, b] = v
            K[b, a] = v
        K[a, a] += noise + jitter
    return K, cE


@njit(cache=True, nogil=True)
def lml_gradient(theta, D, cE, alpha, Kinv):
    """The gradient of the log marginal likelihood (Rasmussen & Williams eq. 5.9) with respect to the log
    hyper-parameters, from ``K^-1`` (its lower triangle: ``Kinv[a, b]`` for a >= b, as LAPACK's potri
    leaves it), ``alpha = K^-1 y`` (n, q), the kernel without noise cE and D: ``0.5 tr((alpha alpha^T -
    q K^-1) dK/dtheta)``, summed over the q columns."""
    d, n, _ = D.shape
    q = alpha.shape[1]
    noise = math.exp(theta[d + 1])
    grad = np.empty(d + 2)
    # pair (a, b), a >= b, is read as Kinv[a, b] (potri's Fortran order: contiguous in a) and, the matrices
    # being symmetric, as cE[b, a] and D[k, b, a] (C order: contiguous in a); W[b, a] holds its weight,
    # counted twice off the diagonal
    W = np.empty((n, n))
    trace = 0.0
    total = 0.0
    for b in range(n):
        for a in range(b, n):
            inner = -q * Kinv[a, b]
            for j in range(q):
                inner += alpha[a, j] * alpha[b, j]
            if a == b:
                trace += inner
                W[b, a] = inner * cE[b, a]
            else:
                W[b, a] = 2.0 * inner * cE[b, a]
            total += W[b, a]
    grad[0] = total
    for k in range(d):
        acc = 0.0
        for b in range(n):
            for a in range(b, n):
                acc += W[b, a] * D[k, b, a]
        grad[1 + k] = acc
    grad[0] *= 0.5
    for k in range(d):
        grad[1 + k] *= 0.5 * math.exp(-2.0 * theta[1 + k])
    grad[d + 1] = 0.5 * noise * trace
    return grad
