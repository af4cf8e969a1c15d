"""Locally weighted regression with PRESS-chosen neighbourhoods: one estimator, and the linear algebra only it uses.

The learner of the paper (section 2.2): to estimate ``h`` at a query ``x``, fit
a weighted local polynomial (affine by default) to the ``k`` stored points
nearest to ``x`` and evaluate it at ``x``. The neighbourhood size ``k`` is not
fixed: every ``k`` from ``min_neighbors`` to ``max_neighbors`` is tried and the
one with the least leave-one-out (PRESS) criterion is used.

Its settings (kernel, degree, neighbourhood bounds, ridge) are one
:class:`~kickctl.learning.params.LWRParams`, which checks them and holds the
one set of defaults.
Two entry points share one core:

* :func:`local_fit` -- the pure core. It takes the candidate neighbours of one
  query, already sorted by distance (the caller found them with a
  :class:`~kickctl.learning.index.GrowingIndex`), and returns the estimate and
  a diagnostic ``info`` dict. The associative memory calls it directly.
* :class:`LocallyWeightedRegression` -- a scikit-learn regressor (``fit`` /
  ``predict``) over the same core, in :mod:`kickctl.learning.estimator` (apart, so
  that the memory loads no scikit-learn; ``kickctl.LocallyWeightedRegression``).

The fit, for a neighbourhood of the k nearest candidates
----------------------------------------------------------
*Design.* Rows ``a_i`` of the design matrix ``A`` are polynomial terms of
``dx = x_i - c``: degree 0 ``[1]``; degree 1 ``[1, dx]`` (affine); degree 2
``[1, dx, dx_j dx_l for j <= l]`` (full quadratic). ``q`` is the number of
terms. The centre ``c`` is the nearest candidate, not the query: the fit is the
same, but when the query lies far outside the data (extrapolation) a design
centred on it has nearly parallel columns and loses digits. The estimate is the
fitted polynomial evaluated at the query. (The outputs are likewise taken
relative to the nearest candidate's, which changes nothing but rounding.)

*Kernel weights* (``d_i`` distance of candidate i, ``d_k`` of the k-th):

* ``"tricube"``: ``w_i = (1 - (d_i / h_k)^3)^3``,
* ``"gaussian"``: ``w_i = exp(-(d_i / h_k)^2 / 2)``,
* ``"uniform"``: ``w_i = 1``,

for the k nearest candidates and ``w_i = 0`` beyond them, with the bandwidth
``h_k = d_k * (1 + 1e-6) + 1e-12`` (for both tricube and gaussian). The
k-th point therefore keeps a small non-zero weight (about ``2.7e-17`` with the
tricube, ``exp(-1/2)`` with the gaussian), and ``h_k > 0`` even when all k
points coincide with the query.

*Weighted least squares.* ``G = A^T W A + P``, ``beta = G^-1 A^T W Y``, with
``W = diag(w)`` and ``P = diag(0, lambda, ..., lambda)``: the ridge penalty
``lambda`` (the ``ridge`` parameter, an absolute value in units of weight
times X squared) acts on the non-constant terms only, so it never shrinks the
estimate itself towards zero. (Penalising the intercept as well would bias
predictions towards 0 in the units of Y.)

*PRESS.* With the hat matrix ``H = A G^-1 A^T W``, the leave-one-out residual
of point i is ``r_i / (1 - H_ii)`` (exact for weighted least squares, with or
without a fixed ridge penalty), and the criterion of a neighbourhood is

    ``PRESS(k) = sum_i w_i (r_i / (1 - H_ii))^2 / sum_i w_i``, summed over outputs.

*Selection at the query* (``selection: "query"``; the default ``"press"``
minimises PRESS itself). PRESS estimates the error at the neighbourhood's own
points; the estimate is wanted at the query, where a fit's variance is the
noise's times ``h_q = sum_i l_i^2``, with ``l = W A G^-1 a_q`` the smoother
weights of the estimate (``y_q = sum_i l_i y_i``; ``a_q`` the query's design
row). The kernel's weights localise the fit, they are not precisions, so
``h_q`` does not change when every weight is scaled alike; without weights
(uniform) it is the classical ``a_q^T G^-1 a_q``. A small neighbourhood whose few points happen to
agree has a small PRESS, but a query at its edge, or outside it, has a large
``h_q``: with noisy outcomes such fits are the wild ones. This selection
minimises ``PRESS(k) (1 + h_q(k))``, PRESS taken as the noise's estimate and
inflated by what the query adds: the expected squared error of the estimate
at the query for a fit that knows its own noise. The fallbacks below use the
same rule.

All candidate ``k`` are evaluated at once, as a batch of small normal
equations over a (K, m) weight matrix (one matrix product gives every
``A^T W_k A`` and ``A^T W_k Y``; one batched inverse). A candidate is
excluded (criterion ``inf``) when its normal matrix is singular or nearly so
(a bound on the condition number of its unit-diagonal scaling, ``q^2 max
|S_ij|`` with ``S`` the scaled inverse, above ``1e12``), when some point with
``w_i > 0`` has ``H_ii >= 1 - 1e-10`` (its leave-one-out residual is
undefined), or, outside the fallbacks' ridge steps, when it has no more
points of non-negligible weight (above ``NEGLIGIBLE_WEIGHT = 1e-9`` times its
largest) than the fit has terms: the tricube gives the k-th neighbour, and
every one tied with it, a weight of about ``2.7e-17``, so ``k = q + 1`` is
then a fit pinned by ``q`` points, which interpolates them (a small ridge can
hide this from the leverages) and extrapolates wildly to the query. The least
criterion wins; ties go to the smaller k.

*Precision.* ``1 - H_ii`` computed by subtraction keeps only
``eps / (1 - H_ii)`` relative precision, and high leverages are common with
the tricube (a neighbourhood's outer points carry little weight). Candidates
with some ``H_ii > 1 - 1e-3`` are therefore recomputed from a complete QR
factorisation of ``[sqrt(W) A; sqrt(P)]``, where ``1 - H_ii`` is the squared
norm of a row of the orthogonal complement (no cancellation). The criterion
then agrees with brute-force leave-one-out refits (one least-squares solve
per left-out point, same weights) to about 1e-10 relative (tested to 1e-9).

*Fallbacks.* When no candidate survives (too few points for the fit,
duplicate or collinear points) the fit is retried, in this order, and the
first step with a surviving candidate is used; ``info["fallback"]`` names it:

1. ``"ridge"``: the same degree with an extra penalty on the linear terms of
   ``1e-6`` times the mean of their diagonal entries of ``A^T W A``, and
   likewise (separately) on the quadratic terms; ``1e-12 * sum w`` where those
   entries are all zero. The penalty is isotropic within each group, so along
   collinear points the slope across the line comes out (nearly) zero and the
   estimate off the line is the value at the foot of the perpendicular. With a
   fixed penalty the PRESS identity is still exact.
2. ``"degree g"`` then ``"degree g, ridge"`` for each lower degree ``g >= 1``.
3. ``"degree 0"``: the weighted mean, with its own PRESS.
4. ``"weighted mean"``: the kernel-weighted mean of the candidates, no
   criterion (``press = inf``); with a single candidate this is its output.

When fewer candidates are given than the fit's ``min_neighbors``, the
fallbacks use all of them (``info["reason"] == "too few points"``); when
there are enough but every candidate is excluded, ``info["reason"] ==
"degenerate neighbourhood"``. The result is never NaN and no exception is
raised for one or more (finite) candidates.

*Extrapolation* outside the data's hull is the local polynomial's own
extrapolation (no clipping), as the paper relies on it.
"""

