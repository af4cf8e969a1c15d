"""The associative memory: an append-only store of experiences with a neighbour index.

An experience is one executed trial as a stage's learner sees it: the input
``u`` (the stage's projection of the initial conditions and of the *achieved*
final conditions, in physical units) and the output ``h`` (the stage's part of
the trajectory parameters). Every feasible trial is a true sample of the
manifold of the paper (section 2.2), whether or not it hit its target, so every
one is stored. Infeasible trials carry no ``xf`` and are not stored.

Distances are taken in normalised units: each input component divided by its
declared range (``scale``), so that components in m/s, rad and m weigh alike.
The neighbour index grows with the memory
(:class:`~kickctl.learning.index.GrowingIndex`) and holds the normalised
inputs, so a query stays fast at 100,000 entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kickctl.learning.index import GrowingIndex
from kickctl.learning.lwr import local_fit
from kickctl.learning.params import LWRParams

__all__ = ["Memory", "Experience"]


@dataclass(frozen=True)
class Experience:
    """Bookkeeping that travels with an experience (not used by the regression):
    the trial it came from and, where given, the full ``x0`` and achieved ``xf``
    (the paper's tuple; ``u`` is their projection for the stage)."""

    trial: int
    kind: str
    stage: int
    x0: tuple[float, ...] | None = None
    xf: tuple[float, ...] | None = None


class Memory:
    """Append-only store of ``(u, h)`` experiences.

    Parameters
    ----------
    scale : array_like, shape (d,)
        Range of each input component (physical units); inputs are divided by it.
    h_dim : int
        Length of the output vector.
    """

    def __init__(self, scale, h_dim: int):
        self.scale = np.asarray(scale, dtype=float).reshape(-1)
        if np.any(self.scale <= 0) or not np.all(np.isfinite(self.scale)):
            raise ValueError(f"input scales must be positive and finite (got {self.scale})")
        self.h_dim = int(h_dim)
        self._u: list[np.ndarray] = []
        self._h: list[np.ndarray] = []
        self._meta: list[Experience] = []
        self.duplicates = 0
        self._rows: dict[tuple[bytes, bytes], int] = {}
        self.index = GrowingIndex(self.dim)

    @property
    def dim(self) -> int:
        return self.scale.size

    def __len__(self) -> int:
        return len(self._u)

    def normalise(self, u) -> np.ndarray:
        return np.asarray(u, dtype=float).reshape(-1) / self.scale

    def add(self, u, h, *, trial: int = -1, kind: str = "", stage: int = 0, x0=None, xf=None) -> int:
        """Store one experience; returns its row.

        An exact repeat of a stored experience (same ``u``, same ``h``) is not
        stored again (counted in ``duplicates``); its row is returned.
        """
        u = np.asarray(u, dtype=float).reshape(-1)
        h = np.asarray(h, dtype=float).reshape(-1)
        if u.size != self.dim or h.size != self.h_dim:
            raise ValueError(f"experience has u of length {u.size} and h of length {h.size}; "
                             f"the memory holds u of length {self.dim} and h of length {self.h_dim}")
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(h))):
            raise ValueError("experiences must be finite (infeasible trials are not stored)")
        key = (u.tobytes(), h.tobytes())
        if key in self._rows:
            # An exact repeat (a deterministic world gives the same outcome for the
            # same h) carries no information; stored twice it would give
            # leave-one-out residuals of zero and pull PRESS toward a
            # neighbourhood of copies, freezing the prediction.
            self.duplicates += 1
            return self._rows[key]
        self._rows[key] = len(self._u)
        self._u.append(u)
        self._h.append(h)
        self._meta.append(Experience(trial, kind, stage,
                                     None if x0 is None else tuple(map(float, x0)),
                                     None if xf is None else tuple(map(float, xf))))
        self.index.add(u / self.scale)
        return len(self._u) - 1

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Every stored experience in the order stored: inputs (n, d), physical units, and outputs (n, h_dim)."""
        if not self._u:
            return np.empty((0, self.dim)), np.empty((0, self.h_dim))
        return np.array(self._u), np.array(self._h)

    def input(self, row: int) -> np.ndarray:
        """The input of one stored experience (physical units)."""
        return self._u[row].copy()

    def meta(self, row: int) -> Experience:
        return self._meta[row]

    def nearest(self, u, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` nearest experiences to ``u``: (normalised distances, rows)."""
        return self.index.query(self.normalise(u), k)

    def predict(self, u, params: LWRParams = LWRParams()) -> tuple[np.ndarray, dict]:
        """Locally weighted estimate of ``h`` at input ``u`` (physical units).

        Parameters
        ----------
        u : array_like, shape (d,)
        params : LWRParams, default ``LWRParams()``
            The regression's settings.

        Returns
        -------
        h : ndarray, shape (h_dim,)
        info : dict
            The learner's (``k``, ``press``, ``fallback``, ... see
            :func:`~kickctl.learning.lwr.local_fit`) with ``rows`` (memory
            rows of the neighbourhood used).

        Raises
        ------
        ValueError
            If the memory is empty.
        """
        if len(self) == 0:
            raise ValueError("cannot predict from an empty memory: it needs demonstrations first")
        uq = self.normalise(u)
        m = min(len(self), int(params.max_neighbors))
        if params.neighbors != "press":
            m = min(len(self), max(m, int(params.neighbors)))
        dist, rows = self.index.query(uq, m)
        # the index holds the normalised inputs already; gather only the k rows (no O(n) rebuild per trial)
        y, info = local_fit(self.index.points[rows], np.array([self._h[r] for r in rows]), dist, uq, params)
        info["rows"] = rows[np.asarray(info["indices"], dtype=int)]
        return y, info
