"""The learner settings of a regimen: one model per ``learner.kind`` (:data:`LEARNERS`), and how a mapping picks one.

``lwr`` (:class:`LearnerSpec`), ``gp-inverse`` and ``gp-forward`` (:class:`GPInverseSpec`,
:class:`GPForwardSpec`), ``botorch`` (:class:`BoTorchSpec`) and the peers that drive whole
episodes (:data:`RL_KINDS`: :class:`SB3Spec`, :class:`CMAESSpec`); :data:`LearnerChoice` is the
union a regimen's or a stage's ``learner`` is read into. See :mod:`kickctl.regimen.schema`.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Discriminator, Field, Tag, model_validator

from kickctl.learning.params import (ACQUISITIONS, BoTorchParams, DEGREES, GPParams, GPSolveParams, GP_OUTPUTS, LENGTH_PRIORS,
                                     KERNELS, LWRParams, SELECTIONS)
from kickctl.regimen.schema.base import _Model, _at_most

__all__ = ["LearnerSpec", "GPInverseSpec", "GPForwardSpec", "BoTorchSpec", "SB3_ALGOS", "SB3Spec", "CMAESSpec",
           "RL_KINDS", "LEARNERS", "DEFAULT_LEARNER_KIND", "default_learner", "LearnerChoice"]


#: the learner settings' defaults
_LWR, _GP, _SOLVE, _BO = LWRParams(), GPParams(), GPSolveParams(), BoTorchParams()

#: bounds on settings whose large values would make a run never end (each with its reason)
_MAX_STARTS = _at_most(1000, "each start is a local optimisation of the GP for every goal, so more than "
                             "1000 would take minutes per trial (the default is 8)")
_MAX_RESTARTS = _at_most(50, "each restart repeats the hyper-parameter optimisation, 1-7 times the cost of the "
                             "first, at every refit (the default is 1)")


class _Learner(_Model):
    """A learner's settings: its fields checked alone by pydantic, together by :meth:`check`."""

    @model_validator(mode="after")
    def _consistent(self):
        self.check()
        return self

    def check(self) -> None:
        """Raise ValueError if the settings do not go together (nothing to check by default)."""


class LearnerSpec(_Learner):
    """``kind: lwr``, locally weighted regression (the paper's learner): the fields of
    :class:`~kickctl.learning.params.LWRParams`, with its defaults, checked by it."""

    kind: Literal["lwr"] = "lwr"
    """The learner: ``lwr`` (locally weighted regression, the default), ``gp-inverse`` or ``gp-forward``."""
    kernel: Literal[KERNELS] = _LWR.kernel
    """Weighting kernel of the neighbours by normalised distance to the query."""
    degree: Literal[DEGREES] = _LWR.degree
    """Degree of the local polynomial: 0 weighted mean, 1 affine, 2 full quadratic."""
    neighbors: Union[Literal["press"], Annotated[int, Field(ge=1)]] = _LWR.neighbors
    """Neighbourhood size: a fixed number, or ``press`` to choose it per query by leave-one-out error (PRESS)."""
    min_neighbors: Annotated[int, Field(ge=1)] | None = _LWR.min_neighbors
    """Smallest neighbourhood PRESS may choose (default: enough points for the local polynomial)."""
    max_neighbors: Annotated[int, Field(ge=1)] = _LWR.max_neighbors
    """Largest neighbourhood PRESS may choose."""
    ridge: Annotated[float, Field(ge=0)] = _LWR.ridge
    """Ridge regularisation of the local least-squares fit."""
    selection: Literal[SELECTIONS] = _LWR.selection
    """How PRESS picks the neighbourhood among its candidates: lowest PRESS (``press``) or at the query (``query``)."""

    def check(self) -> None:
        """Raise ValueError if the settings do not go together (e.g. min_neighbors > max_neighbors)."""
        self.params()

    def params(self) -> LWRParams:
        """The settings as the regression takes them."""
        return LWRParams(**self.model_dump(exclude={"kind"}))


