"""Contextual relative entropy policy search (C-REPS): the model-free peer.

An upper-level policy chooses the trajectory parameters for a context, and is
improved from batches of rollouts, without a model of the scene (Deisenroth,
Neumann & Peters, "A Survey on Policy Search for Robotics", Foundations and
Trends in Robotics 2013, section 2.4.2; Kupcsik, Deisenroth, Peters, Loh,
Vadakkepat & Neumann, "Model-based contextual policy search for data-efficient
generalization of robot skills", Artificial Intelligence 2017, where C-REPS is
the model-free baseline).

Policy and features
-------------------
The policy is linear-Gaussian in the context ``s``:
``h ~ N(a + K s, Sigma)``. The context is the stage's learner input (x0
projection and wanted xf projection), normalised by the caller (each component
divided by its range), so the policy's features are ``[1, s]``. The value
baseline ``V(s) = theta^T phi_V(s)`` has features ``[1, s]`` (``"linear"``) or
``[1, s, s_j s_l for j <= l]`` (``"quadratic"``, the default: for a Gaussian
policy and a quadratic reward the expected reward of a context is quadratic
in it).

Reward
------
The reward of a rollout is the caller's; for the kick it is meant to be
``R = -e^2``, the negative squared outcome error of the stage (physical
units), with an infeasible kick scored like the evaluation scores a miss. The
update depends on the rewards only through their order and spread: they are
standardised (maximum taken off, divided by their standard deviation) before
the dual is solved, which leaves the weights unchanged and keeps the dual well
scaled.

One update
----------
Given a batch ``(s_i, h_i, R_i)``, ``i = 1..N``, drawn from the current
policy, the new sample distribution ``p_i`` maximises the expected reward
subject to ``KL(p || uniform) <= epsilon`` and to keeping the context
distribution (``sum_i p_i phi_V(s_i) = mean phi_V``). Its dual,

    ``g(eta, theta) = eta epsilon + theta^T mean(phi_V)
    + eta log mean_i exp((R_i - theta^T phi_V(s_i)) / eta)``,

is convex; it is minimised over ``eta > 0`` and ``theta`` by L-BFGS-B with
its analytic gradient, the log-mean-exp stabilised by taking off the largest
exponent. The weights are ``d_i = exp((R_i - V(s_i) - max_j (R_j -
V(s_j))) / eta)``. At the optimum the KL divergence of the normalised weights
equals ``epsilon`` when the bound is active (``dg / d eta = epsilon - KL``),
and the weighted feature mean equals the sample mean (``dg / d theta``).
A batch needs more rollouts than the baseline has features (15 for the
quadratic features of a 4-D context), else the baseline fits the rewards
exactly and nothing is left to weigh; useful batches have several times more.

The policy is then the weighted maximum-likelihood fit: ``(a, K)`` by weighted
linear regression of ``h`` on ``[1, s]`` with a small ridge on ``K``, and
``Sigma`` the weighted covariance of the residuals (bias-corrected for the
weights, ``sum_i p_i r_i r_i^T / (1 - sum_i p_i^2)``) with its eigenvalues
floored at ``(min_std * initial std)^2`` in units of the initial standard
deviations, so exploration never collapses to nothing.

Everything here is deterministic: the state after a sequence of updates is a
pure function of the initial policy and the batches (the evaluation can rebuild
it from a trial log); only :meth:`ContextualREPS.sample` draws, from the
Generator it is given.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from kickctl.learning.features import design_matrix, n_terms
from kickctl.learning.params import VALUE_FEATURES, CREPSParams

__all__ = ["ContextualREPS", "reps_weights", "VALUE_FEATURES"]

_CREPS = CREPSParams()
#: Smallest temperature of the dual (standardised reward units).
ETA_MIN = 1e-6
#: Options of the dual's L-BFGS-B run.
DUAL_OPTIONS = {"maxiter": 1000, "ftol": 1e-12, "gtol": 1e-9}


def _features(S: np.ndarray, degree: int) -> np.ndarray:
    """``[1, s]`` (degree 1) or ``[1, s, s_j s_l, j <= l]`` (degree 2), one row per context."""
    return design_matrix(S, np.zeros(S.shape[1]), degree)


def _dual(x: np.ndarray, R: np.ndarray, Phi: np.ndarray, epsilon: float) -> tuple[float, np.ndarray]:
    """The C-REPS dual ``g(eta, theta)`` and its gradient, ``x = [eta, theta]`` (module docstring)."""
    eta, theta = x[0], x[1:]
    A = (R - Phi @ theta) / eta
    top = A.max()
    e = np.exp(A - top)
    total = e.sum()
    log_mean = top + math.log(total / len(R))
    p = e / total
    g = eta * epsilon + theta @ Phi.mean(axis=0) + eta * log_mean
    d_eta = epsilon + log_mean - p @ A
    d_theta = Phi.mean(axis=0) - p @ Phi
    return float(g), np.concatenate([[d_eta], d_theta])


def reps_weights(R, Phi, epsilon: float) -> tuple[np.ndarray, dict]:
    """The KL-bounded sample weights of one batch (the dual solved, see the module docstring).

    Parameters
    ----------
    R : array_like, shape (N,)
        Rewards.
    Phi : array_like, shape (N, f)
        Value-baseline features of the contexts (first column constant).
    epsilon : float
        The KL bound (> 0).

    Returns
    -------
    p : ndarray, shape (N,)
        Normalised weights (sum 1).
    info : dict
        ``eta`` (temperature, reward units), ``theta`` (value-baseline
        coefficients, reward units), ``kl`` (``sum p log(N p)``),
        ``effective_samples`` (``1 / sum p^2``) and ``converged`` (the
        optimiser's verdict). Rewards that are all equal give uniform weights
        (``eta`` infinite).
    """
    R = np.asarray(R, dtype=float).reshape(-1)
    Phi = np.asarray(Phi, dtype=float)
    N = len(R)
    if Phi.ndim != 2 or len(Phi) != N or N == 0 or not (np.isfinite(R).all() and np.isfinite(Phi).all()):
        raise ValueError(f"reps_weights needs finite R of shape (N,) and Phi of shape (N, f), N >= 1 "
                         f"(got {R.shape} and {Phi.shape})")
    epsilon = _check_positive("epsilon", epsilon)
    top, spread = R.max(), R.std()
    if not spread > 0:
        p = np.full(N, 1.0 / N)
        theta = np.zeros(Phi.shape[1])
        theta[0] = top
        return p, {"eta": math.inf, "theta": theta, "kl": 0.0, "effective_samples": float(N), "converged": True}
    Rs = (R - top) / spread
    x0 = np.zeros(1 + Phi.shape[1])
    x0[0] = 1.0
    res = minimize(_dual, x0, args=(Rs, Phi, epsilon), jac=True, method="L-BFGS-B",
                   bounds=[(ETA_MIN, None)] + [(None, None)] * Phi.shape[1], options=DUAL_OPTIONS)
    eta, theta = res.x[0], res.x[1:]
    A = (Rs - Phi @ theta) / eta
    d = np.exp(A - A.max())
    p = d / d.sum()
    with np.errstate(divide="ignore", invalid="ignore"):
        kl = float(np.sum(np.where(p > 0, p * np.log(N * p), 0.0)))
    theta_r = theta * spread
    theta_r[0] += top
    return p, {"eta": float(eta * spread), "theta": theta_r, "kl": kl,
               "effective_samples": float(1.0 / (p @ p)), "converged": bool(res.success)}


def _check_positive(name: str, value) -> float:
    if isinstance(value, bool) or not (isinstance(value, (int, float, np.floating, np.integer))
                                       and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0 (got {value!r})")
    return float(value)


class ContextualREPS:
    """Contextual REPS with a linear-Gaussian policy ``h ~ N(a + K s, Sigma)``.

    Parameters
    ----------
    mean : array_like, shape (p,)
        The initial policy's h at context 0 (``a``), e.g. the nominal kick.
    std : array_like, shape (p,)
        The initial exploration standard deviation of each h component
        (``Sigma = diag(std^2)``); also the units of the covariance floor.
    context_dim : int
        Length of the (normalised) context.
    gain : array_like, shape (p, context_dim), optional
        The initial ``K`` (default zero).
    epsilon : float, default 0.5
        The KL bound of each update.
    value_features : {"quadratic", "linear"}, default "quadratic"
        Features of the value baseline ``V(s)``.
    ridge : float, default 1e-6
        Ridge penalty on ``K`` in the weighted regression (the weights sum to 1).
    min_std : float, default 1e-3
        Floor of the policy's standard deviation in every direction, as a
        fraction of the initial ``std``.

    Examples
    --------
    >>> import numpy as np
    >>> policy = ContextualREPS([0.0, 1.0], [0.5, 0.5], context_dim=1)
    >>> rng = np.random.default_rng(0)
    >>> for _ in range(20):
    ...     S = rng.uniform(-1, 1, size=(100, 1))
    ...     H = policy.sample(S, rng)
    ...     R = -((H - np.c_[2 * S[:, 0], -S[:, 0]]) ** 2).sum(axis=1)  # best: h = (2 s, -s)
    ...     info = policy.update(S, H, R)
    >>> np.round(policy.policy_mean([0.5]), 1).tolist()
    [1.0, -0.5]
    """

    def __init__(self, mean, std, context_dim: int, *, gain=None, epsilon: float = _CREPS.epsilon,
                 value_features: str = _CREPS.value_features, ridge: float = _CREPS.ridge,
                 min_std: float = _CREPS.min_std):
        self._a = np.asarray(mean, dtype=float).reshape(-1).copy()
        p = self._a.size
        self._std0 = np.asarray(std, dtype=float).reshape(-1).copy()
        if self._std0.size != p or not (np.isfinite(self._std0).all() and (self._std0 > 0).all()):
            raise ValueError(f"std must have {p} finite positive components, one per h component "
                             f"(got {self._std0.tolist()})")
        if not np.isfinite(self._a).all():
            raise ValueError(f"mean must be finite (got {self._a.tolist()})")
        if isinstance(context_dim, bool) or int(context_dim) != context_dim or context_dim < 0:
            raise ValueError(f"context_dim must be a whole number >= 0 (got {context_dim!r})")
        self.context_dim = int(context_dim)
        self._K = np.zeros((p, self.context_dim)) if gain is None else np.array(gain, dtype=float)
        if self._K.shape != (p, self.context_dim) or not np.isfinite(self._K).all():
            raise ValueError(f"gain must be a finite ({p}, {self.context_dim}) matrix (got shape {self._K.shape})")
        self.epsilon = _check_positive("epsilon", epsilon)
        if value_features not in VALUE_FEATURES:
            raise ValueError(f"value_features must be one of {VALUE_FEATURES} (got {value_features!r})")
        self.value_features = value_features
        if isinstance(ridge, bool) or not (math.isfinite(ridge) and ridge >= 0):
            raise ValueError(f"ridge must be a finite number >= 0 (got {ridge!r})")
        self.ridge = float(ridge)
        self.min_std = _check_positive("min_std", min_std)
        self._set_covariance(np.diag(self._std0**2))
        self.updates = 0  #: updates applied so far

    @classmethod
    def from_demonstrations(cls, S, H, std, **options) -> ContextualREPS:
        """The initial policy fitted to demonstrations: ``(a, K)`` by (ridge) least squares.

        Parameters
        ----------
        S : array_like, shape (n, context_dim)
            The demonstrations' normalised contexts.
        H : array_like, shape (n, p)
            Their h.
        std : array_like, shape (p,)
            Initial exploration standard deviations.
        **options
            The constructor's keyword options.
        """
        S = np.asarray(S, dtype=float)
        H = np.asarray(H, dtype=float)
        if S.ndim != 2 or H.ndim != 2 or len(S) != len(H) or len(S) == 0:
            raise ValueError(f"demonstrations need S of shape (n, d) and H of shape (n, p), n >= 1 "
                             f"(got {S.shape} and {H.shape})")
        policy = cls(H[0], std, S.shape[1], **options)
        policy._a, policy._K = policy._fit_mean(S, H, np.full(len(S), 1.0 / len(S)))
        return policy

    # -- state ---------------------------------------------------------------
    @property
    def mean(self) -> np.ndarray:
        """``a``, the policy's h at context 0."""
        return self._a.copy()

    @property
    def gain(self) -> np.ndarray:
        """``K``, shape (p, context_dim)."""
        return self._K.copy()

    @property
    def covariance(self) -> np.ndarray:
        """``Sigma``, shape (p, p)."""
        return self._Sigma.copy()

    def _set_covariance(self, Sigma: np.ndarray) -> None:
        scaled = Sigma / np.outer(self._std0, self._std0)
        vals, vecs = np.linalg.eigh(0.5 * (scaled + scaled.T))
        scaled = (vecs * np.maximum(vals, self.min_std**2)) @ vecs.T
        self._Sigma = 0.5 * (scaled + scaled.T) * np.outer(self._std0, self._std0)
        self._chol = np.linalg.cholesky(self._Sigma)

    # -- acting --------------------------------------------------------------
    def _contexts(self, s) -> tuple[np.ndarray, bool]:
        S = np.asarray(s, dtype=float)
        single = S.ndim <= 1
        S = S.reshape(1, -1) if single else S
        if S.ndim != 2 or S.shape[1] != self.context_dim or not np.isfinite(S).all():
            raise ValueError(f"contexts must be finite with {self.context_dim} component(s) "
                             f"(got shape {np.shape(s)})")
        return S, single

    def policy_mean(self, s) -> np.ndarray:
        """``a + K s``: shape (p,) for one context, (m, p) for m."""
        S, single = self._contexts(s)
        M = self._a + S @ self._K.T
        return M[0] if single else M

    def sample(self, s, rng: np.random.Generator) -> np.ndarray:
        """Draws from the policy: ``a + K s + chol(Sigma) z``, one ``standard_normal(p)`` per context, in order."""
        S, single = self._contexts(s)
        Z = rng.standard_normal((len(S), self._a.size))
        H = self._a + S @ self._K.T + Z @ self._chol.T
        return H[0] if single else H

    # -- learning ------------------------------------------------------------
    def _fit_mean(self, S, H, p) -> tuple[np.ndarray, np.ndarray]:
        Phi = _features(S, 1)
        G = Phi.T @ (Phi * p[:, None])
        G[1:, 1:] += self.ridge * np.eye(self.context_dim)
        beta = np.linalg.solve(G, Phi.T @ (H * p[:, None]))
        return beta[0].copy(), beta[1:].T.copy()

    def update(self, S, H, R) -> dict:
        """One C-REPS update from a batch of rollouts of the current policy.

        Parameters
        ----------
        S : array_like, shape (N, context_dim)
            Normalised contexts.
        H : array_like, shape (N, p)
            The h executed.
        R : array_like, shape (N,)
            Their rewards (higher is better).

        Returns
        -------
        dict
            :func:`reps_weights`'s info.

        Raises
        ------
        ValueError
            If the shapes disagree, a value is not finite, or the batch has
            no more rollouts than the value baseline has features (it would
            fit the rewards exactly and leave nothing to weigh; a useful batch
            has several times as many).
        """
        S, _ = self._contexts(S)
        H = np.asarray(H, dtype=float)
        R = np.asarray(R, dtype=float).reshape(-1)
        N = len(S)
        if H.shape != (N, self._a.size) or R.shape != (N,):
            raise ValueError(f"a batch needs S (N, {self.context_dim}), H (N, {self._a.size}) and R (N,) "
                             f"(got {S.shape}, {H.shape}, {R.shape})")
        degree = 2 if self.value_features == "quadratic" else 1
        n_features = n_terms(self.context_dim, degree)
        if N <= n_features:
            raise ValueError(f"a batch of {N} rollouts is too small for a {self.value_features} value baseline "
                             f"over a {self.context_dim}-D context: it needs more than {n_features} rollouts")
        if not (np.isfinite(H).all() and np.isfinite(R).all()):
            raise ValueError("batch h and rewards must be finite")
        p, info = reps_weights(R, _features(S, degree), self.epsilon)
        a, K = self._fit_mean(S, H, p)
        resid = H - a - S @ K.T
        spread = 1.0 - p @ p
        Sigma = (resid * p[:, None]).T @ resid / spread if spread > 1e-12 else np.zeros((a.size, a.size))
        self._a, self._K = a, K
        self._set_covariance(Sigma)
        self.updates += 1
        return info
