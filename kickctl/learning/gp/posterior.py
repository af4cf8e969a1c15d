"""The posterior of a fitted GP in closed form: its Cholesky factor, one GP's posterior, several stacked.

:class:`_Factor` holds ``K = L L^T`` and ``L^-1``, grown one row per trial;
:class:`_Posterior` is one GP's posterior (means, latent variances and their
derivatives) from the factor and the outputs, standardised as scikit-learn's
``normalize_y=True`` does; :class:`_Stack` evaluates the solve's objective over
all the GPs of a model at once. These compute the posterior: scikit-learn's
``GaussianProcessRegressor`` is used only in the tests, as the reference.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.linalg import solve_triangular

from kickctl.learning.gp.kernel import JITTER

__all__ = ["_Factor", "_Posterior", "_Stack"]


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
        # first (most of an update's time at N = 400); solve_triangular reads it transposed in place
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
        O(n^2) work (a three-operand ``einsum`` over (P, m, n, e, e) took most of an evaluation's
        batched solve)."""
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
