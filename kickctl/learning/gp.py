"""Gaussian-process peers of the LWR learner: an inverse model, and a forward model with a solver.

Two model-learning alternatives to locally weighted regression, for side-by-side
comparison on the same scenes (Rasmussen & Williams, *Gaussian Processes for
Machine Learning*, MIT Press 2006, chapters 2 and 5):

* :class:`GPInverse` maps a stage's input ``u`` (the x0 projection and the
  wanted xf projection) straight to the stage's h components, as LWR does.
* :class:`GPForward` maps (x0 projection, h) to the xf projection, and
  :meth:`GPForward.solve` finds the h whose predicted outcome is nearest a
  target. A redundant h makes the inverse map one-to-many; the forward map is
  always a function.

What is normalised
------------------
The caller normalises the *inputs*: every component divided by its declared
range (as the associative memory does), so that length scales are comparable
across components and the kernel bounds below are meaningful. Outputs stay in
their physical units; each output is standardised internally
(``normalize_y=True``: mean taken off, divided by its standard deviation over
the data) and every prediction is returned in output units.

Kernel
------
``ConstantKernel(1.0) * RBF(length_scale=[0.5] * d) + WhiteKernel(0.01)``: an
anisotropic squared-exponential kernel (one length scale per input component,
bounds :data:`LENGTH_SCALE_BOUNDS`), a signal variance (bounds
:data:`CONSTANT_BOUNDS`) and white observation noise (bounds
:data:`NOISE_BOUNDS`, the lower one a jitter that keeps the Cholesky factor of
a noise-free scene well conditioned); variances are in units of the
standardised outputs. The hyper-parameters maximise the log marginal likelihood
(:func:`_neg_lml`: the same value and analytic gradient as scikit-learn's
``log_marginal_likelihood``, all output columns of a GP in one pass, checked
against it in the tests) by scipy's L-BFGS-B. The first optimisation of a
model starts from the initial values above plus ``n_restarts_optimizer``
log-uniform draws within the bounds; every later one from the previous optimum
and the initial values (no random restarts; see *Refit schedule*). Measured on
8 analytic rolling episodes (root seed 777, ``one-stage-gp.yaml``): trials
59 +- 11 against 61 +- 4 with scikit-learn's initial values plus one restart at
every refit, 54 +- 7 for that with this likelihood, and 78 +- 8 when warm-started
from the previous optimum alone (stuck near an earlier, smaller data set's
optimum), so the initial values stay a start. A refit at size s uses at most
:data:`REFIT_POINTS` of the first s experiences in the likelihood, evenly
spaced over them; the posterior uses all.

By default each output component has its own GP (``outputs="separate"``), so
each finds its own relevant inputs and length scales; ``outputs="shared"`` fits
one GP with one kernel for all outputs (one Cholesky factor, the likelihood
summed over outputs). On a 4-D -> 4-D toy whose outputs depend on different
inputs (``benchmarks/bench_learners.py --outputs``, 25 to 200 points)
separate GPs had 2 to 10 times lower test error at the same data size, for 2
to 5 times the optimisation time, so they are the default.

Refit schedule
--------------
A hyper-parameter optimisation costs O(N^3) per likelihood evaluation and
takes tens to hundreds of them, so it runs only at the *refit sizes*
``s_0 = refit_start`` and ``s_{j+1} = max(s_j + 1, ceil(refit_growth * s_j))``
(:func:`refit_sizes`; with the defaults 8, 10, 13, 17, 22, 28, 35, 44, ...).
The model for N experiences uses the kernel optimised on the first
``s = last_refit_size(N)`` of them and the posterior of all N under that
kernel (scikit-learn ``optimizer=None``: one Cholesky factorisation). Below
``refit_start`` the initial kernel is used unoptimised. The optimisation at
``s_j`` starts from the optimum at ``s_{j-1}`` and from the initial kernel (the chain of all refit sizes up
to s is run when a model is built from scratch, each step cached per data
prefix for the process); the first one's restarts are drawn from a seed
derived from the model's seed, the refit size and the output, so:

    the model for N experiences is a pure function of (seed, first
    ``last_refit_size(N)`` experiences, all N experiences).

A model fitted once on the first t experiences of a log therefore predicts
bit for bit what the model fed those experiences one at a time predicted after
the t-th (tested). ``fit`` keeps the last optimised kernel while the data keep
the same first ``s`` rows, so feeding a growing memory costs one Cholesky
factorisation per trial plus an optimisation at each refit size.

Compiled numerics
-----------------
The forward model's solve (:meth:`GPForward.solve`: the stacked objective and
the proximal rounds of projected Newton) and the likelihood's kernel matrix and
gradient sums run compiled (:mod:`kickctl.learning.gp_compiled`, numba); the
factorisations stay LAPACK's. At a trial's sizes the numpy versions spent most of
their time in the interpreter. Those versions stay here as the references
(:meth:`_Stack.objective` with :func:`_box_newton`, :func:`_neg_lml_numpy`;
``COMPILED_SOLVE = False`` selects the numpy solve): the two agree to rounding
(tests/test_gp_compiled.py), so the decisions are the same (the recorded episodes
replay), and ``benchmarks/bench_gp_forward.py`` times both.

Uncertainty
-----------
``std`` is the posterior standard deviation of the latent function (the
model's uncertainty about the mean it returns, without the fitted observation
noise), per output, in output units. It shrinks near the data and grows
towards the prior's away from it. ``predicted_error`` is one number for goal
selection: for :class:`GPInverse` the root-sum-square over outputs of ``std``
divided by the output's prior standard deviation (dimensionless: 0 where the
model is certain, ``sqrt(p)`` where the data say nothing); for
:class:`GPForward` it is in outcome units, ``sqrt(E ||f - target||^2)`` under
the posterior at the h returned by :meth:`~GPForward.solve`, i.e. the expected
outcome error of that h.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass
from numbers import Integral
from typing import Sequence

import numpy as np
from scipy.linalg import lapack as _lapack
from scipy.linalg import solve_triangular

from kickctl.learning.gp_compiled import lml_gradient, lml_kernel, proximal_newton
from kickctl.learning.params import GP_OUTPUTS, GPParams, GPSolveParams

__all__ = ["GPInverse", "GPForward", "refit_sizes", "last_refit_size", "carried_refit_sizes", "SOURCE_FLAG",
           "LENGTH_SCALE_BOUNDS", "CONSTANT_BOUNDS", "NOISE_BOUNDS"]

#: Initial length scale of every input component (normalised units).
LENGTH_SCALE = 0.5
#: Bounds of the length scales (normalised input units).
LENGTH_SCALE_BOUNDS = (1e-2, 1e2)
#: Bounds of the signal variance (standardised output units).
CONSTANT_BOUNDS = (1e-3, 1e3)
#: Initial white-noise variance (standardised output units).
NOISE_LEVEL = 1e-2
#: Bounds of the white-noise variance (standardised output units).
NOISE_BOUNDS = (1e-6, 1.0)
_GP, _SOLVE = GPParams(), GPSolveParams()
#: The source input of an experience carried from another run (``--init-from``); the run's own have 0.
#: The kernel's length scale over it sets how alike the two worlds are: the correlation between their
#: outcomes at one input is ``exp(-SOURCE_FLAG^2 / (2 l^2))``, 0.98 at the initial length scale, 1 - 5e-7
#: at the upper bound and exp(-50) at the lower, so the likelihood can find either world alike or apart.
SOURCE_FLAG = 0.1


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
    _check_schedule(start, growth)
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


def _check_schedule(start, growth) -> None:
    if isinstance(start, bool) or not isinstance(start, Integral) or start < 1:
        raise ValueError(f"refit_start must be a whole number >= 1 (got {start!r})")
    if not (isinstance(growth, (int, float)) and math.isfinite(growth) and growth > 1):
        raise ValueError(f"refit_growth must be a number > 1 (got {growth!r})")


def _entropy(seed) -> int:
    """An integer seed from an int, a SeedSequence or a Generator (which gives one draw)."""
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(2**63))
    if isinstance(seed, np.random.SeedSequence):
        return int(seed.generate_state(2, np.uint64)[0])
    if isinstance(seed, Integral) and not isinstance(seed, bool) and seed >= 0:
        return int(seed)
    raise ValueError(f"seed must be an int >= 0, a numpy SeedSequence or Generator (got {seed!r})")


def _one_blas_thread():
    """A context in which BLAS runs on one thread.

    GP matrices here are small (N <= a few thousand): one thread was faster at
    every size measured on this 2-core machine, and results then do not depend
    on the machine's thread count.
    """
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        # found once per process: threadpool_limits() re-scans the loaded libraries (reads /proc/self/maps)
        # at every call, which cost 2-3 ms per trial, more than the posterior update at N = 400
        _BLAS = ThreadpoolController().select(user_api="blas")
    return _BLAS.limit(limits=1)


_BLAS = None  # the process's BLAS libraries (threadpoolctl), found at the first _one_blas_thread()


def _initial_kernel(d: int):
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    return (ConstantKernel(1.0, CONSTANT_BOUNDS) * RBF(np.full(d, LENGTH_SCALE), LENGTH_SCALE_BOUNDS)
            + WhiteKernel(NOISE_LEVEL, NOISE_BOUNDS))


#: Added to the kernel's diagonal besides the white noise (scikit-learn's GaussianProcessRegressor ``alpha``).
JITTER = 1e-10


def _kernel_values(kernel, d: int) -> tuple[float, np.ndarray, float]:
    """(signal variance, length scales (d,), noise variance) of a ``C * RBF + White`` kernel."""
    return (float(kernel.k1.k1.constant_value),
            np.array(np.broadcast_to(np.asarray(kernel.k1.k2.length_scale, float), (d,))),
            float(kernel.k2.noise_level))


class _Factor:
    """The lower Cholesky factor of ``K(X, X) = c RBF(X, X) + (noise + JITTER) I``, grown one row at a time.

    Canonical construction (what makes a rebuilt model the live one, bit for
    bit): the first ``block`` rows are factored at once (LAPACK), every later
    row is appended by one triangular solve, ``l = L^-1 k``, ``d = sqrt(kappa -
    l.l)`` (O(N^2) instead of O(N^3)). The live learner and a model rebuilt
    from a log's first t records both take ``block`` = the refit size of the
    kernel in use and append the same rows in the same order.
    """

    def __init__(self, constant: float, length: np.ndarray, noise: float):
        self.constant, self.length, self.noise = float(constant), np.asarray(length, float), float(noise)
        self.X = np.empty((0, self.length.size))
        self.L = np.empty((0, 0))
        self.Linv = np.empty((0, 0))  # L^-1, grown with L (the solve's variances are products with it)

    def _row(self, x: np.ndarray) -> np.ndarray:
        diff = (self.X - x) / self.length
        return self.constant * np.exp(-0.5 * np.einsum("nd,nd->n", diff, diff))

    def start(self, X: np.ndarray) -> None:
        """Factor the block ``X`` at once (replacing what there was)."""
        from scipy.linalg import cholesky

        self.X = np.array(X, float)
        if len(X) == 0:
            self.L = self.Linv = np.empty((0, 0))
            return
        diff = (self.X[:, None, :] - self.X[None, :, :]) / self.length
        K = self.constant * np.exp(-0.5 * np.einsum("ijd,ijd->ij", diff, diff))
        K[np.diag_indices_from(K)] = self.constant + self.noise + JITTER
        self.L = np.ascontiguousarray(cholesky(K, lower=True, check_finite=False))
        self.Linv = np.ascontiguousarray(solve_triangular(self.L, np.eye(len(X)), lower=True, check_finite=False))

    def append(self, x: np.ndarray) -> None:
        """One more point: one triangular solve and a copy, O(N^2)."""
        n = len(self.X)
        L = np.zeros((n + 1, n + 1))
        Linv = np.zeros((n + 1, n + 1))
        l = np.empty(0)
        if n:
            k = self._row(x)
            l = solve_triangular(self.L, k, lower=True, check_finite=False)
            L[:n, :n] = self.L
            L[n, :n] = l
            schur = self.constant + self.noise + JITTER - float(l @ l)
        else:
            schur = self.constant + self.noise + JITTER
        # noise >= NOISE_BOUNDS[0] keeps the Schur complement well above rounding; guard anyway
        L[n, n] = math.sqrt(max(schur, JITTER))
        # [[A, 0], [l, d]]^-1 = [[A^-1, 0], [-l A^-1 / d, 1 / d]]
        Linv[:n, :n] = self.Linv
        Linv[n, :n] = -(l @ self.Linv) / L[n, n]
        Linv[n, n] = 1.0 / L[n, n]
        self.L, self.Linv = L, Linv
        self.X = np.concatenate([self.X, np.asarray(x, float)[None, :]])


@dataclass(frozen=True)
class _Posterior:
    """The posterior of one GP in closed form: means, latent variances, their gradients and Hessians.

    With ``k(z) = c exp(-|(z - X) / l|^2 / 2)`` (the kernel without its white
    noise, which is zero between distinct points), ``alpha = K^-1 y`` and
    ``K = L L^T`` (standardised outputs): mean ``y_mean + y_std k alpha``,
    latent variance ``y_std^2 (c - k K^-1 k^T)``.
    """

    X: np.ndarray  # (n, d) training inputs
    L: np.ndarray  # (n, n) lower Cholesky factor of K + jitter
    alpha: np.ndarray  # (n, q)
    y_mean: np.ndarray  # (q,)
    y_std: np.ndarray  # (q,)
    constant: float
    length: np.ndarray  # (d,)
    noise: float
    Linv: np.ndarray | None = None  # (n, n) L^-1 when known (the solve's stacked evaluation needs it)

    @classmethod
    def of(cls, gpr) -> _Posterior:
        """The posterior of a fitted scikit-learn ``GaussianProcessRegressor`` (``C * RBF + White`` kernel)."""
        k = gpr.kernel_
        return cls(gpr.X_train_, gpr.L_, gpr.alpha_.reshape(len(gpr.X_train_), -1),
                   np.reshape(gpr._y_train_mean, -1), np.reshape(gpr._y_train_std, -1),
                   float(k.k1.k1.constant_value), np.broadcast_to(k.k1.k2.length_scale, gpr.X_train_.shape[1:]),
                   float(k.k2.noise_level))

    @classmethod
    def grown(cls, factor: _Factor, Y: np.ndarray) -> _Posterior:
        """The posterior of the data ``(factor.X, Y)``, outputs standardised as scikit-learn's
        ``normalize_y=True`` does (an output with no spread is divided by 1)."""
        y_mean = Y.mean(axis=0)
        y_std = Y.std(axis=0)
        y_std = np.where(y_std < 10 * np.finfo(float).eps, 1.0, y_std)
        # the two triangular solves of cho_solve, which would copy the C-ordered factor to Fortran order
        # first (0.8 ms of a 1 ms update at N = 400); solve_triangular reads it transposed in place
        v = solve_triangular(factor.L, (Y - y_mean) / y_std, lower=True, check_finite=False)
        alpha = solve_triangular(factor.L, v, lower=True, trans="T", check_finite=False)
        return cls(factor.X, factor.L, alpha, y_mean, y_std, factor.constant, factor.length, factor.noise,
                   factor.Linv)

    def evaluate(self, Z: np.ndarray, *, var: bool = True, grad: bool = False, hess: bool = False, lo: int = 0):
        """Mean (m, q), latent variance (m, q) or None; with ``grad`` their gradients (m, q, e) and with
        ``hess`` their Hessians (m, q, e, e), with respect to the components ``lo:`` of z (e of them)."""
        diff = (self.X[None, :, :] - Z[:, None, :]) / self.length  # (m, n, d)
        Kz = self.constant * np.exp(-0.5 * np.einsum("mnd,mnd->mn", diff, diff))  # (m, n)
        mean = self.y_mean + self.y_std * (Kz @ self.alpha)
        variance = V = None
        if var:
            V = solve_triangular(self.L, Kz.T, lower=True, check_finite=False)  # (n, m)
            latent = np.maximum(self.constant - np.einsum("nm,nm->m", V, V), 0.0)
            variance = latent[:, None] * self.y_std**2
        if not (grad or hess):
            return mean, variance
        G = diff[:, :, lo:] / self.length[lo:]  # d k_i / d z = k_i G_i, (m, n, e)
        dK = Kz[:, :, None] * G
        dmean = self.y_std[None, :, None] * np.einsum("mne,nq->mqe", dK, self.alpha)
        s2 = (self.y_std**2)[None, :, None]
        dvar = W = None
        if var:
            W = solve_triangular(self.L, V, lower=True, trans="T", check_finite=False)  # K^-1 k, (n, m)
            dvar = -2.0 * np.einsum("nm,mne->me", W, dK)[:, None, :] * s2
        if not hess:
            return mean, variance, dmean, dvar
        # d2 k_i / dz dz^T = k_i (G_i G_i^T - diag(1 / l^2))
        inv_l2 = 1.0 / self.length[lo:] ** 2
        KA = Kz[:, :, None] * self.alpha[None, :, :]  # (m, n, q)
        d2mean = np.einsum("mnq,mne,mnf->mqef", KA, G, G)
        d2mean -= (Kz @ self.alpha)[:, :, None, None] * np.diag(inv_l2)
        d2mean *= self.y_std[None, :, None, None]
        d2var = None
        if var:
            m, n, e = dK.shape
            B = solve_triangular(self.L, dK.transpose(1, 0, 2).reshape(n, m * e), lower=True,
                                 check_finite=False).reshape(n, m, e)  # L^-1 dk
            WK = W.T * Kz  # (m, n)
            T = np.einsum("mn,mne,mnf->mef", WK, G, G) - WK.sum(axis=1)[:, None, None] * np.diag(inv_l2)
            d2latent = -2.0 * (np.einsum("nme,nmf->mef", B, B) + T)
            d2var = d2latent[:, None, :, :] * (self.y_std**2)[None, :, None, None]
        return mean, variance, dmean, dvar, d2mean, d2var


class _Stack:
    """Several posteriors on the same inputs (one per output group), evaluated together.

    The solve's objective over all GPs in one vectorised computation (an axis
    ``P`` over the posteriors instead of a Python loop; every posterior holds
    ``q`` outputs: 1 each when they are separate, all of them in the one shared
    GP). Variances use ``L^-1`` (grown with the factor), so each is a batched
    matrix product instead of a triangular solve.
    """

    def __init__(self, posteriors: Sequence[_Posterior]):
        P = len(posteriors)
        self.X = posteriors[0].X
        self.Linv = np.stack([p.Linv if p.Linv is not None else
                              solve_triangular(p.L, np.eye(len(p.X)), lower=True, check_finite=False)
                              for p in posteriors])  # (P, n, n)
        # C-ordered, as the compiled solve's signature has it (a shared GP's alpha comes F-ordered)
        self.alpha = np.ascontiguousarray(np.stack([p.alpha for p in posteriors]))  # (P, n, q)
        self.y_mean = np.stack([p.y_mean for p in posteriors])  # (P, q)
        self.y_std = np.stack([p.y_std for p in posteriors])  # (P, q)
        self.s2 = (self.y_std**2).sum(axis=1)  # (P,)
        self.constant = np.array([p.constant for p in posteriors])  # (P,)
        self.length = np.stack([np.broadcast_to(p.length, self.X.shape[1:]) for p in posteriors])  # (P, d)
        self.P, self.q = P, self.alpha.shape[2]

    @functools.cached_property
    def LinvT(self) -> np.ndarray:
        """``L^-T`` per posterior, C-ordered (P, n, n): the numpy objective's; the compiled solve reads
        ``Linv`` transposed in place, so a trial no longer copies it."""
        return np.ascontiguousarray(self.Linv.transpose(0, 2, 1))

    def objective(self, Z: np.ndarray, T: np.ndarray, w: float, order: int, lo: int):
        """``sum ||mean - T||^2 + w sum var`` at Z (m, d) for targets T (m, P q), with ``order`` >= 1 its
        gradient (m, e) and with 2 its Hessian (m, e, e) with respect to the components ``lo:`` of z.

        Every sum over the n experiences is a (batched) matrix product, so BLAS does the O(n) and
        O(n^2) work: a three-operand ``einsum`` over (P, m, n, e, e) took most of an evaluation's
        batched solve (2 of 3 ms per call at m = 200, n = 250)."""
        P, q = self.P, self.q
        m = len(Z)
        diff = (self.X[None, None, :, :] - Z[None, :, None, :]) / self.length[:, None, None, :]  # (P, m, n, d)
        Kz = self.constant[:, None, None] * np.exp(-0.5 * np.einsum("pmnd,pmnd->pmn", diff, diff))
        mu = Kz @ self.alpha  # (P, m, q)
        r = self.y_mean[:, None, :] + self.y_std[:, None, :] * mu - T.reshape(m, P, q).transpose(1, 0, 2)
        J = np.einsum("pmq,pmq->m", r, r)
        if w > 0:
            V = self.Linv @ Kz.transpose(0, 2, 1)  # (P, n, m)
            latent = np.maximum(self.constant[:, None] - np.einsum("pnm,pnm->pm", V, V), 0.0)  # (P, m)
            J = J + w * (self.s2 @ latent)
        if order < 1:
            return J, None, None
        G = diff[..., lo:] / self.length[:, None, None, lo:]  # d k / dz = k G, (P, m, n, e)
        dK = Kz[..., None] * G
        dKt = dK.transpose(0, 1, 3, 2)  # (P, m, e, n)
        dmean = (dKt @ self.alpha[:, None, :, :]) * self.y_std[:, None, None, :]  # (P, m, e, q)
        ry = r * self.y_std[:, None, :]  # (P, m, q)
        g = 2.0 * np.einsum("pmeq,pmq->me", dmean, r)
        if w > 0:
            W = self.LinvT @ V  # K^-1 k, (P, n, m)
            Wm = W.transpose(0, 2, 1)  # (P, m, n)
            dvar = (dKt @ Wm[..., None])[..., 0]  # (P, m, e): (K^-1 k) . dk
            g = g - 2.0 * w * np.einsum("p,pme->me", self.s2, dvar)
        if order < 2:
            return J, g, None
        e = G.shape[3]
        inv_l2 = 1.0 / self.length[:, lo:] ** 2  # (P, e)
        # d2 k / dz dz^T = k (G G^T - diag(1 / l^2)); the mean's part, summed over the outputs first:
        # sum_q ry_q d2mu_q = sum_n c_n G_n G_n^T - (sum_q ry_q mu_q) diag(1 / l^2), c = Kz (alpha ry^T)
        c = Kz * (ry @ self.alpha.transpose(0, 2, 1))  # (P, m, n)
        Hm = (G.transpose(0, 1, 3, 2) * c[:, :, None, :]) @ G  # (P, m, e, e)
        Hm -= np.einsum("pmq,pmq->pm", ry, mu)[:, :, None, None] * (np.eye(e) * inv_l2[:, None, :])[:, None]
        Hm = 2.0 * ((dmean @ dmean.transpose(0, 1, 3, 2)).sum(axis=0) + Hm.sum(axis=0))  # (m, e, e)
        if w > 0:
            n = self.X.shape[0]
            B = (self.Linv @ dK.transpose(0, 2, 1, 3).reshape(P, n, m * e)).reshape(P, n, m, e)  # L^-1 dk
            Bm = B.transpose(0, 2, 3, 1)  # (P, m, e, n)
            WK = Wm * Kz  # (P, m, n)
            Tt = (G.transpose(0, 1, 3, 2) * WK[:, :, None, :]) @ G \
                - WK.sum(axis=2)[:, :, None, None] * (np.eye(e) * inv_l2[:, None, :])[:, None]  # (P, m, e, e)
            Hm = Hm - 2.0 * w * np.tensordot(self.s2, Bm @ Bm.transpose(0, 1, 3, 2) + Tt, axes=1)
        return J, g, 0.5 * (Hm + np.swapaxes(Hm, 1, 2))  # symmetric to the last bit (eigh reads one triangle)


#: At most this many of the first s experiences enter the likelihood of a refit at size s: the ones at
#: ``round(linspace(0, s - 1, REFIT_POINTS))`` (all of them up to this size). The posterior uses all.
REFIT_POINTS = 200
#: Options of the likelihood's L-BFGS-B (scipy's defaults stop on a relative decrease of 2e-9, where the
#: end point still depends on rounding: another BLAS moved a refit's kernel, and h, by up to 1e-3)
LBFGS_OPTIONS = {"ftol": 1e-15, "gtol": 1e-9, "maxiter": 15000}
#: Optimised hyper-parameters kept for the process, per data prefix (:meth:`_ScheduledGP._optimise`).
_THETAS: dict = {}
_THETAS_KEPT = 4096


def _LOG_BOUNDS(d: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the log hyper-parameters (log c, log l_1..d, log noise), scikit-learn's theta order."""
    lo = np.log([CONSTANT_BOUNDS[0]] + [LENGTH_SCALE_BOUNDS[0]] * d + [NOISE_BOUNDS[0]])
    hi = np.log([CONSTANT_BOUNDS[1]] + [LENGTH_SCALE_BOUNDS[1]] * d + [NOISE_BOUNDS[1]])
    return lo, hi