class _GPModelOptions(_Model):
    """A Gaussian-process model's options (:mod:`kickctl.learning.gp`, defaults
    :class:`~kickctl.learning.params.GPParams`): the GP learners' and a ``strategy: gpreps`` stage's."""

    n_restarts_optimizer: Annotated[int, Field(ge=0), _MAX_RESTARTS] = _GP.n_restarts_optimizer
    """Random restarts of each hyper-parameter optimisation."""
    refit_start: Annotated[int, Field(ge=1)] = _GP.refit_start
    """Memory size of the first hyper-parameter optimisation."""
    refit_growth: Annotated[float, Field(gt=1)] = _GP.refit_growth
    """Factor the memory must grow by before the next optimisation."""
    outputs: Literal[GP_OUTPUTS] = _GP.outputs
    """One GP per output component (separate) or one kernel for all (shared)."""
    length_prior: Literal[LENGTH_PRIORS] = _GP.length_prior
    """A prior on the kernel's length scales, the hyper-parameters then maximum a posteriori: none (maximum likelihood), gamma (Gamma(3, 6) on each, BoTorch's before 0.12) or lognormal (BoTorch's dimension-scaled LogNormal(sqrt(2) + log(d)/2, sqrt(3)))."""

    def gp_options(self) -> dict:
        """The keyword options of the GP model."""
        return self.model_dump(include={"n_restarts_optimizer", "refit_start", "refit_growth", "outputs",
                                        "length_prior"})


class GPInverseSpec(_Learner, _GPModelOptions):
    """``kind: gp-inverse``: a Gaussian-process inverse model, stage input -> the stage's h
    (:class:`~kickctl.learning.gp.GPInverse`, defaults :class:`~kickctl.learning.params.GPParams`)."""

    kind: Literal["gp-inverse"]
    """``gp-inverse``: a Gaussian-process inverse model."""


class GPForwardSpec(GPInverseSpec):
    """``kind: gp-forward``: a Gaussian-process forward model (x0, h) -> xf, and h for a goal by a
    multi-start solve in the h box (:class:`~kickctl.learning.gp.GPForward`, defaults
    :class:`~kickctl.learning.params.GPParams` and :class:`~kickctl.learning.params.GPSolveParams`)."""

    kind: Literal["gp-forward"] = "gp-forward"
    """``gp-forward``: a Gaussian-process forward model with a multi-start solve for h (the default learner)."""
    starts: Annotated[int, Field(ge=1), _MAX_STARTS] = _SOLVE.starts
    """Starts of the local optimiser for each goal."""
    data_starts: Annotated[int, Field(ge=0)] | None = _SOLVE.data_starts
    """How many starts are stored h (default: half the starts, rounded up)."""
    variance_weight: Annotated[float, Field(ge=0)] = _SOLVE.variance_weight
    """Weight of the posterior variance in the solve's objective (0: trust the mean)."""

    def check(self) -> None:
        """Raise ValueError if ``data_starts`` exceeds ``starts``."""
        if self.data_starts is not None and self.data_starts > self.starts:
            raise ValueError(f"data_starts ({self.data_starts}) must be <= starts ({self.starts})")


_MAX_RAW_SAMPLES = _at_most(4096, "every raw sample is one posterior evaluation of the acquisition for every "
                                   "goal; more than 4096 would take seconds per trial (the default is 128)")
_MAX_BO_RESTARTS = _at_most(64, "each restart is one L-BFGS-B run of the acquisition for every goal; more than 64 "
                                "would take seconds per trial (the default is 4)")
_MAX_MC_SAMPLES = _at_most(4096, "each sample is one draw of the posterior in every acquisition evaluation; more "
                                 "than 4096 would take seconds per trial (the default is 128)")


