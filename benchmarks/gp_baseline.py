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
(scikit-learn's L-BFGS-B, from the initial values above plus
``n_restarts_optimizer`` log-uniform draws within the bounds).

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
``refit_start`` the initial kernel is used unoptimised. Each optimisation
starts afresh from the initial kernel (not from the previous optimum), and its
restarts are drawn from a seed derived from the model's seed, the refit size
and the output, so:

    the model for N experiences is a pure function of (seed, first
    ``last_refit_size(N)`` experiences, all N experiences).

A model fitted once on the first t experiences of a log therefore predicts
bit for bit what the model fed those experiences one at a time predicted after
the t-th (tested). ``fit`` keeps the last optimised kernel while the data keep
the same first ``s`` rows, so feeding a growing memory costs one Cholesky
factorisation per trial plus an optimisation at each refit size.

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

import math
import warnings
from dataclasses import dataclass
from numbers import Integral

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.optimize import minimize

from kickctl.learning.params import GP_OUTPUTS, GPParams, GPSolveParams

__all__ = ["GPInverse", "GPForward", "refit_sizes", "last_refit_size",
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
#: Options of the L-BFGS-B runs of :meth:`GPForward.solve`.
SOLVE_OPTIONS = {"maxiter": 200, "ftol": 1e-15, "gtol": 1e-12}
_GP, _SOLVE = GPParams(), GPSolveParams()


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
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _initial_kernel(d: int):
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    return (ConstantKernel(1.0, CONSTANT_BOUNDS) * RBF(np.full(d, LENGTH_SCALE), LENGTH_SCALE_BOUNDS)
            + WhiteKernel(NOISE_LEVEL, NOISE_BOUNDS))


@dataclass(frozen=True)
class _Posterior:
    """The posterior of one fitted scikit-learn GP, in closed form (means, latent variances, gradients).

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

    @classmethod
    def of(cls, gpr) -> _Posterior:
        k = gpr.kernel_
        return cls(gpr.X_train_, gpr.L_, gpr.alpha_.reshape(len(gpr.X_train_), -1),
                   np.reshape(gpr._y_train_mean, -1), np.reshape(gpr._y_train_std, -1),
                   float(k.k1.k1.constant_value), np.broadcast_to(k.k1.k2.length_scale, gpr.X_train_.shape[1:]),
                   float(k.k2.noise_level))

    def evaluate(self, Z: np.ndarray, *, var: bool = True, grad: bool = False):
        """Mean (m, q), latent variance (m, q) or None, and with ``grad`` their gradients (m, q, d)."""
        diff = (self.X[None, :, :] - Z[:, None, :]) / self.length  # (m, n, d)
        Kz = self.constant * np.exp(-0.5 * np.einsum("mnd,mnd->mn", diff, diff))  # (m, n)
        mean = self.y_mean + self.y_std * (Kz @ self.alpha)
        variance = None
        if var:
            V = solve_triangular(self.L, Kz.T, lower=True, check_finite=False)  # (n, m)
            latent = np.maximum(self.constant - np.einsum("nm,nm->m", V, V), 0.0)
            variance = latent[:, None] * self.y_std**2
        if not grad:
            return mean, variance
        dK = Kz[:, :, None] * diff / self.length  # d k(z)_i / d z, (m, n, d)
        dmean = self.y_std[None, :, None] * np.einsum("mnd,nq->mqd", dK, self.alpha)
        dvar = None
        if var:
            Kinv_k = cho_solve((self.L, True), Kz.T, check_finite=False)  # (n, m)
            dlatent = -2.0 * np.einsum("nm,mnd->md", Kinv_k, dK)
            dvar = dlatent[:, None, :] * (self.y_std**2)[None, :, None]
        return mean, variance, dmean, dvar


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
        self._kernels = None  # the kernels optimised at self._optimised_at
        self._optimised_at: int | None = None
        self._prefix: tuple[bytes, bytes] | None = None  # the data the kernels were optimised on
        self.kernels: tuple = ()  # the kernels of the posteriors
        self.fitted_at: int | None = None  # refit size of the kernels in use (None: initial kernel)
        self.posteriors: list[_Posterior] = []
        self.n = 0

    def fit(self, Z: np.ndarray, Y: np.ndarray) -> None:
        with _one_blas_thread():
            self._fit(Z, Y)

    def _fit(self, Z: np.ndarray, Y: np.ndarray) -> None:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor

        n, d = Z.shape
        groups = [Y] if self.outputs == "shared" else [Y[:, [j]] for j in range(Y.shape[1])]
        s = last_refit_size(n, start=self.start, growth=self.growth)
        if s is None:
            kernels = [_initial_kernel(d)] * len(groups)
        elif s == self._optimised_at and self._prefix == (Z[:s].tobytes(), Y[:s].tobytes()):
            kernels = self._kernels
        else:
            kernels = []
            for j, y in enumerate(groups):
                state = np.random.SeedSequence(self.entropy, spawn_key=(s, j)).generate_state(1)[0]
                gpr = GaussianProcessRegressor(_initial_kernel(d), normalize_y=True,
                                               n_restarts_optimizer=self.n_restarts, random_state=int(state))
                with warnings.catch_warnings():
                    # length scales of irrelevant inputs run to their upper bound, by design
                    warnings.simplefilter("ignore", ConvergenceWarning)
                    gpr.fit(Z[:s], y[:s])
                kernels.append(gpr.kernel_)
            self.optimisations += 1
            self._kernels, self._optimised_at = kernels, s
            self._prefix = (Z[:s].tobytes(), Y[:s].tobytes())
        self.posteriors = [
            _Posterior.of(GaussianProcessRegressor(kernel, normalize_y=True, optimizer=None).fit(Z, y))
            for kernel, y in zip(kernels, groups)]
        self.kernels, self.fitted_at, self.n = tuple(kernels), s, n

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

    def fit(self, U, H) -> GPInverse:
        """The model for the experiences ``(U[i], H[i])``, in this order.

        Parameters
        ----------
        U : array_like, shape (n, d)
            Normalised stage inputs.
        H : array_like, shape (n, p)
            The stage's h components.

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
        self._gp.fit(U, H)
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

    def fit(self, X0, H, XF) -> GPForward:
        """The model for the experiences ``(X0[i], H[i]) -> XF[i]``, in this order.

        Parameters
        ----------
        X0 : array_like, shape (n, d0)
            Normalised x0 projections (``d0`` may be 0).
        H : array_like, shape (n, dh)
            Normalised h components.
        XF : array_like, shape (n, p)
            Achieved xf projections, output units.

        Returns
        -------
        self
        """
        H = _matrix("H", H)
        X0 = _matrix("X0", X0, n=len(H))
        XF = _matrix("XF", XF, n=len(H))
        if len(H) == 0:
            raise ValueError("GPForward needs at least one experience to fit (got none)")
        self._gp.fit(np.concatenate([X0, H], axis=1), XF)
        self._dims = (X0.shape[1], H.shape[1], XF.shape[1])
        # the stored h, each once, in order of first occurrence: candidate starts of solve
        self._distinct_h = H[np.sort(np.unique(H, axis=0, return_index=True)[1])]
        return self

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

    def solve(self, x0_u, target, h_low, h_high, *, starts: int = _SOLVE.starts, rng: np.random.Generator,
              data_starts: int | None = _SOLVE.data_starts,
              variance_weight: float = _SOLVE.variance_weight) -> tuple[np.ndarray, dict]:
        """The h in the box whose predicted outcome at ``x0_u`` is nearest ``target``.

        Minimises ``J(h) = ||mean(x0_u, h) - target||^2 + variance_weight *
        sum(var(x0_u, h))`` over ``h_low <= h <= h_high`` by L-BFGS-B with the
        analytic gradient of the posterior, from several starts; the best end
        point wins (the first among equals). ``variance_weight = 1`` makes J the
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
            deviation), ``residual`` (``||predicted - target||``),
            ``predicted_error`` (``sqrt(residual^2 + ||std||^2)``, the expected
            outcome error), ``objective`` (``J(h)``), ``starts`` and
            ``data_starts`` (numbers used).
        """
        d0, dh, p = self._check_fitted()
        x0_u = _vector("x0_u", x0_u, d0)
        target = _vector("target", target, p)
        low, high = _vector("h_low", h_low, dh), _vector("h_high", h_high, dh)
        if (low > high).any():
            raise ValueError(f"h_low must not exceed h_high (got {low.tolist()} and {high.tolist()})")
        if isinstance(starts, bool) or not isinstance(starts, Integral) or starts < 1:
            raise ValueError(f"starts must be a whole number >= 1 (got {starts!r})")
        n_data = math.ceil(starts / 2) if data_starts is None else data_starts
        if isinstance(n_data, bool) or not isinstance(n_data, Integral) or not 0 <= n_data <= starts:
            raise ValueError(f"data_starts must be a whole number in 0..starts (got {data_starts!r})")
        if not (math.isfinite(variance_weight) and variance_weight >= 0):
            raise ValueError(f"variance_weight must be a finite number >= 0 (got {variance_weight!r})")
        random_starts = rng.uniform(low, high, size=(starts - n_data, dh))
        n_data = min(int(n_data), len(self._distinct_h))
        w = float(variance_weight)
        # J is divided by the outputs' total variance over the data: the same minimiser,
        # and L-BFGS-B's tolerances then mean the same whatever the output units
        unit = float(sum((post.y_std**2).sum() for post in self._gp.posteriors))

        def objective(h):
            mean, var, dmean, dvar = self._gp.evaluate(self._inputs(x0_u, h[None, :]), var=w > 0, grad=True)
            r = mean[0] - target
            J = r @ r
            grad = 2.0 * r @ dmean[0, :, d0:]
            if w > 0:
                J += w * var[0].sum()
                grad += w * dvar[0, :, d0:].sum(axis=0)
            return J / unit, grad / unit

        if n_data:  # (few BLAS calls: not worth a thread limit)
            stored = self._distinct_h
            mean, var = self._gp.evaluate(self._inputs(x0_u, stored), var=w > 0)
            J = ((mean - target) ** 2).sum(axis=1) + (w * var.sum(axis=1) if w > 0 else 0.0)
            data = np.clip(stored[np.argsort(J, kind="stable")[:n_data]], low, high)
        else:
            data = np.empty((0, dh))
        best = None
        with _one_blas_thread():
            for h_start in np.concatenate([data, random_starts]):
                res = minimize(objective, h_start, jac=True, method="L-BFGS-B", bounds=list(zip(low, high)),
                               options=SOLVE_OPTIONS)
                if best is None or res.fun < best.fun:
                    best = res
            h = np.clip(best.x, low, high)
            xf, info = self.predict(x0_u, h)
        residual = float(np.linalg.norm(xf - target))
        return h, {"predicted": xf, "std": info["std"], "residual": residual,
                   "predicted_error": math.hypot(residual, info["predicted_error"]),
                   "objective": float(best.fun * unit), "starts": n_data + len(random_starts), "data_starts": n_data}
