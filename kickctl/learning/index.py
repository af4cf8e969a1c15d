"""A nearest-neighbour index over points in R^d that grows one point at a time.

The associative memory gains one experience per trial and is queried before
every trial, so the index must answer k-nearest-neighbour queries quickly while
it grows. :class:`GrowingIndex` keeps a static :class:`scipy.spatial.cKDTree`
over the bulk of the points and a small brute-force buffer of the most recent
ones; the tree is rebuilt over everything once the buffer holds more than
``max(64, 2 sqrt(n))`` points (:meth:`GrowingIndex.buffer_limit`). A query
costs a tree search (O(log n)) plus a vectorised scan of the buffer; a rebuild
costs O(n log n) once every ~2 sqrt(n) additions. Up to n ~ 10^5 both stay
small next to the fixed cost of a tree query (see ``benchmarks/bench_lwr.py``).

Results are deterministic: neighbours come in ascending Euclidean distance,
ties broken by ascending index (insertion order), and the distances returned
are recomputed from the stored points by one formula, whichever part of the
index (tree or buffer) a point lives in.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["GrowingIndex"]

#: Relative slack used to detect a possible tie at the k-th distance between
#: points the tree returned and points it did not (the tree computes its own
#: distances, which may differ from ours in the last bits).
_TIE_SLACK = 1e-9


def _distances(points: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """Euclidean distances from ``xq`` to each point (the index's one formula).

    ``points`` has shape (..., c, d) and ``xq`` shape (..., d); the result has
    shape (..., c).
    """
    diff = points - xq[..., None, :]
    return np.sqrt(np.einsum("...j,...j->...", diff, diff))


class GrowingIndex:
    """k-nearest-neighbour index over a growing set of points in R^d.

    Parameters
    ----------
    dim : int, optional
        Dimension of the points. If omitted, it is fixed by the first points
        added. ``dim=0`` is allowed (every distance is then 0).
    points : array_like, shape (n, d) or (d,), optional
        Initial points (added as by :meth:`add`).
    leafsize : int, default 16
        Leaf size of the k-d tree.

    Notes
    -----
    Points are identified by their insertion order: the i-th point added has
    index i, and ``points[i]`` is that point. Points cannot be removed.

    Examples
    --------
    >>> index = GrowingIndex(2)
    >>> index.add([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    >>> index.query([0.9, 0.1], 2)
    (array([0.14142136, 0.90553851]), array([1, 0]))
    """

    def __init__(self, dim: int | None = None, *, points=None, leafsize: int = 16):
        if dim is not None and (int(dim) != dim or dim < 0):
            raise ValueError(f"dim must be a non-negative integer (got {dim!r})")
        if leafsize < 1:
            raise ValueError(f"leafsize must be >= 1 (got {leafsize!r})")
        self._dim = None if dim is None else int(dim)
        self._leafsize = int(leafsize)
        self._data = np.empty((0, 0 if dim is None else int(dim)))
        self._n = 0
        self._tree: cKDTree | None = None
        self._n_tree = 0
        self.rebuilds = 0  #: number of tree (re)builds so far (for diagnostics)
        if points is not None:
            self.add(points)

    # ------------------------------------------------------------------ state
    @property
    def dim(self) -> int | None:
        """Dimension of the points, or None while unknown (no points, no ``dim``)."""
        return self._dim

    def __len__(self) -> int:
        return self._n

    @property
    def points(self) -> np.ndarray:
        """Read-only view of all points, shape (n, d), in insertion order."""
        view = self._data[: self._n]
        view.flags.writeable = False
        return view

    @property
    def n_buffered(self) -> int:
        """Number of recent points not yet in the k-d tree (scanned by brute force)."""
        return self._n - self._n_tree

    def __repr__(self) -> str:
        return f"GrowingIndex(n={self._n}, dim={self._dim}, buffered={self.n_buffered})"

    # ----------------------------------------------------------------- growth
    def add(self, points) -> None:
        """Append one point, shape (d,), or many, shape (n, d).

        Raises
        ------
        ValueError
            If the shape does not match the index's dimension or a coordinate
            is not finite.
        """
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1:
            pts = pts[None, :]
        if pts.ndim != 2:
            raise ValueError(f"points must have shape (d,) or (n, d) (got shape {np.shape(points)})")
        if self._dim is None:
            self._dim = pts.shape[1]
            self._data = np.empty((0, self._dim))
        if pts.shape[1] != self._dim:
            raise ValueError(f"points have dimension {pts.shape[1]}, the index holds dimension {self._dim}")
        if not np.isfinite(pts).all():
            raise ValueError("points must be finite (got NaN or infinity)")
        count = len(pts)
        if count == 0:
            return
        need = self._n + count
        if need > len(self._data):
            grown = np.empty((max(need, 2 * len(self._data), 16), self._dim))
            grown[: self._n] = self._data[: self._n]
            # The tree keeps a reference to the old array's rows [:n_tree]; those
            # never change, so the old array simply lives on with the tree.
            self._data = grown
        self._data[self._n : need] = pts
        self._n = need
        if self._n - self._n_tree > self.buffer_limit(self._n) and self._dim > 0:
            self._rebuild()  # (in R^0 every distance is 0: the buffer alone serves)

    @staticmethod
    def buffer_limit(n: int) -> int:
        """Most points left out of the tree at size n: ``max(64, 2 sqrt(n))``.

        A query scans the buffer (cost ~ buffer size) and a rebuild costs
        ~ n log n once every ~buffer-size additions; with one query per
        addition (the memory's pattern) the sum is smallest for a buffer of
        order sqrt(n). (``n / 8`` would make rebuilds cheaper, O(log n) amortised,
        but every query then scans O(n) points: 12,500 at n = 100,000.)
        """
        return max(64, int(2.0 * math.sqrt(n)))

    def _rebuild(self) -> None:
        # Sliding-midpoint (balanced_tree=False) builds about twice as fast as
        # median splits here, with the same query times.
        self._tree = cKDTree(self._data[: self._n], leafsize=self._leafsize, balanced_tree=False,
                             copy_data=False)
        self._n_tree = self._n
        self.rebuilds += 1

    # ---------------------------------------------------------------- queries
    def query(self, xq, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest points to ``xq``.

        Parameters
        ----------
        xq : array_like, shape (d,) or (m, d)
            One query point, or m of them.
        k : int
            Number of neighbours wanted; clipped to ``len(self)``.

        Returns
        -------
        dist : ndarray, shape (k',) or (m, k')
            Euclidean distances, ascending, with ``k' = min(k, len(self))``.
        idx : ndarray of int, same shape
            Indices of the neighbours (insertion order); among points at the
            same distance the smaller index comes first.
        """
        xq = np.asarray(xq, dtype=float)
        single = xq.ndim == 1
        if xq.ndim not in (1, 2):
            raise ValueError(f"xq must have shape (d,) or (m, d) (got shape {xq.shape})")
        if int(k) != k or k < 0:
            raise ValueError(f"k must be a non-negative integer (got {k!r})")
        k = min(int(k), self._n)
        m = 1 if single else len(xq)
        if self._dim is not None and xq.shape[-1] != self._dim:
            raise ValueError(f"query has dimension {xq.shape[-1]}, the index holds dimension {self._dim}")
        if k == 0:
            shape = (0,) if single else (m, 0)
            return np.empty(shape), np.empty(shape, dtype=np.intp)
        if not np.isfinite(xq).all():
            raise ValueError("query points must be finite")
        Q = xq[None, :] if single else xq
        dist, idx = self._query_many(Q, k)
        return (dist[0], idx[0]) if single else (dist, idx)

    def _query_many(self, Q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        m = len(Q)
        n_tree, n = self._n_tree, self._n
        cands, cdists = [], []
        if n_tree:
            kt = min(k + 1, n_tree)
            tree_dist, tree_idx = self._tree.query(Q, kt)
            if kt == 1:
                tree_dist, tree_idx = tree_dist[:, None], tree_idx[:, None]
            tree_idx = tree_idx.astype(np.intp, copy=False)
            cands.append(tree_idx)
            cdists.append(_distances(self._data[tree_idx], Q))
        if n > n_tree:  # brute force over the buffer
            cands.append(np.broadcast_to(np.arange(n_tree, n), (m, n - n_tree)))
            cdists.append(_distances(self._data[None, n_tree:n], Q))
        cand = cands[0] if len(cands) == 1 else np.concatenate(cands, axis=1)
        cdist = cdists[0] if len(cdists) == 1 else np.concatenate(cdists, axis=1)
        dist, idx = _smallest(cdist, cand, k)
        if n_tree and kt < n_tree:
            # Points the tree did not return are at least as far (by the tree's
            # distances) as the farthest it did. If that is (about) the k-th
            # distance, one of them may tie with the k-th neighbour: redo the row.
            unsure = tree_dist[:, -1] <= dist[:, -1] * (1 + _TIE_SLACK) + 1e-300
            for row in np.flatnonzero(unsure):
                dist[row], idx[row] = self._query_exact(Q[row], k, dist[row, -1])
        return dist, idx

    def _query_exact(self, x: np.ndarray, k: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest, ties by index, given that they all lie within ``radius``."""
        parts = [np.arange(self._n_tree, self._n)]
        if self._n_tree:
            inside = self._tree.query_ball_point(x, radius * (1 + 2 * _TIE_SLACK) + 1e-300)
            parts.insert(0, np.asarray(inside, dtype=np.intp))
        cand = np.concatenate(parts)
        dist, idx = _smallest(_distances(self._data[cand], x)[None, :], cand[None, :], k)
        return dist[0], idx[0]


def _smallest(cdist: np.ndarray, cand: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the k smallest distances, ties by index; candidates are distinct per row."""
    c = cdist.shape[1]
    lead = min(k + 1, c)
    if (cdist[:, 1:lead] > cdist[:, : lead - 1]).all() and (
        lead == c or (cdist[:, lead:].min(axis=1) > cdist[:, k - 1]).all()
    ):
        # The first k are already the k nearest in strictly ascending order
        # (the usual case for tree results): no sorting, and no tie can matter.
        return cdist[:, :k], cand[:, :k]
    order = np.argsort(cdist, axis=1, kind="stable")
    sdist = np.take_along_axis(cdist, order, axis=1)
    scand = np.take_along_axis(cand, order, axis=1)
    tied = (sdist[:, 1:lead] == sdist[:, : lead - 1]).any(axis=1)
    for row in np.flatnonzero(tied):
        o = np.lexsort((cand[row], cdist[row]))
        sdist[row], scand[row] = cdist[row, o], cand[row, o]
    return sdist[:, :k], scand[:, :k]
