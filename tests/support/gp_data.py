"""A toy data set for the GP forward model's tests (a plain helper): n experiences (x0 2-D, h 4-D) -> xf 2-D,
smooth and nonlinear, the two outputs depending on different inputs."""

from __future__ import annotations

import numpy as np


def gp_data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X0 (n, 2), H (n, 4), XF (n, 2)), the inputs uniform in the unit cube."""
    rng = np.random.default_rng(seed)
    X0, H = rng.random((n, 2)), rng.random((n, 4))
    XF = np.column_stack([np.sin(3 * H[:, 0]) + X0[:, 0] + H[:, 1] ** 2,
                          np.cos(2 * H[:, 2]) * (1 + X0[:, 1]) + 0.3 * H[:, 3]])
    return X0, H, XF