from __future__ import annotations

import math

import numpy as np

from kickctl.learning.features import design_matrix, n_terms  # (served here too)
from kickctl.learning.params import KERNELS, LWRParams

__all__ = ["KERNELS", "local_fit", "kernel_weights", "n_terms", "design_matrix"]

#: Bandwidth of a k-neighbourhood: ``d_k * BANDWIDTH_FACTOR + BANDWIDTH_EPS``.
BANDWIDTH_FACTOR = 1.0 + 1e-6
BANDWIDTH_EPS = 1e-12
#: A candidate with a leverage ``H_ii`` at or above this is excluded.
LEVERAGE_LIMIT = 1.0 - 1e-10
#: A candidate whose scaled normal matrix has a larger condition number is excluded.
CONDITION_LIMIT = 1e12
#: Neighbourhoods with a leverage above this get their criterion by QR (accurate 1 - H_ii).
PRECISE_LEVERAGE = 1.0 - 1e-3
#: Relative ridge of the "ridge" fallback (times the mean diagonal of each group of terms).
FALLBACK_RIDGE = 1e-6
#: A point whose weight is at most this times the neighbourhood's largest is not counted as a point
#: of the fit (the tricube gives the k-th neighbour, and every one tied with it, about 2.7e-17).
NEGLIGIBLE_WEIGHT = 1e-9


