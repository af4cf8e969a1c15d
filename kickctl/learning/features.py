"""Polynomial features of a local fit: how many terms, and the design matrix.

Shared by the LWR fit (:mod:`kickctl.learning.lwr`), the C-REPS value baseline
(:mod:`kickctl.learning.creps`) and the regimen checks (a C-REPS batch must be
larger than its baseline's term count), which must not load the regression's
numerics (scipy's k-d tree) to count terms. Imports only numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["n_terms", "design_matrix"]


def n_terms(d: int, degree: int) -> int:
    """Number of terms of a full polynomial of ``degree`` (0, 1 or 2) in ``d`` variables."""
    if degree == 0:
        return 1
    if degree == 1:
        return 1 + d
    if degree == 2:
        return 1 + d + d * (d + 1) // 2
    raise ValueError(f"degree must be 0, 1 or 2 (got {degree!r})")


def design_matrix(X: np.ndarray, centre: np.ndarray, degree: int) -> np.ndarray:
    """Polynomial terms of ``X - centre``: shape (m, n_terms(d, degree)), first column ones."""
    dx = X - centre
    m, d = dx.shape
    cols = [np.ones((m, 1))]
    if degree >= 1:
        cols.append(dx)
    if degree >= 2:
        j, l = np.triu_indices(d)
        cols.append(dx[:, j] * dx[:, l])
    return np.concatenate(cols, axis=1) if len(cols) > 1 else cols[0]
