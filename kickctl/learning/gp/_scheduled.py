"""The core both models share: GP regression with the refit schedule, and the checks of their inputs.

:class:`_ScheduledGP` keeps, for the data it was fitted on, the kernels
optimised at the last refit size (:mod:`kickctl.learning.gp.schedule`,
:mod:`kickctl.learning.gp.likelihood`), a Cholesky factor per GP grown one row
per trial and the posteriors (:mod:`kickctl.learning.gp.posterior`).
:class:`_Model` is the base of :class:`~kickctl.learning.gp.GPInverse` and
:class:`~kickctl.learning.gp.GPForward`: their options and diagnostics.
"""

from __future__ import annotations

import functools
import hashlib
import math
from numbers import Integral

import numpy as np

from kickctl.learning.gp.kernel import initial_kernel, kernel_values, log_bounds
from kickctl.learning.gp.likelihood import REFITS, RefitCache, optimise_lml
from kickctl.learning.gp.posterior import _Factor, _Posterior, _Stack
from kickctl.learning.gp.schedule import carried_refit_sizes, check_schedule
from kickctl.learning.params import GP_OUTPUTS, LENGTH_PRIORS, GPParams

__all__ = ["_ScheduledGP", "_Model"]

_GP = GPParams()


def _entropy(seed) -> int:
    """An integer seed from an int, a SeedSequence or a Generator (which gives one draw)."""
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(2**63))
    if isinstance(seed, np.random.SeedSequence):
        return int(seed.generate_state(2, np.uint64)[0])
    if isinstance(seed, Integral) and not isinstance(seed, bool) and seed >= 0:
        return int(seed)
    raise ValueError(f"seed must be an int >= 0, a numpy SeedSequence or Generator (got {seed!r})")


