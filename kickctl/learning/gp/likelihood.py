"""Fitting the hyper-parameters: the log marginal likelihood, its optimiser, and the cache of optima.

The hyper-parameters maximise the log marginal likelihood of ``C * RBF + White``
(:mod:`kickctl.learning.gp.kernel`; Rasmussen & Williams, *Gaussian Processes
for Machine Learning*, 2006, chapter 5): :func:`_neg_lml` computes its value and
analytic gradient for all output columns of a GP in one pass (the same as
scikit-learn's ``log_marginal_likelihood``, checked against it in the tests),
its kernel matrix and gradient sums compiled (:mod:`kickctl.learning.gp.compiled_likelihood`);
:func:`_neg_lml_numpy` is the same in numpy, the reference. :func:`optimise_lml`
runs scipy's L-BFGS-B on it from each start and polishes each end point by
projected Newton (:func:`kickctl.learning.gp.optim.box_newton`). The first
optimisation of a model starts from the initial kernel plus
``n_restarts_optimizer`` log-uniform draws within the bounds; every later one
from the previous optimum and the initial kernel (no random restarts:
:mod:`kickctl.learning.gp.schedule`). The initial values stay a start because
the previous optimum alone kept the model near an earlier, smaller data set's
optimum (docs/architecture.md, *Measurements behind the GP models*). A refit at
size s uses at most :data:`REFIT_POINTS` of the first s experiences, evenly
spaced over them; the posterior uses all.

Optima are kept per data prefix in a :class:`RefitCache`; :data:`REFITS` is the
one models share unless given their own.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack as _lapack

from kickctl.learning.gp.compiled_likelihood import lml_gradient, lml_kernel
from kickctl.learning.gp.kernel import JITTER, LENGTH_SCALE, NOISE_LEVEL, log_bounds
from kickctl.learning.gp.optim import box_newton, first_of_tied
from kickctl.learning.params import LENGTH_PRIORS

__all__ = ["RefitCache", "REFITS", "optimise_lml", "length_prior", "LENGTH_PRIORS", "LENGTH_GAMMA", "REFIT_POINTS", "LBFGS_OPTIONS", "LML_FD_STEP",
           "LML_NEWTON_OPTIONS"]

#: At most this many of the first s experiences enter the likelihood of a refit at size s: the ones at
#: ``round(linspace(0, s - 1, REFIT_POINTS))`` (all of them up to this size). The posterior uses all.
REFIT_POINTS = 200
#: Options of the likelihood's L-BFGS-B (scipy's defaults stop on a relative decrease of 2e-9, where the
#: end point still depends on rounding: another BLAS moved a refit's kernel, and h, by up to 1e-3)
LBFGS_OPTIONS = {"ftol": 1e-15, "gtol": 1e-9, "maxiter": 15000}
#: Shape and rate of the ``gamma`` prior on each length scale (BoTorch's before 0.12).
LENGTH_GAMMA = (3.0, 6.0)
#: Forward-difference step of the likelihood's Hessian (log hyper-parameters).
LML_FD_STEP = 1e-6
#: Options of the projected Newton polish of the likelihood's optimum (:func:`_polish_lml`).
LML_NEWTON_OPTIONS = {"maxiter": 20, "xtol": 1e-12, "halvings": 30, "max_step": 0.5, "floor": 1e-8, "near": 1e-3}


class RefitCache:
    """Optimised log hyper-parameters by key, the oldest dropped beyond ``kept`` entries.

    A key names everything a refit's result is a function of (the seed, the
    options, the schedule, the refit size and a hash of the data prefix:
    :meth:`kickctl.learning.gp._scheduled._ScheduledGP._optimise`), so a cache
    shared by several models saves their repeated refits (an evaluation
    rebuilds a model from a log's prefixes) and changes no result. A study
    that times refits, or checks that a rebuilt model runs its own chain, gives
    the models a fresh cache (``cache=RefitCache()``).

    Parameters
    ----------
    kept : int, default 4096
        Most entries kept.
    """

    def __init__(self, kept: int = 4096):
        self.kept = int(kept)
        self._thetas: dict = {}

    def get(self, key):
        """The entry of ``key``, or None."""
        return self._thetas.get(key)

    def put(self, key, thetas) -> None:
        """Keep ``thetas`` under ``key`` (dropping the oldest entries beyond :attr:`kept`)."""
        self._thetas[key] = thetas
        while len(self._thetas) > self.kept:
            self._thetas.pop(next(iter(self._thetas)))

    def clear(self) -> None:
        """Forget every entry."""
        self._thetas.clear()

    def __len__(self) -> int:
        return len(self._thetas)

    def __reduce_ex__(self, protocol):
        # a pickled model refers to the process's cache, not a copy of it (it was a module global before)
        return "REFITS" if self is REFITS else super().__reduce_ex__(protocol)


#: The cache every model uses unless it is given its own (``cache=``): one per process.
REFITS = RefitCache()


def _neg_lml(theta: np.ndarray, D: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """Minus the log marginal likelihood of ``C * RBF + White`` (plus JITTER) at the log hyper-parameters
    theta, and its gradient (Rasmussen & Williams eq. 5.9), for standardised outputs y (n, q) summed over
    the q columns; D (d, n, n) the squared differences of the inputs per component. What scikit-learn's
    ``log_marginal_likelihood(theta, eval_gradient=True)`` computes, in one pass for all columns.

    The kernel matrices and the gradient's sums over the n^2 pairs are compiled
    (:func:`~kickctl.learning.gp.compiled_likelihood.lml_kernel`,
    :func:`~kickctl.learning.gp.compiled_likelihood.lml_gradient`:
    one pass each, no n^2 temporaries); the factorisation, the solve and the inverse are LAPACK's
    (potrf, potrs, potri). :func:`_neg_lml_numpy` is the same in numpy, the reference (tested)."""
    n = D.shape[1]
    q = y.shape[1]
    K, cE = lml_kernel(theta, D, JITTER)
    # K is symmetric, so its transpose is the Fortran-ordered matrix LAPACK factors in place
    L, info = _lapack.dpotrf(K.T, lower=1, clean=0, overwrite_a=1)
    if info != 0:
        return math.inf, np.zeros_like(theta)
    alpha, _ = _lapack.dpotrs(L, y, lower=1)
    lml = -0.5 * float(np.einsum("nq,nq->", y, alpha)) - q * float(np.log(L.diagonal()).sum()) \
        - 0.5 * q * n * math.log(2 * math.pi)
    Kinv, _ = _lapack.dpotri(L, lower=1, overwrite_c=1)
    return -lml, -lml_gradient(theta, D, cE, np.ascontiguousarray(alpha), Kinv)


def _neg_lml_numpy(theta: np.ndarray, D: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """:func:`_neg_lml` in numpy and scipy (the reference, and what the benchmark times it against)."""
    from scipy.linalg import cho_solve as _cho_solve, cholesky

    d, n, _ = D.shape
    q = y.shape[1]
    c, inv_l2, noise = math.exp(theta[0]), np.exp(-2.0 * theta[1:d + 1]), math.exp(theta[-1])
    cE = c * np.exp(-0.5 * np.tensordot(inv_l2, D, axes=1))
    K = cE.copy()
    K[np.diag_indices(n)] += noise + JITTER
    try:
        L = cholesky(K, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return math.inf, np.zeros_like(theta)
    alpha = _cho_solve((L, True), y, check_finite=False)
    lml = -0.5 * float(np.einsum("nq,nq->", y, alpha)) - q * float(np.log(np.diag(L)).sum()) \
        - 0.5 * q * n * math.log(2 * math.pi)
    inner = alpha @ alpha.T - q * _cho_solve((L, True), np.eye(n), check_finite=False)
    W = inner * cE
    grad = np.empty_like(theta)
    grad[0] = 0.5 * W.sum()
    grad[1:d + 1] = 0.5 * inv_l2 * np.tensordot(D, W, axes=([1, 2], [0, 1]))
    grad[-1] = 0.5 * noise * np.trace(inner)
    return -lml, -grad


def length_prior(theta: np.ndarray, d: int, prior: str) -> tuple[float, np.ndarray]:
    """Minus the log density of the prior ``prior`` on the kernel's d length scales, as a function of the log
    hyper-parameters theta, and its gradient (zero but for the length scales); the density is that of the
    log length scales (a change of variables from the length scales'), up to a constant.

    * ``"none"``: no prior (maximum likelihood);
    * ``"gamma"``: Gamma(3, 6) on each length scale (mean 1/2 of the unit box; as a density of the log
      length scale, its mode is there too), BoTorch's ``SingleTaskGP`` prior before version 0.12, which keeps
      a few data from being fitted with long length scales;
    * ``"lognormal"``: LogNormal(sqrt(2) + log(d) / 2, sqrt(3)) on each, BoTorch's dimension-scaled prior
      since 0.12 (Hvarfner, Hellsten & Nardi, ICML 2024), its median growing with sqrt(d).

    The inputs are normalised to the unit box, as BoTorch's priors assume.
    """
    grad = np.zeros_like(theta)
    if prior == "none":
        return 0.0, grad
    t = theta[1:d + 1]
    if prior == "gamma":
        a, b = LENGTH_GAMMA
        grad[1:d + 1] = -a + b * np.exp(t)
        return float(np.sum(-a * t + b * np.exp(t))), grad
    if prior == "lognormal":
        mu, sigma = math.sqrt(2.0) + 0.5 * math.log(d), math.sqrt(3.0)
        grad[1:d + 1] = (t - mu) / sigma**2
        return float(np.sum(0.5 * ((t - mu) / sigma) ** 2)), grad
    raise ValueError(f"length_prior must be one of {LENGTH_PRIORS} (got {prior!r})")


def _neg_log_posterior(theta: np.ndarray, D: np.ndarray, y: np.ndarray, prior: str) -> tuple[float, np.ndarray]:
    """:func:`_neg_lml` plus :func:`length_prior` (once: the columns of y share the one kernel): what a refit
    minimises."""
    f, g = _neg_lml(theta, D, y)
    if prior == "none" or not math.isfinite(f):
        return f, g
    fp, gp = length_prior(theta, D.shape[0], prior)
    return f + fp, g + gp


def optimise_lml(Z: np.ndarray, y: np.ndarray, restarts: list, warm: np.ndarray | None,
                 prior: str = "none") -> np.ndarray:
    """The log hyper-parameters maximising the likelihood of (Z, y) (y standardised here as
    ``normalize_y=True`` does), times ``prior`` on the length scales (:func:`length_prior`), by L-BFGS-B
    with the analytic gradient, from ``warm`` (if given), the initial kernel and each of ``restarts``, in
    this order; the best end point (the first among equals)."""
    from scipy.optimize import minimize

    s, d = Z.shape
    if s > REFIT_POINTS:
        keep = np.unique(np.round(np.linspace(0, s - 1, REFIT_POINTS)).astype(int))
        Z, y = Z[keep], y[keep]
    y = np.asarray(y, float).reshape(len(y), -1)
    std = y.std(axis=0)
    y = (y - y.mean(axis=0)) / np.where(std < 10 * np.finfo(float).eps, 1.0, std)
    D = (Z.T[:, :, None] - Z.T[:, None, :]) ** 2
    lo, hi = log_bounds(d)
    starts = ([] if warm is None else [np.asarray(warm, float)]) \
        + [np.log([1.0] + [LENGTH_SCALE] * d + [NOISE_LEVEL])] + list(restarts)
    ends, values = [], []
    for theta0 in starts:
        res = minimize(_neg_log_posterior, np.clip(theta0, lo, hi), args=(D, y, prior), jac=True, method="L-BFGS-B",
                       bounds=list(zip(lo, hi)), options=LBFGS_OPTIONS)
        theta, f = _polish_lml(np.clip(res.x, lo, hi), D, y, lo, hi, prior)
        ends.append(theta)
        values.append(f)
    return ends[first_of_tied(np.array(values))]


def _polish_lml(theta: np.ndarray, D: np.ndarray, y: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                prior: str = "none"):
    """L-BFGS-B's end point taken to the likelihood's optimum to rounding by projected Newton
    (:func:`~kickctl.learning.gp.optim.box_newton`, the Hessian by forward differences of the analytic gradient).

    L-BFGS-B stops where its line search can no longer show a decrease, which on a flat likelihood is
    up to 1e-4 from the optimum and moves with rounding (another BLAS moved a refit's log length scale by
    3e-5, and the solve's h by 1e-3). Newton's fixed point is where the gradient vanishes, so the end point
    moves only by the gradient's rounding over the curvature. Returns (theta, minus the log likelihood,
    plus minus the log prior)."""
    e = len(theta)

    def fun(idx, X, order):
        f, g = _neg_log_posterior(X[0], D, y, prior)
        if order < 2:
            return np.array([f]), g[None, :], None
        H = np.empty((e, e))
        for j in range(e):
            step = LML_FD_STEP if X[0, j] + LML_FD_STEP <= hi[j] else -LML_FD_STEP
            t = X[0].copy()
            t[j] += step
            H[:, j] = (_neg_log_posterior(t, D, y, prior)[1] - g) / step
        H = 0.5 * (H + H.T)
        return np.array([f]), g[None, :], H[None, :, :]

    if not math.isfinite(_neg_lml(theta, D, y)[0]):  # (the prior is finite everywhere)
        return theta, math.inf
    X, f, _ = box_newton(fun, theta[None, :], lo[None, :], hi[None, :], **LML_NEWTON_OPTIONS)
    return X[0], float(f[0])