def kernel_weights(dist: np.ndarray, ks, kernel: str = "tricube") -> np.ndarray:
    """Kernel weights of the candidates for each neighbourhood size.

    Parameters
    ----------
    dist : ndarray, shape (m,)
        Ascending distances of the candidates to the query.
    ks : array_like of int, shape (K,)
        Neighbourhood sizes, each in ``1..m``.
    kernel : {"tricube", "gaussian", "uniform"}

    Returns
    -------
    W : ndarray, shape (K, m)
        ``W[j, i]`` is the weight of candidate i in the neighbourhood of the
        ``ks[j]`` nearest (zero for ``i >= ks[j]``); see the module docstring.
    """
    ks = np.asarray(ks, dtype=np.intp)
    m = len(dist)
    inside = np.arange(m)[None, :] < ks[:, None]
    if kernel == "uniform":
        return inside.astype(float)
    h = dist[ks - 1] * BANDWIDTH_FACTOR + BANDWIDTH_EPS
    u = np.minimum(dist[None, :] / h[:, None], 1.0)
    if kernel == "tricube":
        w = 1.0 - u * u * u  # (products, not **: float powers are slow)
        w = w * w * w
    elif kernel == "gaussian":
        w = np.exp(-0.5 * u * u)
    else:
        raise ValueError(f"kernel must be one of {KERNELS} (got {kernel!r})")
    return w * inside


def _gradient(coef: np.ndarray, dq: np.ndarray, degree: int) -> np.ndarray:
    """Gradient at ``centre + dq`` of the polynomial with coefficients ``coef``: shape (d, p)."""
    d = len(dq)
    if degree == 0:
        return np.zeros((d, coef.shape[1]))
    grad = coef[1 : 1 + d].copy()
    if degree == 2:
        j, l = np.triu_indices(d)
        D = np.zeros((d, len(j)))  # D[i, t] = d(dx_j dx_l)/dx_i at dq
        np.add.at(D, (j, np.arange(len(j))), dq[l])
        np.add.at(D, (l, np.arange(len(j))), dq[j])
        grad += D @ coef[1 + d :]
    return grad