@functools.cache
def _blas():
    """The process's BLAS libraries (threadpoolctl), found once: ``threadpool_limits()`` re-scans the
    loaded libraries (reads /proc/self/maps) at every call, which cost more than a posterior update."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController().select(user_api="blas")


def _one_blas_thread():
    """A context in which BLAS runs on one thread.

    GP matrices here are small (N <= a few thousand): one thread was faster at
    every size measured, and results then do not depend on the machine's
    thread count.
    """
    return _blas().limit(limits=1)


class _ScheduledGP:
    """GP regression Z -> Y (p outputs) with the refit schedule; the shared core of both models."""

    def __init__(self, n_restarts_optimizer, refit_start, refit_growth, outputs, seed, cache: RefitCache = REFITS,
                 length_prior: str = "none"):
        if isinstance(n_restarts_optimizer, bool) or not isinstance(n_restarts_optimizer, Integral) \
                or n_restarts_optimizer < 0:
            raise ValueError(f"n_restarts_optimizer must be a whole number >= 0 (got {n_restarts_optimizer!r})")
        check_schedule(refit_start, refit_growth)
        if outputs not in GP_OUTPUTS:
            raise ValueError(f"outputs must be one of {GP_OUTPUTS} (got {outputs!r})")
        self.n_restarts = int(n_restarts_optimizer)
        self.start, self.growth = int(refit_start), float(refit_growth)
        self.outputs = outputs
        if length_prior not in LENGTH_PRIORS:
            raise ValueError(f"length_prior must be one of {LENGTH_PRIORS} (got {length_prior!r})")
        self.length_prior = length_prior
        self.entropy = _entropy(seed)
        self.cache = cache  # optimised hyper-parameters by data prefix, shared with other models or not
        self.optimisations = 0  # hyper-parameter optimisations run so far (for diagnostics and tests)
        self.appended = 0  # rows appended to a factor (not refactored) so far (for diagnostics and tests)
        self._optimised = None  # the log hyper-parameters optimised at self._optimised_at
        self._optimised_at: int | None = None
        self._prefix: tuple[bytes, bytes] | None = None  # the data the kernels were optimised on
        self.thetas: tuple = ()  # the log hyper-parameters of the posteriors' kernels (None: the initial kernel)
        self._d = 0  # their input dimension
        self.fitted_at: int | None = None  # refit size of the kernels in use (None: initial kernel)
        self.posteriors: list[_Posterior] = []
        self._factors: list[_Factor] = []
        self._Z = np.empty((0, 0))  # the inputs the factors hold
        self.n = 0
        self._carried = 0  # how many of the first rows come from another run (fit's carried)
        self.kept: dict[int, tuple] = {}  # refit size -> log hyper-parameters given from a log (keep)
        self.verify = None  # verify(n, kept, derived): re-derive every kept refit and check it (replay)
        self._refits: list[tuple[int, tuple]] = []  # refits obtained since take_refits last drained them
        self._seen: dict[int, str] = {}  # refit size -> the data key its hyper-parameters were obtained for

    def fit(self, Z: np.ndarray, Y: np.ndarray, carried: int = 0) -> None:
        """The posterior of (Z, Y); the first ``carried`` rows come from another run
        (:func:`carried_refit_sizes` is then the schedule)."""
        with _one_blas_thread():
            self._fit(Z, Y, int(carried))

    def _sizes(self, n: int) -> list[int]:
        return carried_refit_sizes(n, self._carried, start=self.start, growth=self.growth)

    @property
    def kernels(self) -> tuple:
        """The kernels of the posteriors as scikit-learn objects (made on demand: the numerics need none)."""
        return tuple(initial_kernel(self._d) if t is None else initial_kernel(self._d).clone_with_theta(t)
                     for t in self.thetas)

    def _optimise(self, Z, groups, s, d):
        """The log hyper-parameters optimised at refit size ``s`` (one array per GP): the chain of
        optimisations at every refit size up to ``s``, each warm-started from the one before (kept per data
        prefix in this instance and in :attr:`cache`: a pure function of the seed, the options and the
        data), or for a size in :attr:`kept` the log's."""
        sizes = self._sizes(s)
        Y = np.concatenate(groups, axis=1)
        thetas = None
        for r in sizes:
            digest = hashlib.sha256(Z[:r].tobytes() + Y[:r].tobytes() + str(Z.shape[1:] + Y.shape[1:]).encode()
                                    ).hexdigest()
            kept = self.kept.get(r)
            if kept is not None and self.verify is None:
                found = kept  # the log's: authoritative, not optimised again
            else:
                key = (self.entropy, self.n_restarts, self.outputs, self.length_prior, self.start, self.growth,
                       self._carried, r, digest)
                found = self.cache.get(key)
                if found is None:
                    found = tuple(optimise_lml(Z[:r], y[:r], self._restart_draws(r, j, d) if thetas is None else [],
                                               None if thetas is None else thetas[j], prior=self.length_prior)
                                  for j, y in enumerate(groups))
                    self.optimisations += 1
                    self.cache.put(key, found)
                if kept is not None:  # re-derived to check it; the log's is used
                    self.verify(r, kept, found)
                    found = kept
            if self._seen.get(r) != digest:
                self._seen[r] = digest
                self._refits.append((r, found))
            thetas = found
        return list(thetas)

    def keep(self, n: int, thetas) -> None:
        """Use ``thetas`` (log hyper-parameters, one array per GP) as the refit at size ``n`` instead of
        optimising them: the fitted state a trial log kept (:meth:`take_refits` of the live model)."""
        self.kept[int(n)] = tuple(np.array(t, float) for t in thetas)

    def take_refits(self) -> list[tuple[int, tuple]]:
        """The refits (size, log hyper-parameters per GP) this instance obtained since the last call, in order."""
        out, self._refits = self._refits, []
        return out

    def _restart_draws(self, r: int, j: int, d: int) -> list[np.ndarray]:
        """The random starts of the chain's first optimisation (output group j), log-uniform in the bounds."""
        state = np.random.SeedSequence(self.entropy, spawn_key=(r, j))
        lo, hi = log_bounds(d)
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
                thetas = [None] * len(groups)  # the initial kernel
            else:
                if not (s == self._optimised_at and self._prefix == (Z[:s].tobytes(), Y[:s].tobytes())):
                    self._optimised, self._optimised_at = self._optimise(Z, groups, s, d), s
                    self._prefix = (Z[:s].tobytes(), Y[:s].tobytes())
                thetas = self._optimised
            self._factors = [_Factor(*kernel_values(t, d)) for t in thetas]
            for f in self._factors:
                f.start(Z[:s or 0])
            m = s or 0
            self.thetas, self.fitted_at, self._d = tuple(thetas), s, d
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

    def noise_std(self) -> np.ndarray:
        """The fitted observation noise's standard deviation per output, output units (the white kernel's
        level is in standardised units): what an outcome adds to the latent uncertainty."""
        return np.concatenate([math.sqrt(p.noise) * p.y_std for p in self.posteriors])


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
                 refit_growth: float = _GP.refit_growth, outputs: str = _GP.outputs, seed=0,
                 cache: RefitCache | None = None, length_prior: str = _GP.length_prior):
        self._gp = _ScheduledGP(n_restarts_optimizer, refit_start, refit_growth, outputs, seed,
                                REFITS if cache is None else cache, length_prior)
        self._dims: tuple[int, ...] | None = None

    @property
    def optimisations(self) -> int:
        """Hyper-parameter optimisations run by this instance so far."""
        return self._gp.optimisations

    def keep(self, n: int, thetas) -> None:
        """Take the hyper-parameters of the refit at data size ``n`` from a log instead of optimising them
        (see :meth:`take_refits`)."""
        self._gp.keep(n, thetas)

    def take_refits(self) -> list[tuple[int, tuple]]:
        """The refits run (or taken from the cache or a log) since the last call: ``(n, thetas)``, the data
        size and the log hyper-parameters of each GP (scikit-learn's theta order), in order. Given back to
        :meth:`keep` of a model fitted to the same data, they make it this one, bit for bit."""
        return self._gp.take_refits()

    @property
    def verify(self):
        """``verify(n, kept, derived)`` or None: when set, a refit whose hyper-parameters were kept (:meth:`keep`)
        is optimised again and both are handed to it (a replay's check); the kept ones are used still."""
        return self._gp.verify

    @verify.setter
    def verify(self, fn) -> None:
        self._gp.verify = fn

    @property
    def kernels(self) -> tuple:
        """The kernels in use (scikit-learn objects), one per GP."""
        return self._gp.kernels
