"""The forward model's data starts: the stored h with the least objective at a condition, screened cheaply.

The kernel is a product of an x0 part and an h part, so the posterior mean at
every distinct stored h for a new x0 is one matrix-vector product with the h
parts between the stored h and the experiences (:class:`_Screen`), and the
squared miss of the mean bounds the objective from below: the variance term is
computed only for the candidates that bound leaves in the running.
"""

from __future__ import annotations

import numpy as np

from kickctl.learning.gp.posterior import _Posterior

__all__ = ["_Screen"]


def _h_kernel(A: np.ndarray, B: np.ndarray, length: np.ndarray) -> np.ndarray:
    """``exp(-|(a - b) / length|^2 / 2)`` for every row a of A and b of B, component by component (the same
    arithmetic for every element, whatever the shapes)."""
    acc = np.zeros((len(A), len(B)))
    for c in range(A.shape[1]):
        dc = (A[:, None, c] - B[None, :, c]) / length[c]
        acc += dc * dc
    return np.exp(-0.5 * acc)


class _Screen:
    """The distinct stored h of a fitted forward model and, per posterior, ``E[i, n] = exp(-|(h_i - h_n) /
    l_h|^2 / 2)`` between them and every experience.

    Built by :meth:`grown` at every fit: grown by the new rows and columns while
    the kernels stay (O(N) per trial), rebuilt after a refit; each element is
    computed by the same element-wise arithmetic either way, so a rebuilt model
    holds the same E bit for bit.
    """

    def __init__(self, factors: list, n: int, first: np.ndarray, E: list[np.ndarray], stored: np.ndarray,
                 posteriors: list[_Posterior], Linv: np.ndarray, d0: int):
        self.factors, self.n, self.first, self.E = factors, n, first, E  # what E was computed for
        self.stored = stored  # the distinct stored h (k, dh), in order of first occurrence
        self.posteriors, self.Linv, self.d0 = posteriors, Linv, d0  # the fitted model's

    @classmethod
    def grown(cls, old: _Screen | None, gp, d0: int, H: np.ndarray) -> _Screen:
        """The screen of the fitted scheduled GP ``gp`` whose h are ``H`` (n, dh), the inputs' last
        components after ``d0`` x0 ones, grown from ``old`` where its kernels are still ``gp``'s."""
        # the stored h, each once, in order of first occurrence: candidate starts of the solve
        first = np.sort(np.unique(H, axis=0, return_index=True)[1])
        Z = gp._Z
        n = len(Z)
        same = (old is not None and len(old.factors) == len(gp._factors)
                and all(a is b for a, b in zip(old.factors, gp._factors)) and old.n <= n
                and len(old.first) <= len(first) and np.array_equal(old.first, first[:len(old.first)]))
        E = []
        for j, f in enumerate(gp._factors):
            lh = f.length[d0:]
            if same:
                m, k = old.n, len(old.first)
                top = np.concatenate([old.E[j], _h_kernel(Z[first[:k], d0:], Z[m:, d0:], lh)], axis=1)
                E.append(np.concatenate([top, _h_kernel(Z[first[k:], d0:], Z[:, d0:], lh)], axis=0))
            else:
                E.append(_h_kernel(Z[first, d0:], Z[:, d0:], lh))
        return cls(list(gp._factors), n, first, E, H[first], gp.posteriors, gp.stack.Linv, d0)

    def means(self, x0_u: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """The posterior mean at ``[x0_u, h]`` for every stored h (k, p), by E; and per posterior the x0
        part of the kernel rows, ``c exp(-|(x0_n - x0_u) / l_x0|^2 / 2)`` (n,), for :meth:`variances`."""
        out, ex0s = [], []
        for post, E in zip(self.posteriors, self.E):
            acc = np.zeros(len(post.X))
            for c in range(self.d0):
                dc = (post.X[:, c] - x0_u[c]) / post.length[c]
                acc += dc * dc
            ex0 = post.constant * np.exp(-0.5 * acc)
            out.append(post.y_mean + post.y_std * (E @ (ex0[:, None] * post.alpha)))
            ex0s.append(ex0)
        return np.concatenate(out, axis=1), ex0s

    def variances(self, sel: np.ndarray, ex0s: list[np.ndarray]) -> np.ndarray:
        """``sum`` over outputs of the latent variance at the stored h ``sel`` for the x0 whose kernel parts
        :meth:`means` gave (``ex0s``): the kernel rows from E, no exponential."""
        total = np.zeros(len(sel))
        for post, E, Linv, ex0 in zip(self.posteriors, self.E, self.Linv, ex0s):
            Kz = E[sel] * ex0  # (k, n)
            V = Linv @ Kz.T
            total += np.maximum(post.constant - np.einsum("nk,nk->k", V, V), 0.0) * float((post.y_std**2).sum())
        return total

    def data_starts(self, x0_u, target, n_data: int, w: float, low, high, unit: float) -> np.ndarray:
        """The ``n_data`` stored h with the least ``J / unit`` at ``x0_u`` (first among equals), clipped.

        The squared miss of the mean is a lower bound of J (the variance term is
        >= 0), so J's variance term is computed only for the candidates in
        increasing order of that bound until the next bound exceeds the
        ``n_data``-th least J found: the same choice as scoring every stored h,
        at a fraction of the O(N^3) cost once the memory is large.
        """
        if n_data == 0:
            return np.empty((0, len(low)))
        stored = self.stored
        means, ex0s = self.means(x0_u)
        r = means - target
        bound = np.einsum("mp,mp->m", r, r) / unit
        if w > 0:
            J = np.full(len(stored), np.inf)
            order = np.argsort(bound, kind="stable")
            done, chunk = 0, max(32, 2 * n_data)
            while done < len(order):
                sel = order[done:done + chunk]
                J[sel] = bound[sel] + w * self.variances(sel, ex0s) / unit
                done += len(sel)
                if done >= n_data:
                    kth = np.sort(J[order[:done]])[n_data - 1]
                    if done == len(order) or bound[order[done]] > kth:
                        break
        else:
            J = bound
        return np.clip(stored[np.argsort(J, kind="stable")[:n_data]], low, high)
