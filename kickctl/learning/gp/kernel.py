"""The kernel of both Gaussian-process models: ``C * RBF + White``, its initial values and its bounds.

``ConstantKernel(1.0) * RBF(length_scale=[0.5] * d) + WhiteKernel(0.01)``: an
anisotropic squared-exponential kernel (one length scale per input component,
bounds :data:`LENGTH_SCALE_BOUNDS`), a signal variance (bounds
:data:`CONSTANT_BOUNDS`) and white observation noise (bounds
:data:`NOISE_BOUNDS`, the lower one a jitter that keeps the Cholesky factor of
a noise-free scene well conditioned); variances are in units of the
standardised outputs, length scales in normalised input units. The models keep
log hyper-parameters (scikit-learn's theta) and the numerics read their values
(:func:`kernel_values`); :attr:`~kickctl.learning.gp.GPForward.kernels` makes
the scikit-learn objects on demand (its import costs seconds a model does not need).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LENGTH_SCALE", "LENGTH_SCALE_BOUNDS", "CONSTANT_BOUNDS", "NOISE_LEVEL", "NOISE_BOUNDS", "JITTER",
           "SOURCE_FLAG", "initial_kernel", "kernel_values", "log_bounds"]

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
#: Added to the kernel's diagonal besides the white noise (scikit-learn's GaussianProcessRegressor ``alpha``).
JITTER = 1e-10
#: The source input of an experience carried from another run (``--init-from``); the run's own have 0.
#: The kernel's length scale over it sets how alike the two worlds are: the correlation between their
#: outcomes at one input is ``exp(-SOURCE_FLAG^2 / (2 l^2))``, 0.98 at the initial length scale, 1 - 5e-7
#: at the upper bound and exp(-50) at the lower, so the likelihood can find either world alike or apart.
SOURCE_FLAG = 0.1


def initial_kernel(d: int):
    """The kernel at its initial values for ``d`` input components (a scikit-learn kernel)."""
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    return (ConstantKernel(1.0, CONSTANT_BOUNDS) * RBF(np.full(d, LENGTH_SCALE), LENGTH_SCALE_BOUNDS)
            + WhiteKernel(NOISE_LEVEL, NOISE_BOUNDS))


def kernel_values(theta, d: int) -> tuple[float, np.ndarray, float]:
    """(signal variance, length scales (d,), noise variance) of the kernel with log hyper-parameters
    ``theta`` (scikit-learn's order: log c, log l_1..d, log noise), None for the initial kernel.

    The values are those of ``initial_kernel(d).clone_with_theta(theta)``, computed as scikit-learn
    computes them (``np.exp`` of each hyper-parameter's part of theta: a length scale alone, d = 1, as a
    scalar), bit for bit (tested), without importing it: the models need scikit-learn only for
    :attr:`~kickctl.learning.gp.GPForward.kernels`."""
    if theta is None:
        return 1.0, np.full(d, LENGTH_SCALE), NOISE_LEVEL
    theta = np.asarray(theta, float)
    length = np.exp(theta[1:d + 1]) if d > 1 else np.exp(theta[1])
    return float(np.exp(theta[0])), np.array(np.broadcast_to(np.asarray(length, float), (d,))), \
        float(np.exp(theta[-1]))


def log_bounds(d: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the log hyper-parameters (log c, log l_1..d, log noise), scikit-learn's theta order."""
    lo = np.log([CONSTANT_BOUNDS[0]] + [LENGTH_SCALE_BOUNDS[0]] * d + [NOISE_BOUNDS[0]])
    hi = np.log([CONSTANT_BOUNDS[1]] + [LENGTH_SCALE_BOUNDS[1]] * d + [NOISE_BOUNDS[1]])
    return lo, hi