class BoTorchSpec(_Learner):
    """``kind: botorch``: contextual Bayesian optimisation in BoTorch (the ``bo`` extra). One
    ``SingleTaskGP`` per outcome component over (x0 projection, h), in a ``ModelListGP``, fitted
    with ``fit_gpytorch_mll``; for a goal, h maximises an acquisition on the composite objective
    ``-||f(x0, h) - target||`` with the context held fixed (``optimize_acqf(...,
    fixed_features=...)``): :class:`~kickctl.learning.bo.BoTorchForward`, defaults
    :class:`~kickctl.learning.params.BoTorchParams`."""

    kind: Literal["botorch"]
    """``botorch``: contextual Bayesian optimisation in BoTorch (needs the ``bo`` extra)."""
    acquisition: Literal[ACQUISITIONS] = _BO.acquisition
    """What h maximises on -||f(x0, h) - target||: qLogNoisyExpectedImprovement (``qlognei``, the stored kicks at this context its baseline), qUpperConfidenceBound (``qucb``, with ``beta``) or the posterior expectation of the objective (``posterior-mean``, qSimpleRegret)."""
    beta: Annotated[float, Field(gt=0, le=100)] = _BO.beta
    """qUCB's exploration weight (``acquisition: qucb`` only)."""
    num_restarts: Annotated[int, Field(ge=1), _MAX_BO_RESTARTS] = _BO.num_restarts
    """L-BFGS-B restarts of the acquisition's optimisation for each goal (the best candidates of the screening)."""
    raw_samples: Annotated[int, Field(ge=1), _MAX_RAW_SAMPLES] = _BO.raw_samples
    """Sobol points of the h box screened by the acquisition, with every stored h, for the restarts."""
    mc_samples: Annotated[int, Field(ge=16), _MAX_MC_SAMPLES] = _BO.mc_samples
    """Quasi-Monte-Carlo (Sobol) samples of the posterior in the acquisition."""
    refit_start: Annotated[int, Field(ge=1)] = _BO.refit_start
    """Memory size of the first hyper-parameter fit (below it, every size is fitted)."""
    refit_growth: Annotated[float, Field(gt=1)] = _BO.refit_growth
    """Factor the memory must grow by before the next hyper-parameter fit."""

    def check(self) -> None:
        """Raise ValueError if ``beta`` is set (off its default) for an acquisition other than ``qucb``
        (at its default it says nothing: a resolved regimen lists every field)."""
        if self.beta != _BO.beta and self.acquisition != "qucb":
            raise ValueError(f"beta: is qUCB's exploration weight, for acquisition 'qucb' (this learner's "
                             f"acquisition is {self.acquisition!r})")

    def bo_options(self) -> dict:
        """The keyword options of :class:`~kickctl.learning.bo.BoTorchForward`."""
        return self.model_dump(exclude={"kind"})


#: The SB3 algorithms ``kind: sb3`` runs, and those of them that learn off-policy (from a replay buffer).
SB3_ALGOS = ("sac", "td3", "ppo")
_OFF_POLICY = ("sac", "td3")
#: Each SB3 field that only some algorithms take -> those algorithms.
_SB3_ONLY = {"buffer_size": _OFF_POLICY, "learning_starts": _OFF_POLICY, "train_freq": _OFF_POLICY,
             "gradient_steps": _OFF_POLICY, "tau": _OFF_POLICY, "ent_coef": ("sac",), "action_noise": ("td3",),
             "n_steps": ("ppo",), "n_epochs": ("ppo",), "clip_range": ("ppo",)}
_MAX_STATE_EVERY = _at_most(1_000_000, "the agent's full state is saved every state_every trials")


class _PeerSpec(_Learner):
    """What the reinforcement-learning and evolution-strategy peers share (the ``rl`` extra)."""

    state_every: Annotated[int, Field(ge=1), _MAX_STATE_EVERY] = 1000
    """Trials between two saves of the agent's full state (a resumed episode reloads the last and replays the logged trials after it)."""


class SB3Spec(_PeerSpec):
    """``kind: sb3``: a deep-RL agent of Stable-Baselines3 (the ``rl`` extra) learning online from the
    episode's kicks, one kick a one-step episode (:mod:`kickctl.training.rl`). A field left out (None)
    is the algorithm's default as :data:`kickctl.learning.rl.SB3_DEFAULTS` lists it (the RL Zoo's
    continuous-control defaults, which are SB3's own); a field of another algorithm is an error."""

    kind: Literal["sb3"]
    """``sb3``: an agent of Stable-Baselines3 (needs the ``rl`` extra)."""
    algo: Literal[SB3_ALGOS]
    """The algorithm: ``sac``, ``td3`` or ``ppo``."""
    learning_rate: Annotated[float, Field(gt=0, le=1)] | None = None
    """Adam's step size (constant)."""
    batch_size: Annotated[int, Field(ge=1)] | None = None
    """Minibatch size of each gradient step."""
    net_arch: tuple[Annotated[int, Field(ge=1)], ...] | None = None
    """Hidden layer widths of the actor and the critic (the same for both)."""
    buffer_size: Annotated[int, Field(ge=1)] | None = None
    """Replay buffer capacity in transitions (sac, td3)."""
    learning_starts: Annotated[int, Field(ge=0)] | None = None
    """Kicks with uniformly random actions before the first gradient step (sac, td3)."""
    train_freq: Annotated[int, Field(ge=1)] | None = None
    """Kicks between two training phases (sac, td3)."""
    gradient_steps: Annotated[int, Field(ge=1)] | None = None
    """Gradient steps per training phase (sac, td3)."""
    tau: Annotated[float, Field(gt=0, le=1)] | None = None
    """Polyak coefficient of the target networks (sac, td3)."""
    ent_coef: Union[Literal["auto"], Annotated[float, Field(ge=0)]] | None = None
    """SAC's entropy coefficient: a number, or ``auto`` (learned, SAC's default) (sac)."""
    action_noise: Annotated[float, Field(ge=0)] | None = None
    """Std of TD3's Gaussian exploration noise on the [-1, 1] action (td3; default 0.1, the RL Zoo's)."""
    n_steps: Annotated[int, Field(ge=2)] | None = None
    """Kicks per rollout between two policy updates (ppo)."""
    n_epochs: Annotated[int, Field(ge=1)] | None = None
    """Passes over each rollout (ppo)."""
    clip_range: Annotated[float, Field(gt=0)] | None = None
    """PPO's clipping parameter (ppo)."""

    def check(self) -> None:
        """Raise ValueError for a field of another algorithm."""
        for name, algos in _SB3_ONLY.items():
            if getattr(self, name) is not None and self.algo not in algos:
                raise ValueError(f"{name}: is an option of {' and '.join(algos)}, not of algo {self.algo!r}")


