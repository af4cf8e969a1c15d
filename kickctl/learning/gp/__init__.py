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

The package is split as the model is built:

* :mod:`~kickctl.learning.gp.kernel` -- the kernel ``C * RBF + White``, its
  initial values and bounds;
* :mod:`~kickctl.learning.gp.schedule` -- the refit schedule, the data sizes at
  which the hyper-parameters are optimised;
* :mod:`~kickctl.learning.gp.likelihood` -- the log marginal likelihood, its
  optimiser and the cache of optima;
* :mod:`~kickctl.learning.gp.posterior` -- the Cholesky factor grown one row per
  trial and the closed-form posterior (kickctl's own: scikit-learn serves only
  the kernel objects and, in the tests, the reference);
* :mod:`~kickctl.learning.gp.optim` -- the projected Newton method both share;
* :mod:`~kickctl.learning.gp.compiled`, :mod:`~kickctl.learning.gp.compiled_likelihood`
  -- the solve and the likelihood's loops, compiled by numba (the numpy versions
  stay as the references);
* :mod:`~kickctl.learning.gp.inverse`, :mod:`~kickctl.learning.gp.forward` and
  :mod:`~kickctl.learning.gp.screen` -- the two models and the forward model's
  data starts, over the scheduled core (``_scheduled``).

What is normalised
------------------
The caller normalises the *inputs*: every component divided by its declared
range (as the associative memory does), so that length scales are comparable
across components and the kernel bounds are meaningful. Outputs stay in
their physical units; each output is standardised internally
(``normalize_y=True``: mean taken off, divided by its standard deviation over
the data) and every prediction is returned in output units.

By default each output component has its own GP (``outputs="separate"``), so
each finds its own relevant inputs and length scales; ``outputs="shared"`` fits
one GP with one kernel for all outputs (one Cholesky factor, the likelihood
summed over outputs). Separate GPs had the lower test error at the same data
size on a toy whose outputs depend on different inputs, for more optimisation
time (``benchmarks/bench_learners.py --outputs``; docs/architecture.md,
*Measurements behind the GP models*), so they are the default.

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

from kickctl.learning.gp.forward import GPForward
from kickctl.learning.gp.inverse import GPInverse
from kickctl.learning.gp.kernel import CONSTANT_BOUNDS, LENGTH_SCALE_BOUNDS, NOISE_BOUNDS, SOURCE_FLAG
from kickctl.learning.gp.schedule import carried_refit_sizes, last_refit_size, refit_sizes

__all__ = ["GPInverse", "GPForward", "refit_sizes", "last_refit_size", "carried_refit_sizes", "SOURCE_FLAG",
           "LENGTH_SCALE_BOUNDS", "CONSTANT_BOUNDS", "NOISE_BOUNDS"]