def _press_batch(A, Y, W, ridge, auto_ridge, d):
    """Closed-form PRESS of the weighted polynomial fits of a batch of neighbourhoods.

    Parameters
    ----------
    A : (m, q) design matrix; Y : (m, p) outputs; W : (K, m) weights.
    ridge : absolute penalty on the non-constant terms.
    auto_ridge : add the fallback's relative penalty (module docstring).
    d : number of input dimensions (to tell linear from quadratic terms).

    Returns
    -------
    crit : (K,) criterion, ``inf`` where excluded.
    beta : (K, q, p) coefficients.
    penalty : (K, q) the diagonal penalty used.
    max_leverage : (K,) the largest H_ii over points of positive weight.
    Ginv : (K, q, q) the inverses of the penalised normal matrices ``G``.
    """
    K, m = W.shape
    q, p = A.shape[1], Y.shape[1]
    # Per-point outer products, so that every G_k = sum_i w_ki a_i a_i^T and
    # B_k = sum_i w_ki a_i y_i^T come out of one (K, m) @ (m, q*q + q*p) product.
    AA = (A[:, :, None] * A[:, None, :]).reshape(m, q * q)
    AY = (A[:, :, None] * Y[:, None, :]).reshape(m, q * p)
    GB = W @ np.concatenate([AA, AY], axis=1)
    G = GB[:, : q * q].reshape(K, q, q)
    B = GB[:, q * q :].reshape(K, q, p)
    diag = np.einsum("kii->ki", G)  # a view: writing to it writes G's diagonal
    penalty = np.zeros((K, q))
    if q > 1:
        penalty[:, 1:] = ridge
        if auto_ridge:
            # Isotropic within each group of terms (linear, quadratic), so that
            # e.g. along collinear points the fit does not depend on the axes.
            floor = 1e-12 * diag[:, :1]  # 1e-12 * sum of weights
            for group in (slice(1, 1 + d), slice(1 + d, q)):
                if group.start < group.stop:
                    level = FALLBACK_RIDGE * diag[:, group].mean(axis=1, keepdims=True)
                    penalty[:, group] += np.where(level > 0, level, floor)
        diag += penalty
    valid = (diag > 0).all(axis=1)
    if not auto_ridge:
        # No more points of non-negligible weight than the fit has terms: the fit interpolates them,
        # whatever leverage a tiny ridge leaves them, and its extrapolation to the query is wild.
        counted = (W > NEGLIGIBLE_WEIGHT * W.max(axis=1, keepdims=True)).sum(axis=1)
        valid &= counted > q
    if not valid.all():
        G[~valid] = np.eye(q)  # placeholders so the batch stays invertible
    s = 1.0 / np.sqrt(diag)  # Jacobi scaling: the scaled matrix has a unit diagonal
    ss = s[:, :, None] * s[:, None, :]
    Gs = G * ss
    try:
        Ginv_s = np.linalg.inv(Gs)
    except np.linalg.LinAlgError:  # an exactly singular member: invert one by one
        Ginv_s = np.empty_like(Gs)
        for j in range(K):
            try:
                Ginv_s[j] = np.linalg.inv(Gs[j])
            except np.linalg.LinAlgError:
                Ginv_s[j] = np.eye(q)
                valid[j] = False
    # Gs is positive semi-definite with a unit diagonal, so ||Gs||_2 <= q and
    # ||Gs^-1||_2 <= q max|Gs^-1_ij|: q^2 max|Gs^-1_ij| bounds its condition number.
    valid &= q * q * np.abs(Ginv_s).reshape(K, q * q).max(axis=1) < CONDITION_LIMIT
    Ginv = Ginv_s * ss
    beta = Ginv @ B  # (K, q, p)
    lev = W * (Ginv.reshape(K, q * q) @ AA.T)  # H_ii = w_i a_i^T G^-1 a_i
    max_lev = lev.max(axis=1)  # (points of zero weight have H_ii = 0)
    # 1 - H_ii by subtraction loses the digits that matter when H_ii is close to
    # 1: such neighbourhoods are redone by QR below, which gets 1 - H_ii directly.
    valid &= max_lev < LEVERAGE_LIMIT
    precise = valid & (max_lev > PRECISE_LEVERAGE)
    resid = Y - A @ beta  # (K, m, p)
    r2 = (resid * resid) @ np.ones(p)
    one_minus_h = 1.0 - lev
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # (excluded ones: inf below)
        crit = (W * r2 / (one_minus_h * one_minus_h)).sum(axis=1) / W.sum(axis=1)
    if precise.any():
        crit[precise], max_lev[precise] = _press_qr(A, Y, W[precise], penalty[precise])
        valid[precise] = max_lev[precise] < LEVERAGE_LIMIT
    valid &= np.isfinite(crit) & np.isfinite(beta[:, 0, :]).all(axis=1)
    crit = np.where(valid, crit, np.inf)
    return crit, beta, penalty, max_lev, Ginv


def _query_leverage(A, W, Ginv, aq):
    """The variance factor of the estimate at the query, per neighbourhood: ``sum_i l_i^2``.

    The estimate is linear in the outputs, ``y_q = sum_i l_i y_i`` with smoother weights
    ``l = W A G^-1 a_q``; under outputs of a common noise variance its variance is that
    variance times ``sum_i l_i^2``. Unlike ``a_q^T G^-1 a_q`` this does not change when every
    weight is scaled alike (the kernel's weights say where the fit looks, not how precise
    each point is), and without weights (uniform) the two agree.

    Parameters
    ----------
    A : (m, q) design matrix; W : (K, m) weights; Ginv : (K, q, q); aq : (q,) the query's design row.

    Returns
    -------
    (K,) ndarray
    """
    ell = W * ((Ginv @ aq) @ A.T)  # (K, m): l_ki = w_ki a_i^T G_k^-1 a_q
    return (ell * ell).sum(axis=1)