class CMAESSpec(_PeerSpec):
    """``kind: cmaes``: CMA-ES (the ``cma`` package, the ``rl`` extra) searching the weights of a
    contextual policy ``action = clip(W phi(s), -1, 1)``, C-CMA-ES style: each candidate W is scored
    by the mean error of ``kicks_per_candidate`` kicks at fresh contexts
    (:class:`kickctl.learning.rl.ContextualCMAES`)."""

    kind: Literal["cmaes"]
    """``cmaes``: CMA-ES over a contextual policy's weights (needs the ``rl`` extra)."""
    features: Literal["affine", "quadratic"] = "affine"
    """phi(s) of the normalised context s: ``affine`` (1, s) or ``quadratic`` (1, s, s_i s_j)."""
    sigma0: Annotated[float, Field(gt=0, le=2)] = 0.3
    """Initial step size, in units of the [-1, 1] action per unit feature."""
    popsize: Annotated[int, Field(ge=2, le=10_000)] | None = None
    """Candidates per generation (default: CMA-ES's, 4 + 3 ln n for n weights)."""
    kicks_per_candidate: Annotated[int, Field(ge=1, le=10_000)] = 8
    """Kicks at fresh contexts whose mean error is a candidate's fitness."""


#: The learner kinds that are agents of other libraries driving whole episodes (:mod:`kickctl.training.rl`).
RL_KINDS = ("sb3", "cmaes")

#: Learner kinds: the value of ``learner.kind`` -> its settings.
LEARNERS: dict[str, type[_Learner]] = {"lwr": LearnerSpec, "gp-inverse": GPInverseSpec, "gp-forward": GPForwardSpec,
                                       "botorch": BoTorchSpec, "sb3": SB3Spec, "cmaes": CMAESSpec}


#: The learner kind of a regimen that names none, and of a learner mapping without ``kind``: the
#: Gaussian-process forward model, the learner docs/peers.md picks for both tasks (issue 19; it was
#: ``lwr`` before). Every regimen that is the paper's or relies on LWR says ``kind: lwr``.
DEFAULT_LEARNER_KIND = "gp-forward"


def default_learner() -> "_Learner":
    """The settings of :data:`DEFAULT_LEARNER_KIND` with their defaults."""
    return LEARNERS[DEFAULT_LEARNER_KIND](kind=DEFAULT_LEARNER_KIND)


def _learner_tag(value) -> str | None:
    """The union member a learner mapping names (its class name; ``kind`` absent: :data:`DEFAULT_LEARNER_KIND`)."""
    kind = value.get("kind", DEFAULT_LEARNER_KIND) if isinstance(value, dict) \
        else getattr(value, "kind", DEFAULT_LEARNER_KIND)
    cls = LEARNERS.get(kind) if isinstance(kind, str) else None
    return cls.__name__ if cls is not None else None


#: A learner's settings, chosen by ``kind`` (default :data:`DEFAULT_LEARNER_KIND`, ``gp-forward``).
LearnerChoice = Annotated[
    Union[tuple(Annotated[cls, Tag(cls.__name__)] for cls in LEARNERS.values())],
    Discriminator(_learner_tag, custom_error_type="learner_kind", custom_error_message="unknown learner kind"),
]