def _neg_lml(theta: np.ndarray, D: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """Minus the log marginal likelihood of ``C * RBF + White`` (plus JITTER) at the log hyper-parameters
    theta, and its gradient (Rasmussen & Williams eq. 5.9), for standardised outputs y (n, q) summed over
    the q columns; D (d, n, n) the squared differences of the inputs per component. What scikit-learn's
    ``log_marginal_likelihood(theta, eval_gradient=True)`` computes, in one pass for all columns.

    The kernel matrices and the gradient's sums over the n^2 pairs are compiled
    (:func:`~kickctl.learning.gp_compiled.lml_kernel`, :func:`~kickctl.learning.gp_compiled.lml_gradient`:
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


def _optimise_lml(Z: np.ndarray, y: np.ndarray, restarts: list, warm: np.ndarray | None) -> np.ndarray:
    """The log hyper-parameters maximising the likelihood of (Z, y) (y standardised here as
    ``normalize_y=True`` does) by L-BFGS-B with the analytic gradient, from ``warm`` (if given), the
    initial kernel and each of ``restarts``, in this order; the best end point (the first among equals)."""
    from scipy.optimize import minimize

    s, d = Z.shape
    if s > REFIT_POINTS:
        keep = np.unique(np.round(np.linspace(0, s - 1, REFIT_POINTS)).astype(int))
        Z, y = Z[keep], y[keep]
    y = np.asarray(y, float).reshape(len(y), -1)
    std = y.std(axis=0)
    y = (y - y.mean(axis=0)) / np.where(std < 10 * np.finfo(float).eps, 1.0, std)
    D = (Z.T[:, :, None] - Z.T[:, None, :]) ** 2
    lo, hi = _LOG_BOUNDS(d)
    starts = ([] if warm is None else [np.asarray(warm, float)]) \
        + [np.log([1.0] + [LENGTH_SCALE] * d + [NOISE_LEVEL])] + list(restarts)
    ends, values = [], []
    for theta0 in starts:
        res = minimize(_neg_lml, np.clip(theta0, lo, hi), args=(D, y), jac=True, method="L-BFGS-B",
                       bounds=list(zip(lo, hi)), options=LBFGS_OPTIONS)
        theta, f = _polish_lml(np.clip(res.x, lo, hi), D, y, lo, hi)
        ends.append(theta)
        values.append(f)
    values = np.array(values)
    best = values.min()
    return ends[int(np.flatnonzero(values <= best + TIE[0] + TIE[1] * abs(best))[0])]  # the first of the tied


def _polish_lml(theta: np.ndarray, D: np.ndarray, y: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """L-BFGS-B's end point taken to the likelihood's optimum to rounding by projected Newton
    (:func:`_box_newton`, the Hessian by forward differences of the analytic gradient).

    L-BFGS-B stops where its line search can no longer show a decrease, which on a flat likelihood is
    up to 1e-4 from the optimum and moves with rounding (another BLAS moved a refit's log length scale by
    3e-5, and the solve's h by 1e-3). Newton's fixed point is where the gradient vanishes, so the end point
    moves only by the gradient's rounding over the curvature. Returns (theta, minus the log likelihood)."""
    e = len(theta)

    def fun(idx, X, order):
        f, g = _neg_lml(X[0], D, y)
        if order < 2:
            return np.array([f]), g[None, :], None
        H = np.empty((e, e))
        for j in range(e):
            step = LML_FD_STEP if X[0, j] + LML_FD_STEP <= hi[j] else -LML_FD_STEP
            t = X[0].copy()
            t[j] += step
            H[:, j] = (_neg_lml(t, D, y)[1] - g) / step
        H = 0.5 * (H + H.T)
        return np.array([f]), g[None, :], H[None, :, :]

    if not math.isfinite(_neg_lml(theta, D, y)[0]):
        return theta, math.inf
    X, f, _ = _box_newton(fun, theta[None, :], lo[None, :], hi[None, :], **LML_NEWTON_OPTIONS)
    return X[0], float(f[0])


#: Forward-difference step of the likelihood's Hessian (log hyper-parameters).
LML_FD_STEP = 1e-6
#: Options of the projected Newton polish of the likelihood's optimum (:func:`_polish_lml`).
LML_NEWTON_OPTIONS = {"maxiter": 20, "xtol": 1e-12, "halvings": 30, "max_step": 0.5, "floor": 1e-8, "near": 1e-3}


class _ScheduledGP:
    """GP regression Z -> Y (p outputs) with the refit schedule; the shared core of both models."""

    def __init__(self, n_restarts_optimizer, refit_start, refit_growth, outputs, seed):
        if isinstance(n_restarts_optimizer, bool) or not isinstance(n_restarts_optimizer, Integral) \
                or n_restarts_optimizer < 0:
            raise ValueError(f"n_restarts_optimizer must be a whole number >= 0 (got {n_restarts_optimizer!r})")
        _check_schedule(refit_start, refit_growth)
        if outputs not in GP_OUTPUTS:
            raise ValueError(f"outputs must be one of {GP_OUTPUTS} (got {outputs!r})")
        try:  # fail here, not at the first fit
            import sklearn.gaussian_process  # noqa: F401
        except ImportError as exc:
            raise ImportError("the Gaussian-process learners need scikit-learn: pip install 'scikit-learn>=1.9'") \
                from exc

        self.n_restarts = int(n_restarts_optimizer)
        self.start, self.growth = int(refit_start), float(refit_growth)
        self.outputs = outputs
        self.entropy = _entropy(seed)
        self.optimisations = 0  # hyper-parameter optimisations run so far (for diagnostics and tests)
        self.appended = 0  # rows appended to a factor (not refactored) so far (for diagnostics and tests)
        self._kernels = None  # the kernels optimised at self._optimised_at
        self._optimised_at: int | None = None
        self._prefix: tuple[bytes, bytes] | None = None  # the data the kernels were optimised on
        self.kernels: tuple = ()  # the kernels of the posteriors
        self.fitted_at: int | None = None  # refit size of the kernels in use (None: initial kernel)
        self.posteriors: list[_Posterior] = []
        self._factors: list[_Factor] = []
        self._Z = np.empty((0, 0))  # the inputs the factors hold
        self.n = 0
        self._carried = 0  # how many of the first rows come from another run (fit's carried)

    def fit(self, Z: np.ndarray, Y: np.ndarray, carried: int = 0) -> None:
        """The posterior of (Z, Y); the first ``carried`` rows come from another run
        (:func:`carried_refit_sizes` is then the schedule)."""
        with _one_blas_thread():
            self._fit(Z, Y, int(carried))

    def _sizes(self, n: int) -> list[int]:
        return carried_refit_sizes(n, self._carried, start=self.start, growth=self.growth)

    def _optimise(self, Z, groups, s, d):
        """The kernels optimised at refit size ``s``: the chain of optimisations at every refit size up to
        ``s``, each warm-started from the one before (cached per data prefix, in this instance and for the
        process: a pure function of the seed, the options and the data)."""
        sizes = self._sizes(s)
        Y = np.concatenate(groups, axis=1)
        thetas = None
        for r in sizes:
            key = (self.entropy, self.n_restarts, self.outputs, self.start, self.growth, self._carried, r,
                   hashlib.sha256(Z[:r].tobytes() + Y[:r].tobytes() + str(Z.shape[1:] + Y.shape[1:]).encode())
                   .hexdigest())
            cached = _THETAS.get(key)
            if cached is None:
                cached = tuple(_optimise_lml(Z[:r], y[:r], self._restart_draws(r, j, d) if thetas is None else [],
                                             None if thetas is None else thetas[j])
                               for j, y in enumerate(groups))
                self.optimisations += 1
                _THETAS[key] = cached
                while len(_THETAS) > _THETAS_KEPT:
                    _THETAS.pop(next(iter(_THETAS)))
            thetas = cached
        return [_initial_kernel(d).clone_with_theta(t) for t in thetas]

    def _restart_draws(self, r: int, j: int, d: int) -> list[np.ndarray]:
        """The random starts of the chain's first optimisation (output group j), log-uniform in the bounds."""
        state = np.random.SeedSequence(self.entropy, spawn_key=(r, j))
        lo, hi = _LOG_BOUNDS(d)
        rng = np.random.default_rng(state)
        return [rng.uniform(lo, hi) for _ in range(self.n_restarts)]

    def _fit(self, Z: np.ndarray, Y: np.ndarray, carried: int = 0) -> None:
        n, d = Z.shape
        groups = [Y] if self.outputs == "shared" else [Y[:, [j]] for j in range(Y.shape[1])]
        if carried != self._carried:  # another schedule: nothing optimised before holds
            self._carried, self._optimised_at, self._prefix, self.fitted_at, self._factors = carried, None, None, None, []
        sizes = self._sizes(n)
        s = sizes[-1] if sizes else None
        same_kernels = s == self.fitted_at and (s is None or (
            s == self._optimised_at and self._prefix == (Z[:s].tobytes(), Y[:s].tobytes())))
        m = len(self._Z)
        grow = (same_kernels and self._factors and self._Z.shape[1] == d and m <= n
                and Z[:m].tobytes() == self._Z.tobytes())
        if not grow:
            if s is None:
                kernels = [_initial_kernel(d)] * len(groups)
            else:
                if not (s == self._optimised_at and self._prefix == (Z[:s].tobytes(), Y[:s].tobytes())):
                    self._kernels, self._optimised_at = self._optimise(Z, groups, s, d), s
                    self._prefix = (Z[:s].tobytes(), Y[:s].tobytes())
                kernels = self._kernels
            self._factors = [_Factor(*_kernel_values(k, d)) for k in kernels]
            for f in self._factors:
                f.start(Z[:s or 0])
            m = s or 0
            self.kernels, self.fitted_at = tuple(kernels), s
        for f in self._factors:
            for i in range(m, n):
                f.append(Z[i])
        self.appended += (n - m) * len(self._factors)
        self._Z = np.array(Z, float)
        self.posteriors = [_Posterior.grown(f, y) for f, y in zip(self._factors, groups)]
        self.stack = _Stack(self.posteriors)
        self.n = n

    def evaluate(self, Z: np.ndarray, *, var: bool = True, grad: bool = False):
        """Every output's mean and latent variance at Z (and gradients), concatenated over the GPs."""
        if not self.posteriors:
            raise RuntimeError("the model is not fitted yet: call fit first")
        parts = [post.evaluate(Z, var=var, grad=grad) for post in self.posteriors]
        if len(parts) == 1:
            return parts[0]
        return tuple(None if part[0] is None else np.concatenate(part, axis=1) for part in zip(*parts))

    def prior_std(self) -> np.ndarray:
        """Prior standard deviation of each output's latent function, output units."""
        return np.concatenate([math.sqrt(p.constant) * p.y_std for p in self.posteriors])


def _matrix(name: str, value, n: int | None = None) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or (n is not None and len(a) != n):
        raise ValueError(f"{name} must have shape ({'n' if n is None else n}, d) (got shape {np.shape(value)})")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite (got NaN or infinity)")
    return a


def _vector(name: str, value, size: int) -> np.ndarray:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.size != size:
        raise ValueError(f"{name} must have {size} component(s) (got {a.size})")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite (got {a.tolist()})")
    return a


class _Model:
    """What both models share: the scheduled GP core, its options and its diagnostics."""

    def __init__(self, *, n_restarts_optimizer: int = _GP.n_restarts_optimizer, refit_start: int = _GP.refit_start,
                 refit_growth: float = _GP.refit_growth, outputs: str = _GP.outputs, seed=0):
        self._gp = _ScheduledGP(n_restarts_optimizer, refit_start, refit_growth, outputs, seed)
        self._dims: tuple[int, ...] | None = None

    @property
    def optimisations(self) -> int:
        """Hyper-parameter optimisations run by this instance so far."""
        return self._gp.optimisations

    @property
    def kernels(self) -> tuple:
        """The kernels in use (scikit-learn objects), one per GP."""
        return self._gp.kernels


class GPInverse(_Model):
    """Gaussian-process inverse model: normalised stage input ``u`` -> the stage's h components.

    Parameters
    ----------
    n_restarts_optimizer : int, default 1
        Random restarts of each hyper-parameter optimisation (besides the one
        from the initial kernel). On the benchmark's toy map 0, 1, 2 and 4
        restarts found the same optimum, each restart costing 1 to 7 times the
        first run (it starts far away); one is kept as a guard against a poor
        local optimum on real data.
    refit_start, refit_growth : int, float, default 8, 1.25
        The refit schedule (:func:`refit_sizes`, module docstring).
    outputs : {"separate", "shared"}, default "separate"
        One GP per output component, or one GP with a shared kernel.
    seed : int, numpy.random.SeedSequence or numpy.random.Generator, default 0
        Source of the optimiser's restarts (a Generator gives one draw, at
        construction). A model rebuilt from a log must get the same seed.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> U = rng.random((30, 2))
    >>> model = GPInverse(seed=1).fit(U, U @ [[1.0, 0.0], [2.0, -1.0]])
    >>> h, info = model.predict([0.5, 0.5])
    >>> np.round(h, 3).tolist(), sorted(info)
    ([1.5, -0.5], ['fitted_at', 'n', 'predicted_error', 'std'])
    """

    def fit(self, U, H, carried: int = 0) -> GPInverse:
        """The model for the experiences ``(U[i], H[i])``, in this order.

        Parameters
        ----------
        U : array_like, shape (n, d)
            Normalised stage inputs.
        H : array_like, shape (n, p)
            The stage's h components.
        carried : int, default 0
            How many of the first experiences come from another run (:func:`carried_refit_sizes`).

        Returns
        -------
        self

        Raises
        ------
        ValueError
            If there is no experience, the shapes disagree or a value is not finite.
        """
        U = _matrix("U", U)
        H = _matrix("H", H, n=len(U))
        if len(U) == 0:
            raise ValueError("GPInverse needs at least one experience to fit (got none)")
        self._gp.fit(U, H, carried)
        self._dims = (U.shape[1], H.shape[1])
        return self

    def predict(self, u) -> tuple[np.ndarray, dict]:
        """Posterior mean of h at ``u``, with its uncertainty.

        Parameters
        ----------
        u : array_like, shape (d,)
            One normalised stage input.

        Returns
        -------
        h : ndarray, shape (p,)
        info : dict
            ``std`` (latent posterior standard deviation per output, output
            units), ``predicted_error`` (root-sum-square of ``std`` over the
            outputs' prior standard deviations, dimensionless), ``n`` (data
            size) and ``fitted_at`` (data size of the last hyper-parameter
            optimisation, None before the first).
        """
        if self._dims is None:
            raise RuntimeError("GPInverse is not fitted yet: call fit(U, H) first")
        u = _vector("u", u, self._dims[0])
        mean, var = self._gp.evaluate(u[None, :])
        std = np.sqrt(var[0])
        return mean[0], {"std": std, "predicted_error": float(np.linalg.norm(std / self._gp.prior_std())),
                         "n": self._gp.n, "fitted_at": self._gp.fitted_at}


class GPForward(_Model):
    """Gaussian-process forward model: (x0 projection, h), both normalised -> xf projection.

    Parameters are those of :class:`GPInverse`.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> H = rng.random((40, 2))
    >>> model = GPForward(seed=1).fit(np.empty((40, 0)), H, H @ [[1.0, 0.5], [0.0, 1.0]])
    >>> h, info = model.solve([], [0.6, 0.8], [0, 0], [1, 1], rng=np.random.default_rng(2))
    >>> np.round(h, 3).tolist(), info["residual"] < 1e-6
    ([0.6, 0.5], True)
    """

    def fit(self, X0, H, XF, carried: int = 0) -> GPForward:
        """The model for the experiences ``(X0[i], H[i]) -> XF[i]``, in this order.

        Parameters
        ----------
        X0 : array_like, shape (n, d0)
            Normalised x0 projections (``d0`` may be 0).
        H : array_like, shape (n, dh)
            Normalised h components.
        XF : array_like, shape (n, p)
            Achieved xf projections, output units.
        carried : int, default 0
            How many of the first experiences come from another run; they
            change only the refit schedule (:func:`carried_refit_sizes`).

        Returns
        -------
        self
        """
        H = _matrix("H", H)
        X0 = _matrix("X0", X0, n=len(H))
        XF = _matrix("XF", XF, n=len(H))
        if len(H) == 0:
            raise ValueError("GPForward needs at least one experience to fit (got none)")
        self._gp.fit(np.concatenate([X0, H], axis=1), XF, carried)
        self._dims = (X0.shape[1], H.shape[1], XF.shape[1])
        # the stored h, each once, in order of first occurrence: candidate starts of solve
        first = np.sort(np.unique(H, axis=0, return_index=True)[1])
        self._distinct_h = H[first]
        self._grow_screen(first)
        return self

    def _grow_screen(self, first: np.ndarray) -> None:
        """Keep, per posterior, ``E[i, n] = exp(-|(h_i - h_n) / l_h|^2 / 2)`` between the distinct stored h
        (rows ``first``) and every experience: the kernel is a product of an x0 part and an h part, so the
        mean at every stored h for a new x0 is one matrix-vector product with E. Grown by the new rows and
        columns while the kernels stay (O(N) per trial), rebuilt after a refit; each element is computed
        by the same element-wise arithmetic either way, so a rebuilt model holds the same E bit for bit."""
        gp, d0 = self._gp, self._dims[0]
        Z = gp._Z
        n = len(Z)
        old = getattr(self, "_screen", None)
        same = (old is not None and len(old["factors"]) == len(gp._factors)
                and all(a is b for a, b in zip(old["factors"], gp._factors)) and old["n"] <= n
                and len(old["first"]) <= len(first) and np.array_equal(old["first"], first[:len(old["first"])]))
        E = []
        for j, f in enumerate(gp._factors):
            lh = f.length[d0:]
            if same:
                m, k = old["n"], len(old["first"])
                top = np.concatenate([old["E"][j], _h_kernel(Z[first[:k], d0:], Z[m:, d0:], lh)], axis=1)
                E.append(np.concatenate([top, _h_kernel(Z[first[k:], d0:], Z[:, d0:], lh)], axis=0))
            else:
                E.append(_h_kernel(Z[first, d0:], Z[:, d0:], lh))
        self._screen = {"factors": list(gp._factors), "n": n, "first": first, "E": E}

    def _stored_means(self, x0_u: np.ndarray) -> np.ndarray:
        """The posterior mean at ``[x0_u, h]`` for every distinct stored h (k, p), by the cached E."""
        d0 = self._dims[0]
        out = []
        for post, E in zip(self._gp.posteriors, self._screen["E"]):
            acc = np.zeros(len(post.X))
            for c in range(d0):
                dc = (post.X[:, c] - x0_u[c]) / post.length[c]
                acc += dc * dc
            ex0 = post.constant * np.exp(-0.5 * acc)
            out.append(post.y_mean + post.y_std * (E @ (ex0[:, None] * post.alpha)))
            self._screen_x0 = getattr(self, "_screen_x0", {})
            self._screen_x0[id(E)] = ex0
        return np.concatenate(out, axis=1)

    def _stored_variances(self, sel: np.ndarray) -> np.ndarray:
        """``sum`` over outputs of the latent variance at the stored h ``sel`` for the x0 of the last
        :meth:`_stored_means` (its kernel rows from the cached E: no exponential)."""
        total = np.zeros(len(sel))
        for post, E, Linv in zip(self._gp.posteriors, self._screen["E"], self._gp.stack.Linv):
            Kz = E[sel] * self._screen_x0[id(E)]  # (k, n)
            V = Linv @ Kz.T
            total += np.maximum(post.constant - np.einsum("nk,nk->k", V, V), 0.0) * float((post.y_std**2).sum())
        return total

    def _inputs(self, x0_u: np.ndarray, H: np.ndarray) -> np.ndarray:
        """Model inputs ``[x0_u, h]`` for each row of H (both already checked)."""
        return np.concatenate([np.broadcast_to(x0_u, (len(H), len(x0_u))), H], axis=1)

    def _check_fitted(self) -> tuple[int, int, int]:
        if self._dims is None:
            raise RuntimeError("GPForward is not fitted yet: call fit(X0, H, XF) first")
        return self._dims

    def predict(self, x0_u, h) -> tuple[np.ndarray, dict]:
        """Posterior mean of the outcome of ``h`` at ``x0_u``.

        Returns
        -------
        xf : ndarray, shape (p,)
        info : dict
            ``std`` (latent posterior standard deviation per output, output
            units) and ``predicted_error`` (its norm, output units).
        """
        d0, dh, _ = self._check_fitted()
        z = self._inputs(_vector("x0_u", x0_u, d0), _vector("h", h, dh)[None, :])
        mean, var = self._gp.evaluate(z)
        std = np.sqrt(var[0])
        return mean[0], {"std": std, "predicted_error": float(np.linalg.norm(std))}

    def predict_many(self, X0, H) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict` for the rows of ``X0`` (k, d0) and ``H`` (k, dh) in one evaluation of the posterior:
        the means (k, p) and latent standard deviations (k, p), output units."""
        d0, dh, _ = self._check_fitted()
        H = _matrix("H", H)
        X0 = _matrix("X0", X0, n=len(H))
        if X0.shape[1] != d0 or H.shape[1] != dh:
            raise ValueError(f"X0 and H must have {d0} and {dh} columns (got {X0.shape[1]} and {H.shape[1]})")
        mean, var = self._gp.evaluate(np.concatenate([X0, H], axis=1))
        return mean, np.sqrt(var)

    def _check_solve(self, starts, data_starts, variance_weight) -> int:
        if isinstance(starts, bool) or not isinstance(starts, Integral) or starts < 1:
            raise ValueError(f"starts must be a whole number >= 1 (got {starts!r})")
        n_data = math.ceil(starts / 2) if data_starts is None else data_starts
        if isinstance(n_data, bool) or not isinstance(n_data, Integral) or not 0 <= n_data <= starts:
            raise ValueError(f"data_starts must be a whole number in 0..starts (got {data_starts!r})")
        if not (math.isfinite(variance_weight) and variance_weight >= 0):
            raise ValueError(f"variance_weight must be a finite number >= 0 (got {variance_weight!r})")
        return int(n_data)

    def _objective(self, Z: np.ndarray, T: np.ndarray, w: float, order: int):
        """``J`` at the inputs Z (m, d) for the targets T (m, p), and with ``order`` 1 and 2 its gradient
        (m, dh) and Hessian (m, dh, dh) with respect to h, all divided by the outputs' total variance."""
        J, g, H = self._gp.stack.objective(Z, T, w, order, self._dims[0])
        unit = self._unit
        return J / unit, (g / unit if order >= 1 else None), (H / unit if order >= 2 else None)

    def _proximal_rounds(self, X0, T, anchor, low, high, w: float, rho: float):
        """The solve's proximal rounds in numpy (the reference of :func:`~kickctl.learning.gp_compiled.
        proximal_newton`): :func:`_box_newton` on ``J / unit + rho ||h - anchor||^2`` from ``anchor``, the
        anchor moved to each round's end but the last's. Returns (end points, values, last anchor,
        iterations per row)."""
        dh = anchor.shape[1]

        def fun(idx, H, order):
            J, g, Hs = self._objective(np.concatenate([X0[idx], H], axis=1), T[idx], w, order)
            dev = H - anchor[idx]
            J = J + rho * np.einsum("me,me->m", dev, dev)
            if order >= 1:
                g = g + 2.0 * rho * dev
            if order >= 2:
                Hs = Hs + 2.0 * rho * np.eye(dh)
            return J, g, Hs

        H, iterations = anchor.copy(), 0
        for r in range(PROXIMAL_ROUNDS):
            H, J, its = _box_newton(fun, H, low, high, **NEWTON_OPTIONS)
            iterations = iterations + its
            if r < PROXIMAL_ROUNDS - 1:
                anchor = H.copy()
        return H, J, anchor, iterations

    def _data_starts(self, x0_u, target, n_data: int, w: float, low, high) -> np.ndarray:
        """The ``n_data`` distinct stored h with the least J at ``x0_u`` (first among equals), clipped.

        The squared miss of the mean is a lower bound of J (the variance term is
        >= 0), so J's variance term is computed only for the candidates in
        increasing order of that bound until the next bound exceeds the
        ``n_data``-th least J found: the same choice as scoring every stored h,
        at a fraction of the O(N^3) cost once the memory is large.
        """
        if n_data == 0:
            return np.empty((0, len(low)))
        stored = self._distinct_h
        r = self._stored_means(x0_u) - target
        bound = np.einsum("mp,mp->m", r, r) / self._unit
        if w > 0:
            J = np.full(len(stored), np.inf)
            order = np.argsort(bound, kind="stable")
            done, chunk = 0, max(32, 2 * n_data)
            while done < len(order):
                sel = order[done:done + chunk]
                J[sel] = bound[sel] + w * self._stored_variances(sel) / self._unit
                done += len(sel)
                if done >= n_data:
                    kth = np.sort(J[order[:done]])[n_data - 1]
                    if done == len(order) or bound[order[done]] > kth:
                        break
        else:
            J = bound
        return np.clip(stored[np.argsort(J, kind="stable")[:n_data]], low, high)

    def solve(self, x0_u, target, h_low, h_high, *, starts: int = _SOLVE.starts, rng: np.random.Generator,
              data_starts: int | None = _SOLVE.data_starts,
              variance_weight: float = _SOLVE.variance_weight) -> tuple[np.ndarray, dict]:
        """The h in the box whose predicted outcome at ``x0_u`` is nearest ``target``.

        Minimises ``J(h) = ||mean(x0_u, h) - target||^2 + variance_weight *
        sum(var(x0_u, h))`` over ``h_low <= h <= h_high`` from several starts by
        a projected Newton method (:func:`_box_newton`) with the analytic
        gradient and Hessian of the posterior, all starts advanced together in
        one vectorised computation but each on its own path; the best end point
        wins (the first among equals). ``variance_weight = 1`` makes J the
        posterior expectation of the squared outcome error, which keeps the
        solution where the model has data; 0 (default) trusts the mean alone.

        Parameters
        ----------
        x0_u : array_like, shape (d0,)
            Normalised x0 projection.
        target : array_like, shape (p,)
            Wanted xf projection, output units.
        h_low, h_high : array_like, shape (dh,)
            The box, normalised h units.
        starts : int, default 8
            Number of starts in all (fewer while the model holds fewer
            distinct h than ``data_starts``).
        rng : numpy.random.Generator
            Draws the random starts: exactly ``starts - data_starts`` uniform
            points in the box, in one call, whatever the data.
        data_starts : int, optional
            How many starts are stored h (default ``ceil(starts / 2)``): those
            with the least ``J`` at ``x0_u``, i.e. the experiences nearest the
            target by the model's own prediction for this x0, each distinct h
            once, clipped into the box.
        variance_weight : float, default 0.0
            Weight of the posterior variance in ``J`` (>= 0).

        Returns
        -------
        h : ndarray, shape (dh,)
        info : dict
            ``predicted`` (mean outcome at h), ``std`` (its latent standard
            deviation), ``noise_std`` (the fitted observation noise's standard
            deviation per output, which an outcome adds), ``residual`` (``||predicted - target||``),
            ``predicted_error`` (``sqrt(residual^2 + ||std||^2)``, the expected
            outcome error), ``objective`` (``J(h)``), ``starts`` and
            ``data_starts`` (numbers used), ``iterations`` (Newton iterations, all starts).
        """
        return self.solve_many([x0_u], [target], [h_low], [h_high], starts=starts, rngs=[rng],
                               data_starts=data_starts, variance_weight=variance_weight)[0]

    def solve_many(self, x0_u, targets, h_low, h_high, *, starts: int = _SOLVE.starts,
                   rngs: Sequence[np.random.Generator], data_starts: int | None = _SOLVE.data_starts,
                   variance_weight: float = _SOLVE.variance_weight) -> list[tuple[np.ndarray, dict]]:
        """:meth:`solve` for several conditions at once: row ``i`` of ``x0_u``, ``targets``, ``h_low``,
        ``h_high`` with ``rngs[i]``; the same answers as one :meth:`solve` per condition (each start
        follows its own path; only the vectorised arithmetic is shared)."""
        d0, dh, p = self._check_fitted()
        k = len(rngs)
        rows = [(_vector("x0_u", x, d0), _vector("target", t, p), _vector("h_low", lo, dh), _vector("h_high", hi, dh))
                for x, t, lo, hi in zip(_rows(x0_u, k), _rows(targets, k), _rows(h_low, k), _rows(h_high, k))]
        if len(rows) != k:
            raise ValueError(f"need one x0_u, target, h_low and h_high per generator (got {len(rows)} for {k})")
        for _, _, low, high in rows:
            if (low > high).any():
                raise ValueError(f"h_low must not exceed h_high (got {low.tolist()} and {high.tolist()})")
        n_req = self._check_solve(starts, data_starts, variance_weight)
        w = float(variance_weight)
        # J is divided by the outputs' total variance over the data: the same minimiser,
        # and the tolerances then mean the same whatever the output units
        self._unit = float(sum((post.y_std**2).sum() for post in self._gp.posteriors))
        n_data = min(n_req, len(self._distinct_h))
        H0, cond, counts = [], [], []
        with _one_blas_thread():
            for i, ((x0, target, low, high), rng) in enumerate(zip(rows, rngs)):
                random_starts = rng.uniform(low, high, size=(starts - n_req, dh))
                H0 += [self._data_starts(x0, target, n_data, w, low, high), random_starts]
                cond += [i] * (n_data + len(random_starts))
                counts.append(n_data + len(random_starts))
            cond = np.asarray(cond, int)
            X0 = np.array([rows[i][0] for i in cond]).reshape(len(cond), d0)
            T = np.array([rows[i][1] for i in cond]).reshape(len(cond), p)
            low = np.array([rows[i][2] for i in cond]).reshape(len(cond), dh)
            high = np.array([rows[i][3] for i in cond]).reshape(len(cond), dh)

            anchor = np.clip(np.concatenate(H0), low, high)
            rho = REGULARISER
            # proximal-point rounds: each re-anchors the regulariser where the last ended, so its pull off
            # the valley shrinks by rho / (rho + curvature) per round while nothing moves along it
            if COMPILED_SOLVE:
                st = self._gp.stack
                H, J, _, _, anchor, iterations = proximal_newton(
                    st.X, st.Linv, st.alpha, st.y_mean, st.y_std, st.s2, st.constant, st.length, X0, T, anchor,
                    low, high, w, self._unit, rho, PROXIMAL_ROUNDS, **NEWTON_OPTIONS)
            else:
                H, J, anchor, iterations = self._proximal_rounds(X0, T, anchor, low, high, w, rho)
            dev = H - anchor
            J = J - rho * np.einsum("me,me->m", dev, dev)  # J itself: what the starts compete on
            # the fitted observation noise per output, output units (the white kernel's level is in
            # standardised units): what an outcome adds to the latent uncertainty
            noise_std = np.concatenate([math.sqrt(p.noise) * p.y_std for p in self._gp.posteriors])
            out, first = [], 0
            for i, (x0, target, _, _) in enumerate(rows):
                Ji = J[first:first + counts[i]]
                best = Ji.min()
                j = first + int(np.flatnonzero(Ji <= best + TIE[0] + TIE[1] * abs(best))[0])  # first of the tied
                first += counts[i]
                h = H[j].copy()
                xf, info = self.predict(x0, h)
                residual = float(np.linalg.norm(xf - target))
                out.append((h, {"predicted": xf, "std": info["std"], "noise_std": noise_std, "residual": residual,
                                "predicted_error": math.hypot(residual, info["predicted_error"]),
                                "objective": float(J[j] * self._unit), "starts": counts[i], "data_starts": n_data,
                                "iterations": int(iterations[cond == i].sum())}))
        return out


def _h_kernel(A: np.ndarray, B: np.ndarray, length: np.ndarray) -> np.ndarray:
    """``exp(-|(a - b) / length|^2 / 2)`` for every row a of A and b of B, component by component (the same
    arithmetic for every element, whatever the shapes)."""
    acc = np.zeros((len(A), len(B)))
    for c in range(A.shape[1]):
        dc = (A[:, None, c] - B[None, :, c]) / length[c]
        acc += dc * dc
    return np.exp(-0.5 * acc)


def _rows(value, k: int) -> list:
    """The k rows of a (k, d) array-like (d may be 0)."""
    a = np.asarray(value, dtype=float)
    return list(a.reshape(k, -1)) if a.size or k == 0 else [np.empty(0)] * k


#: Options of the projected Newton method of :meth:`GPForward.solve` (:func:`_box_newton`).
NEWTON_OPTIONS = {"maxiter": 100, "xtol": 1e-10, "halvings": 20, "max_step": 0.25, "floor": 1e-6, "near": 1e-4}

#: Weight ``rho`` of the solve's regulariser ``rho * ||h - h_start||^2`` (normalised h; J is divided by the
#: outputs' total variance, so it is dimensionless). With more h components than outcomes the minimum of J
#: is a valley along which J is flat to rounding; the regulariser makes each start's minimiser unique (the
#: point of the valley nearest where the start began), so rounding (another BLAS, a batch of conditions
#: instead of one) no longer moves where a start stops. Along the valley J's curvature is then at least
#: 2 rho; the variance's gradient carries rounding errors of up to ~1e-13 (K^-1 k is large where the noise
#: is small), so the end point moves by < 1e-10 (measured: batch vs one condition at a time, 2e-10 at 1e-3,
#: 4e-9 at 1e-4, 1e-8 at 1e-5). Off the valley the pull moves h by about rho |h - h_start| / (J's curvature
#: there), and :data:`PROXIMAL_ROUNDS` re-anchor it where the last round ended, which shrinks that pull by
#: rho / (rho + curvature) per round.
REGULARISER = 1e-3
#: Starts whose J (without the regulariser) are within ``TIE[0] + TIE[1] * |J_min|`` of the least are tied:
#: the first of them (data starts before random ones, in their order) wins, so rounding cannot flip the choice.
#: Starts that end in one valley stop at different points of it (each nearest its own start), whose J differ
#: by ~1e-8 relative; rounding moves J by ~1e-12 relative, so with 1e-9 another BLAS flipped a condition's
#: winner (h 1e-5 apart). 1e-6 calls them tied; a flip then needs J differences within 1e-12 of 1e-6.
#: The hyper-parameter optimisation's starts compete the same way.
TIE = (1e-12, 1e-6)
#: Proximal-point rounds of the solve (Rockafellar 1976): the regulariser re-anchored at the last end point.
PROXIMAL_ROUNDS = 2
#: Whether :meth:`GPForward.solve` runs its proximal rounds compiled (:func:`kickctl.learning.gp_compiled.
#: proximal_newton`) or in numpy (:func:`_box_newton` on :meth:`_Stack.objective`, the reference): the same
#: steps, to rounding. ``benchmarks/bench_gp_forward.py`` times both.
COMPILED_SOLVE = True


def _box_newton(fun, X, low, high, *, maxiter: int, xtol: float, halvings: int, max_step: float, floor: float,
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