def _press_qr(A, Y, W, penalty):
    """PRESS of a few neighbourhoods by a complete QR factorisation.

    With ``Z = [sqrt(W) A; sqrt(P)]`` (ridge rows appended) and ``Z = [Q1 Q2] R``,
    the symmetric hat matrix is ``Q1 Q1^T``, so ``1 - H_ii = ||Q2_i||^2``
    without cancellation, and ``sqrt(w_i) r_i = (Q2 Q2^T z)_i``. Slower than the
    normal equations, so used only where some ``H_ii`` is close to 1.

    Returns
    -------
    crit : (K,) criterion; max_leverage : (K,) largest H_ii over points of positive weight.
    """
    K, m = W.shape
    q = A.shape[1]
    m = int((W > 0).sum(axis=1).max())  # rows beyond every neighbourhood are zero
    W = W[:, :m]
    sw = np.sqrt(W)
    ridge_rows = np.sqrt(penalty)[:, :, None] * np.eye(q)  # (K, q, q)
    Z = np.concatenate([sw[:, :, None] * A[:m], ridge_rows], axis=1)  # (K, m + q, q)
    z = np.concatenate([sw[:, :, None] * Y[:m], np.zeros((K, q, Y.shape[1]))], axis=1)
    Q = np.linalg.qr(Z, mode="complete").Q
    Q2 = Q[:, :m, q:]  # data rows of the orthogonal complement
    one_minus_h = np.einsum("kmj,kmj->km", Q2, Q2)
    scaled_resid = Q2 @ (Q[:, :, q:].transpose(0, 2, 1) @ z)  # (K, m, p)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        terms = np.where(W > 0, (scaled_resid * scaled_resid).sum(axis=2) / (one_minus_h * one_minus_h), 0.0)
        crit = terms.sum(axis=1) / W.sum(axis=1)
    max_lev = np.where(W > 0, 1.0 - one_minus_h, -np.inf).max(axis=1)
    return crit, max_lev


_DEFAULT = LWRParams()


def default_min_neighbors(d: int, degree: int) -> int:
    """Smallest neighbourhood with a defined leave-one-out residual: ``n_terms + 1``, at least 2."""
    return max(n_terms(d, degree) + 1, 2)


