"""The learners' settings and their defaults, each a frozen dataclass.

:class:`LWRParams` is the one definition of locally weighted regression's
settings and of their defaults (see :mod:`kickctl.learning.lwr`), checked when
it is made. :class:`GPParams`, :class:`GPSolveParams` and :class:`CREPSParams`
hold the defaults of the peer learners (:mod:`kickctl.learning.gp`,
:mod:`kickctl.learning.creps`), which check their values themselves; the
regimen schema takes its defaults from all four. This module imports nothing
heavy, so that the regimen schema can build on it without loading the numerics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

__all__ = ["KERNELS", "DEGREES", "SELECTIONS", "GP_OUTPUTS", "VALUE_FEATURES", "REACH_RULES", "LENGTH_PRIORS", "ACQUISITIONS", "LWRParams", "GPParams",
           "GPSolveParams", "CREPSParams", "BoTorchParams", "GPREPSParams"]

#: Kernels of locally weighted regression (:func:`kickctl.learning.lwr.kernel_weights`).
KERNELS = ("tricube", "gaussian", "uniform")
#: Degrees of the local polynomial: weighted mean, affine, full quadratic.
DEGREES = (0, 1, 2)
#: How PRESS chooses the neighbourhood among its candidates (:class:`LWRParams`).
SELECTIONS = ("press", "query")
#: How the Gaussian-process learners treat several outputs (:mod:`kickctl.learning.gp`).
GP_OUTPUTS = ("separate", "shared")
#: Value-baseline features of contextual REPS (:mod:`kickctl.learning.creps`).
VALUE_FEATURES = ("linear", "quadratic")
#: The priors a GP model may put on its length scales (kickctl.learning.gp.likelihood.length_prior).
LENGTH_PRIORS = ("none", "gamma", "lognormal")
#: A goal-loop stage's ``reach`` settings: which rules find a goal out of reach (kickctl.training.reach).
REACH_RULES = ("feasibility", "limits")
#: Acquisitions of the BoTorch learner (:mod:`kickctl.learning.bo`).
ACQUISITIONS = ("qlognei", "qucb", "posterior-mean")


def _check_count(name, value, allow_none=True):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, Integral) or value < 1:
        raise ValueError(f"{name} must be a whole number >= 1 (got {value!r})")
    return int(value)


def _check_options(kernel, degree, neighbors, min_neighbors, max_neighbors, ridge, selection):
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {KERNELS} (got {kernel!r})")
    if isinstance(degree, bool) or degree not in DEGREES:
        raise ValueError(f"degree must be 0, 1 or 2 (got {degree!r})")
    if neighbors != "press":
        if isinstance(neighbors, str):
            raise ValueError(f"neighbors must be 'press' or a whole number >= 1 (got {neighbors!r})")
        _check_count("neighbors", neighbors, allow_none=False)
    mn = _check_count("min_neighbors", min_neighbors)
    mx = _check_count("max_neighbors", max_neighbors, allow_none=False)
    if mn is not None and mn > mx:
        raise ValueError(f"min_neighbors ({mn}) must be <= max_neighbors ({mx})")
    if not (isinstance(ridge, Real) and math.isfinite(ridge) and ridge >= 0):
        raise ValueError(f"ridge must be a finite number >= 0 (got {ridge!r})")
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {SELECTIONS} (got {selection!r})")


@dataclass(frozen=True)
class LWRParams:
    """Settings of a locally weighted regression: the one definition and the one set of defaults.

    :func:`~kickctl.learning.lwr.local_fit` and the associative memory take
    one; the defaults of :class:`~kickctl.learning.estimator.LocallyWeightedRegression`
    and of a regimen's ``learner`` are this class's.

    Parameters
    ----------
    kernel : {"tricube", "gaussian", "uniform"}, default "tricube"
        Weight of a neighbour as a function of its distance (see :mod:`kickctl.learning.lwr`).
    degree : {0, 1, 2}, default 1
        Local polynomial: weighted mean, affine, full quadratic.
    neighbors : "press" or int, default "press"
        ``"press"`` chooses k in ``min_neighbors..max_neighbors`` by the
        leave-one-out criterion; an int fixes k.
    min_neighbors : int, optional
        Smallest k tried. Default: the number of polynomial terms plus one (at least 2), the
        smallest k with a defined leave-one-out residual, for the degree of
        each step (the fallbacks' lower degrees need fewer points).
    max_neighbors : int, default 40
        Largest k tried (at most the number of candidates).
    ridge : float, default 1e-8
        Absolute ridge penalty on the non-constant terms.
    selection : {"press", "query"}, default "press"
        What ``"press"`` minimises over k: the PRESS criterion, or (``"query"``)
        PRESS times ``1 + h_q``, the query's leverage in the fit: the expected
        error at the query rather than at the neighbourhood's points (see
        :mod:`kickctl.learning.lwr`). With noisy outcomes it keeps the small
        neighbourhoods PRESS picks by chance from extrapolating to the query.

    Raises
    ------
    ValueError
        If a setting is invalid, or ``min_neighbors > max_neighbors``.
    """

    kernel: str = "tricube"
    degree: int = 1
    neighbors: str | int = "press"
    min_neighbors: int | None = None
    max_neighbors: int = 40
    ridge: float = 1e-8
    selection: str = "press"

    def __post_init__(self):
        _check_options(self.kernel, self.degree, self.neighbors, self.min_neighbors, self.max_neighbors,
                       self.ridge, self.selection)


@dataclass(frozen=True)
class GPParams:
    """Defaults of a Gaussian-process model (:class:`~kickctl.learning.gp.GPInverse`,
    :class:`~kickctl.learning.gp.GPForward`); the models check the values they are given.

    Parameters
    ----------
    n_restarts_optimizer : int, default 1
        Random restarts of each hyper-parameter optimisation.
    refit_start, refit_growth : int, float, default 8, 1.25
        The refit schedule (:func:`~kickctl.learning.gp.refit_sizes`).
    outputs : {"separate", "shared"}, default "separate"
        One GP per output component, or one GP with a shared kernel.
    length_prior : {"none", "gamma", "lognormal"}, default "none"
        A prior on the length scales, the refits then maximum a posteriori
        (:func:`~kickctl.learning.gp.likelihood.length_prior`); "none": maximum likelihood.
    """

    n_restarts_optimizer: int = 1
    refit_start: int = 8
    refit_growth: float = 1.25
    outputs: str = "separate"
    length_prior: str = "none"


@dataclass(frozen=True)
class GPSolveParams:
    """Defaults of the forward model's box solve (:meth:`~kickctl.learning.gp.GPForward.solve`).

    Parameters
    ----------
    starts : int, default 4
        Starts of the local optimiser.
    data_starts : int, optional
        How many of them are stored h (default: half, rounded up).
    variance_weight : float, default 1.0
        Weight of the posterior variance in the objective (1: the posterior expectation of the
        squared miss; 0: trust the mean).

    The defaults are the best of the tuning runs on root seed 1000 (docs/peers-tuning.md), the
    options of the default regimens since issue 19 (they were 8 and 0.0 before).
    """

    starts: int = 4
    data_starts: int | None = None
    variance_weight: float = 1.0


@dataclass(frozen=True)
class CREPSParams:
    """Defaults of contextual REPS (:class:`~kickctl.learning.creps.ContextualREPS`) and of a
    ``strategy: creps`` stage.

    Parameters
    ----------
    epsilon : float, default 0.5
        The KL bound of each update.
    value_features : {"quadratic", "linear"}, default "quadratic"
        Features of the value baseline.
    ridge : float, default 1e-6
        Ridge penalty on the policy's gain in the weighted regression.
    min_std : float, default 1e-3
        Floor of the policy's standard deviation, as a fraction of the initial one.
    batch : int, default 100
        Rollouts per update (a stage's option).
    batches : int, default 20
        Updates a stage runs before it is done (a stage's option).
    std : float, default 0.1
        Initial exploration standard deviation of each h component, as a fraction of its
        range (a stage's option).
    """

    epsilon: float = 0.5
    value_features: str = "quadratic"
    ridge: float = 1e-6
    min_std: float = 1e-3
    batch: int = 100
    batches: int = 20
    std: float = 0.1


@dataclass(frozen=True)
class BoTorchParams:
    """Defaults of the contextual Bayesian-optimisation learner (``learner: {kind: botorch}``,
    :class:`~kickctl.learning.bo.BoTorchForward`); the schema bounds them.

    Parameters
    ----------
    acquisition : {"qlognei", "qucb", "posterior-mean"}, default "qucb"
        What h maximises for a goal, on the composite objective ``-||f(x0, h) - target||``:
        BoTorch's ``qLogNoisyExpectedImprovement`` (the stored kicks at this context its
        baseline), ``qUpperConfidenceBound`` (``beta``) or ``qSimpleRegret`` (the posterior
        expectation of the objective).
    beta : float, default 0.2
        qUCB's exploration weight (``qucb`` only).
    num_restarts : int, default 4
        L-BFGS-B restarts of the acquisition's optimisation.
    raw_samples : int, default 128
        Sobol candidates screened (with every stored h) for the restarts.
    mc_samples : int, default 128
        Quasi-Monte-Carlo samples of the posterior in the acquisition.
    refit_start, refit_growth : int, float, default 8, 1.25
        The hyper-parameter refit schedule (:func:`~kickctl.learning.gp.refit_sizes`).

    The acquisition is the one tuned on root seed 2100 (docs/peers-tuning.md: on the analytic rolling
    task qucb and posterior-mean scored alike and qlognei worse); the other settings are BoTorch's
    tutorials' scale cut for a trial's compute.
    """

    acquisition: str = "qucb"
    beta: float = 0.2
    num_restarts: int = 4
    raw_samples: int = 128
    mc_samples: int = 128
    refit_start: int = 8
    refit_growth: float = 1.25


@dataclass(frozen=True)
class GPREPSParams:
    """Defaults of a ``strategy: gpreps`` stage: contextual REPS on artificial rollouts of a learned GP
    forward model (:class:`~kickctl.learning.learners.GPREPSLearner`; Kupcsik et al. 2017).

    Parameters
    ----------
    epsilon : float, default 1.0
        The KL bound of each policy update.
    rollouts : int, default 100
        Real rollouts the stage runs (after its demonstrations).
    samples : int, default 500
        Artificial samples (context, h, predicted outcome) per policy update.
    updates : int, default 2
        Policy updates after each model refit, each on fresh artificial samples.
    refit_every : int, default 1
        Real rollouts between two model refits (each followed by ``updates`` policy updates).
    std, value_features, min_std
        As :class:`CREPSParams`'s (initial exploration std as a fraction of each h
        component's range, the value baseline's features, the std floor).

    The forward model's hyper-parameter schedule is :class:`GPParams`'s.
    """

    epsilon: float = 1.0
    rollouts: int = 100
    samples: int = 500
    updates: int = 2
    refit_every: int = 1
    std: float = 0.1
    value_features: str = "quadratic"
    min_std: float = 1e-3