def local_fit(X, Y, dist, xq, params: LWRParams = _DEFAULT):
    """Locally weighted polynomial estimate at one query from its sorted candidate neighbours.

    Parameters
    ----------
    X : array_like, shape (m, d)
        Candidate neighbours of ``xq``, nearest first.
    Y : array_like, shape (m, p) or (m,)
        Their outputs.
    dist : array_like, shape (m,)
        Their distances to ``xq``, ascending.
    xq : array_like, shape (d,)
        The query.
    params : LWRParams, default ``LWRParams()``
        The settings; ``max_neighbors`` and a fixed ``neighbors`` are clipped to m.

    Returns
    -------
    y : ndarray, shape (p,)
        The estimate (shape ``()`` if ``Y`` was 1-D).
    info : dict
        ``k`` (neighbourhood size used), ``indices`` (positions of its points
        among the candidates, i.e. ``0..k-1``), ``weights`` (their kernel
        weights), ``press`` (criterion at k; ``inf`` if undefined),
        ``press_curve`` ({k: criterion} of every candidate k of the step
        used, ``inf`` for excluded ones), ``criterion`` (the value the
        selection minimised at k: PRESS, or PRESS (1 + h_q) with ``selection:
        "query"``), ``fallback`` (None or the step's
        name, see the module docstring), ``reason`` (None, ``"too few
        points"`` or ``"degenerate neighbourhood"``), ``degree`` (degree
        used), ``penalty`` (diagonal ridge penalty per term at k),
        ``max_leverage`` (largest ``H_ii`` at k), ``query_leverage``
        (``sum_i l_i^2``, the smoother weights ``l`` of the estimate at
        ``xq``, see the module docstring: ``press * query_leverage``
        estimates the variance of the estimate there; it grows as the query
        leaves the neighbourhood and does not depend on a common scale of the
        weights; for the weighted mean ``sum w_i^2 / (sum w_i)^2``), ``coef`` (coefficients,
        shape (n_terms, p), in powers of ``x - centre``), ``centre`` (the
        nearest candidate, ``X[0]``) and ``gradient`` (d y / d x at ``xq``,
        shape (d, p); zero for the weighted mean).

    Raises
    ------
    ValueError
        If there are no candidates, the shapes disagree, an input is not
        finite or ``dist`` is not ascending.
    """
    kernel, degree, neighbors, min_neighbors = params.kernel, params.degree, params.neighbors, params.min_neighbors
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    dist = np.asarray(dist, dtype=float)
    xq = np.asarray(xq, dtype=float)
    y_1d = Y.ndim == 1
    if y_1d:
        Y = Y[:, None]
    m = len(X)
    if m == 0:
        raise ValueError("local_fit needs at least one candidate neighbour (got none)")
    if X.ndim != 2 or Y.ndim != 2 or len(Y) != m or dist.shape != (m,) or xq.shape != (X.shape[1],):
        raise ValueError(f"shapes disagree: X {X.shape}, Y {Y.shape}, dist {dist.shape}, xq {xq.shape}")
    if not (np.isfinite(X).all() and np.isfinite(Y).all() and np.isfinite(dist).all() and np.isfinite(xq).all()):
        raise ValueError("local_fit inputs must be finite")
    if m > 1 and (dist[1:] < dist[:-1]).any():
        raise ValueError("candidates must be sorted by ascending distance")
    d = X.shape[1]
    # Residuals, leverages and slopes do not change when a constant is taken off
    # Y (every fit has an unpenalised constant term); taking off the nearest
    # candidate's output keeps the residuals' digits when Y has a large offset.
    y0 = Y[0].copy()
    Y = Y - y0
    # The polynomial is centred on the nearest candidate, not on xq: far from the
    # data (extrapolation) a design centred on xq has nearly parallel columns.
    centre = X[0]

    kmax = min(int(params.max_neighbors), m)
    if neighbors == "press":
        def ks_for(g):
            kmin = default_min_neighbors(d, g) if min_neighbors is None else int(min_neighbors)
            return np.arange(min(kmin, kmax), kmax + 1), kmin <= kmax
    else:
        fixed = min(int(neighbors), m)

        def ks_for(g):
            return np.array([fixed]), fixed >= default_min_neighbors(d, g)

    # Steps: (degree, add fallback ridge, name); the first with a valid candidate wins.
    steps = [(degree, False, None)]
    if degree > 0:
        steps.append((degree, True, "ridge"))
    for g in range(degree - 1, 0, -1):
        steps += [(g, False, f"degree {g}"), (g, True, f"degree {g}, ridge")]
    if degree > 0:
        steps.append((0, False, "degree 0"))

    enough = ks_for(degree)[1]
    reason = None if enough else "too few points"
    A_by_degree = {}
    for g, auto, name in steps:
        ks, ok = ks_for(g)
        if name is None and not ok and neighbors == "press":
            continue  # too few points for the requested fit: straight to the fallbacks
        if ks[0] < 2:
            ks = ks[ks >= 2]  # one point has no leave-one-out residual
            if len(ks) == 0:
                continue
        if g not in A_by_degree:
            A_by_degree[g] = design_matrix(X, centre, g)
        A = A_by_degree[g]
        W = kernel_weights(dist, ks, kernel)
        crit, beta, penalty, max_lev, Ginv = _press_batch(A, Y, W, float(params.ridge), auto, d)
        aq = design_matrix(xq[None, :], centre, g)[0]
        if params.selection == "query":
            hq = _query_leverage(A, W, Ginv, aq)
            score = crit * (1.0 + hq)
        else:
            score = crit
        best = int(np.argmin(score))
        if np.isfinite(score[best]):
            k = int(ks[best])
            if name is not None and reason is None:
                reason = "degenerate neighbourhood"
            coef = beta[best].copy()
            coef[0] += y0
            y = aq @ coef
            info = {
                "k": k,
                "indices": np.arange(k),
                "weights": W[best, :k].copy(),
                "press": float(crit[best]),
                "press_curve": dict(zip(ks.tolist(), crit.tolist())),
                "criterion": float(score[best]),
                "fallback": name,
                "reason": reason,
                "degree": g,
                "penalty": penalty[best].copy(),
                "max_leverage": float(max_lev[best]),
                "query_leverage": float(_query_leverage(A, W[best:best + 1], Ginv[best:best + 1], aq)[0]),
                "coef": coef,
                "centre": centre.copy(),
                "gradient": _gradient(coef, xq - centre, g),
            }
            return (y[0] if y_1d else y.copy()), info

    # Last resort: the kernel-weighted mean of the candidates.
    k = kmax if neighbors == "press" else min(int(neighbors), m)
    w = kernel_weights(dist, [k], kernel)[0, :k]
    if not w.sum() > 0:
        w = np.ones(k)
    y = w @ Y[:k] / w.sum() + y0
    info = {
        "k": k,
        "indices": np.arange(k),
        "weights": w,
        "press": math.inf,
        "press_curve": {k: math.inf},
        "criterion": math.inf,
        "fallback": "weighted mean",
        "reason": reason or ("too few points" if k == 1 else "degenerate neighbourhood"),
        "degree": 0,
        "penalty": np.zeros(1),
        "max_leverage": float(w.max() / w.sum()),
        "query_leverage": float((w @ w) / (w.sum() * w.sum())),
        "coef": y[None, :].copy(),
        "centre": centre.copy(),
        "gradient": np.zeros((d, Y.shape[1])),
    }
    return (y[0] if y_1d else y), info
