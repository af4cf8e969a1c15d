"""The regimen schema: a training programme as pydantic models.

A regimen file is YAML; :func:`kickctl.regimen.load.load_regimen` reads it
with ``extends:`` and ``--set`` overrides and reports errors as
``file:line:col field.path: message``. The models here are the single source of
truth for what a regimen may say; the learning layer reads them directly (this
module imports no YAML).

Condition values
----------------
Every stage says, in ``conditions``, how each condition component (the task's
x0 components and xf components, see :mod:`kickctl.tasks`) is set for a trial:

* a number: held fixed at that value;
* ``[low, high]``: drawn uniformly from that interval for every goal;
* ``range``: drawn uniformly from the task's declared range;
* ``demonstrated`` (xf components only): held fixed at the mean outcome of the
  first stage's feasible demonstrations, e.g. "kick along the outbound velocity
  the demonstrations share" (the paper's stages 1 and 2), whatever the backend.

Components the stage *sees* (its ``x0`` and ``xf`` projections) define the
stage's goal points; the others are the unseen components the stage must learn
to average over. A component a stage does not mention inherits the previous
stage's setting; the first stage must set every x0 component it uses.
An xf component nobody sets and no stage sees is free (not targeted).

Learners and strategies
-----------------------
``learner`` picks a stage's learner by its ``kind`` (:data:`LEARNERS`): ``lwr``
(locally weighted regression, the paper's), ``gp-inverse`` or ``gp-forward``
(Gaussian-process models; ``gp-forward`` is the default, :data:`DEFAULT_LEARNER_KIND`) or ``botorch``
(contextual Bayesian optimisation in BoTorch, the ``bo`` extra); each kind has its own options and a field of another
kind is an error. A stage's own ``learner`` overrides the regimen's: fields
given replace the regimen's when it names the same kind (or none), and the
whole learner when it names another. ``strategy: creps`` makes a stage a
model-free policy search (contextual REPS) instead of goal-by-goal learning,
with its options under ``creps``; the fields of the goal loops are then errors.
"""

from __future__ import annotations

from typing import Annotated, Literal, Mapping, Union

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, Tag, field_validator, model_validator
from pydantic_core import PydanticCustomError

from kickctl.backends import BACKENDS
from kickctl.learning.params import (ACQUISITIONS, DEGREES, GP_OUTPUTS, KERNELS, SELECTIONS, VALUE_FEATURES,
                                     BoTorchParams, CREPSParams, GPParams, GPREPSParams, GPSolveParams, LWRParams)
from kickctl.tasks import TASKS

__all__ = [
    "LearnerSpec", "GPInverseSpec", "GPForwardSpec", "BoTorchSpec", "LearnerChoice", "LEARNERS", "CREPSSpec",
    "GPREPSSpec", "POLICY_SEARCHES", "PerturbDemos", "ExplicitDemo", "BackendDemos", "DemonstrationSpec", "StageSpec", "EvaluationSpec", "Regimen",
    "ConditionValue", "GoalSpec", "SB3Spec", "CMAESSpec", "RL_KINDS", "SB3_ALGOS",
]


class _Model(BaseModel):
    # a field's docstring is its description, in the JSON Schema editors read (kickctl schema)
    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


def _registered(registry: Mapping[str, object], first: str | None = None) -> BeforeValidator:
    """A field validator admitting exactly the names of ``registry`` (read when a regimen is validated).

    A bad value fails as a ``Literal`` of those names would, ``first`` (if
    given) listed before the others: "expected 'rolling' or 'stand'".
    """

    def check(value):
        if isinstance(value, str) and value in registry:
            return value
        names = [repr(n) for n in ([first] if first else []) + [n for n in registry if n != first]]
        expected = names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"
        raise PydanticCustomError("literal_error", "Input should be {expected}", {"expected": expected})

    return BeforeValidator(check)


#: the backend a regimen runs on unless it says otherwise
_DEFAULT_BACKEND = "pybullet"

ConditionValue = Union[float, tuple[float, float], Literal["range", "demonstrated"]]


#: the learner settings' defaults
_LWR, _GP, _SOLVE, _CREPS, _BO = LWRParams(), GPParams(), GPSolveParams(), CREPSParams(), BoTorchParams()
_GPREPS = GPREPSParams()


def _at_most(limit: int, why: str):
    """A validator bounding a setting whose larger values make a run impractical, saying why."""
    def check(v):
        if v is not None and v > limit:
            raise ValueError(f"must be <= {limit} (got {v}): {why}")
        return v

    return AfterValidator(check)


#: bounds on settings whose large values would make a run never end (each with its reason)
_MAX_STARTS = _at_most(1000, "each start is a local optimisation of the GP for every goal, so more than "
                             "1000 would take minutes per trial (the default is 8)")
_MAX_RESTARTS = _at_most(50, "each restart repeats the hyper-parameter optimisation, 1-7 times the cost of the "
                             "first, at every refit (the default is 1)")
_MAX_CONDITIONS = _at_most(100_000, "each condition is a kick of every episode's model; more than 100000 would take "
                                    "hours per evaluation")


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

    def gp_options(self) -> dict:
        """The keyword options of the GP model."""
        return self.model_dump(include={"n_restarts_optimizer", "refit_start", "refit_growth", "outputs"})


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


class CREPSSpec(_Model):
    """Options of a ``strategy: creps`` stage: contextual REPS with a linear-Gaussian policy over the
    stage's input (:class:`~kickctl.learning.creps.ContextualREPS`, defaults
    :class:`~kickctl.learning.params.CREPSParams`).

    The stage runs its demonstrations, then ``batches`` batches of ``batch``
    rollouts, each at a fresh goal drawn from the stage's conditions with h drawn
    from the policy, and updates the policy after each batch; then it is done
    (there is no prowess test, and no ``stage_budget``: its length is its
    batches). The episode's budget stops it earlier (not converged).
    """

    epsilon: Annotated[float, Field(gt=0)] = _CREPS.epsilon
    """The KL bound of each update."""
    batch: Annotated[int, Field(ge=2)] = _CREPS.batch
    """Rollouts per update (more than the value baseline has features)."""
    batches: Annotated[int, Field(ge=1)] = _CREPS.batches
    """Updates the stage runs."""
    std: Annotated[float, Field(gt=0)] = _CREPS.std
    """Initial exploration std of each h component, as a fraction of its range."""
    value_features: Literal[VALUE_FEATURES] = _CREPS.value_features
    """Features of the value baseline over the normalised stage input."""
    min_std: Annotated[float, Field(gt=0)] = _CREPS.min_std
    """Floor of the policy's std, as a fraction of the initial std."""


_MAX_SAMPLES = _at_most(100_000, "each artificial sample is one prediction of the forward model at every policy "
                                 "update; more than 100000 would take seconds per update (the default is 500)")
_MAX_UPDATES = _at_most(100, "each update draws fresh artificial samples from the model after every refit; more "
                             "than 100 would take minutes per trial (the default is 2)")


class GPREPSSpec(_GPModelOptions):
    """Options of a ``strategy: gpreps`` stage: contextual REPS on artificial rollouts drawn from a
    learned Gaussian-process forward model (GPREPS: Kupcsik et al., Artificial Intelligence 2017;
    :class:`~kickctl.learning.learners.GPREPSLearner`, defaults
    :class:`~kickctl.learning.params.GPREPSParams`).

    The stage runs its demonstrations, then ``rollouts`` real rollouts, each at a fresh goal drawn
    from the stage's conditions with h drawn from the policy. Every ``refit_every`` real rollouts
    the forward model (x0, h) -> xf (:class:`~kickctl.learning.gp.GPForward`, on every feasible
    trial of the stage) is refitted, and the policy updated ``updates`` times, each from
    ``samples`` artificial rollouts: contexts drawn from the stage's conditions, h from the policy,
    the outcome drawn from the model's posterior, reward ``-error^2``. Then it is done (no prowess
    test, no ``stage_budget``); the episode's budget stops it earlier (not converged).
    """

    epsilon: Annotated[float, Field(gt=0)] = _GPREPS.epsilon
    """The KL bound of each policy update (on the artificial samples)."""
    rollouts: Annotated[int, Field(ge=1)] = _GPREPS.rollouts
    """Real rollouts the stage runs after its demonstrations."""
    samples: Annotated[int, Field(ge=2), _MAX_SAMPLES] = _GPREPS.samples
    """Artificial rollouts (drawn from the model) per policy update (more than the value baseline has features)."""
    updates: Annotated[int, Field(ge=1), _MAX_UPDATES] = _GPREPS.updates
    """Policy updates after each model refit, each on fresh artificial rollouts."""
    refit_every: Annotated[int, Field(ge=1)] = _GPREPS.refit_every
    """Real rollouts between two refits of the forward model (each followed by the policy updates)."""
    std: Annotated[float, Field(gt=0)] = _GPREPS.std
    """Initial exploration std of each h component, as a fraction of its range."""
    value_features: Literal[VALUE_FEATURES] = _GPREPS.value_features
    """Features of the value baseline over the normalised stage input."""
    min_std: Annotated[float, Field(gt=0)] = _GPREPS.min_std
    """Floor of the policy's std, as a fraction of the initial std."""


class ExplicitDemo(_Model):
    """One demonstration: full initial conditions and absolute trajectory parameters."""

    x0: tuple[float, ...] = ()
    """Full initial conditions of the demonstration (empty for a task without x0, such as the stand)."""
    h: tuple[float, ...]
    """Absolute trajectory parameters, in the backend's h order."""


class PerturbDemos(_Model):
    """``count`` seeded perturbations around a nominal kick.

    For the first stage the nominal is the backend's nominal ``h``; for later
    stages it is the zero correction on top of the earlier stages. ``scale`` is
    either one number (std as a fraction of each h component's range) or a
    mapping from h component name to an absolute std (unlisted ones unperturbed).
    Conditions are drawn from the stage's ``conditions``.
    """

    perturb: Annotated[int, Field(ge=1, le=1000)]
    """How many perturbed demonstrations."""
    scale: Union[Annotated[float, Field(gt=0)], dict[str, Annotated[float, Field(ge=0)]]] = 0.05
    """Std of the perturbation: a fraction of each h component's range, or ``{h component: absolute std}``."""


class BackendDemos(_Model):
    """Use the backend's own working kicks (``Backend.demonstrations()``)."""

    source: Literal["backend"]
    """``backend``: the backend's own working kicks."""
    count: Annotated[int, Field(ge=1)] | None = None
    """How many of them (default: all)."""


DemonstrationSpec = Union[list[ExplicitDemo], PerturbDemos, BackendDemos]


class ProwessStop(_Model):
    """``stop: {kind: prowess}`` (the default, the paper's rule): the stage is learned after ``prowess``
    fresh goals in a row succeed at their first attempt."""

    kind: Literal["prowess"] = "prowess"
    """``prowess``: consecutive first-attempt successes (the stage's ``prowess`` field says how many)."""


class StopCalibration(_Model):
    """``stop: {kind: predicted-error, calibrate: {kicks, level}}``: the model's predictive spread checked
    against its own last ``kicks`` kicks and widened where it was too narrow, before its predicted
    success rate is compared with ``confidence`` (:mod:`kickctl.learning.calibration`).

    Before each of the stage's kicks after its demonstrations is stored, the
    model predicts its outcome; the kick's score is its standardised miss. The
    predictive standard deviations are multiplied by ``max(1, q / chi_p^-1(level))``,
    ``q`` the split-conformal ``level``-quantile of the last ``kicks`` scores.
    With fewer scored kicks the stage is not learned yet. It costs no kick.
    """

    kicks: Annotated[int, Field(ge=2, le=1000)] = 8
    """The recent kicks (after the demonstrations) whose misses calibrate the model; the rule waits for as many."""
    level: Annotated[float, Field(gt=0, lt=1)] = 0.5
    """The level of the scores' conformal quantile that sets the widening."""


class PredictedErrorStop(_Model):
    """``stop: {kind: predicted-error, ...}``: the stage is learned when the model says so, with no kicks.

    Before each fresh goal (every ``every`` goals, once ``min_goals`` were
    attempted), the stage's forward model predicts, at ``probes`` fixed probe
    conditions drawn from the stage's conditions (the same probes in every
    episode: a generator of their own, not the episode's), the probability
    that the kick it would send lands within ``at``: its predictive
    distribution of the outcome, the latent uncertainty plus the fitted
    observation noise. The stage is learned when the mean of those
    probabilities, the model's predicted success rate over the stage's
    conditions, is at least ``confidence``. It needs a learner that predicts
    outcomes, ``kind: gp-forward``.
    """

    kind: Literal["predicted-error"] = "predicted-error"
    """``predicted-error``: the model's own predicted outcome error over probe conditions."""
    confidence: Annotated[float, Field(gt=0, lt=1)] = 0.95
    """The predicted success rate (probability of an error below ``at``, averaged over the probes) that ends the stage."""
    at: Union[Literal["tolerance"], Annotated[float, Field(gt=0)]] = "tolerance"
    """The error bound, in the stage's xf units: ``tolerance`` (the stage's) or a number."""
    probes: Annotated[int, Field(ge=8, le=1024)] = 64
    """Probe conditions, drawn once from the stage's conditions."""
    every: Annotated[int, Field(ge=1)] = 1
    """Fresh goals between checks (a check solves for every probe: one batched solve)."""
    min_goals: Annotated[int, Field(ge=0)] = 1
    """Fresh goals the stage attempts before the first check."""
    calibrate: StopCalibration | None = None
    """Widen the model's predictive spread by its misses on its own recent kicks before the check (:class:`StopCalibration`); none (the default): the model as it is."""


def _stop_tag(value) -> str | None:
    kind = value.get("kind", "prowess") if isinstance(value, dict) else getattr(value, "kind", "prowess")
    return {"prowess": "ProwessStop", "predicted-error": "PredictedErrorStop"}.get(kind) if isinstance(kind, str) \
        else None


#: A stage's stopping rule, chosen by ``kind`` (default ``prowess``).
StopChoice = Annotated[
    Union[Annotated[ProwessStop, Tag("ProwessStop")], Annotated[PredictedErrorStop, Tag("PredictedErrorStop")]],
    Discriminator(_stop_tag, custom_error_type="stop_kind",
                  custom_error_message="unknown stop kind (prowess or predicted-error)"),
]


class StageSpec(_Model):
    """One stage of the additive stack of learners."""

    name: Annotated[str, Field(min_length=1)]
    """The stage's name (in logs, summaries and figures)."""
    x0: tuple[str, ...] = ()
    """The x0 components the stage sees (part of its input)."""
    xf: tuple[str, ...] = Field(min_length=1)
    """The xf components the stage sees and is judged on (its goal point and error metric)."""
    h: tuple[str, ...] = ()
    """The trajectory parameters this stage corrects (names of the backend's h components); empty: all. Its correction of the others is zero."""
    conditions: dict[str, ConditionValue] = Field(default_factory=dict)
    """How each condition component is set per trial: a number (fixed), [low, high] (drawn uniformly), ``range`` (the task's declared range) or ``demonstrated`` (xf only: the demonstrations' mean outcome); unmentioned components inherit the previous stage's setting."""
    tolerance: Annotated[float, Field(gt=0)]
    """Outcome tolerance, in the physical units of the stage's xf components (the paper's epsilon for zero-beat, delta for the stochastic loop)."""
    delta: Annotated[float, Field(gt=0)] | None = None
    """How near (normalised condition units) a practice target must be to the goal, or the walk to the goal, to count (the paper's epsilon in the stochastic and directed-random loops). Default: 3 * max(eta, mu), at least 0.1."""
    prowess: Annotated[int, Field(ge=1)] = 1
    """Consecutive fresh goals that must succeed at the first attempt before the stage is learned."""
    stop: StopChoice = ProwessStop()
    """When the stage is learned: ``{kind: prowess}`` (the paper's rule, ``prowess`` first-attempt successes in a row) or ``{kind: predicted-error, confidence, at, probes, every, min_goals, calibrate}`` (the model's predicted success rate over probe conditions; a gp-forward learner)."""
    repeats: Annotated[int, Field(ge=1)] = 1
    """Successful practice trials a stochastic or directed-random loop needs at a goal (the paper's n)."""
    eta: Annotated[float, Field(ge=0)] = 0.02
    """Std of practice x0 draws around the goal, as a fraction of each component's range."""
    mu: Annotated[float, Field(ge=0)] = 0.02
    """Std of practice xf draws around the goal, as a fraction of each component's range."""
    strategy: Literal["zero-beat", "stochastic", "directed-random", "creps", "gpreps"] = "directed-random"
    """How the stage learns: goal by goal with one of the paper's loops, or by contextual policy search: model-free (creps) or on a learned GP forward model's artificial rollouts (gpreps)."""
    goal_sampling: Literal["uniform", "spread", "informative"] = "uniform"
    """How fresh goals are drawn: uniformly from the conditions (the paper), or 'spread': of 8 uniform candidates, the one farthest (normalised) from every stored experience, so that prowess is shown where the memory is thinnest, or 'informative': of 8 uniform candidates, the one where the stage's learner predicts the largest error of its own estimate (kickctl.learning.design; a forward model (gp-forward): the largest uncertainty of the outcome of the kick it would send, among the candidates it predicts it can reach within the tolerance). In simulation a candidate is a whole condition, x0 and goal; ``goal_candidates`` sets how many."""
    goal_candidates: Annotated[int, Field(ge=2, le=1024)] = 8
    """Candidates drawn per fresh goal by ``goal_sampling: spread`` and ``informative`` (one batched solve for a forward model)."""
    walk_step: Annotated[float, Field(ge=0)] = 0.0
    """Directed random learning: how far (normalised units) the centre of the practice draws is moved from the walk point toward the goal. 0 is the paper's walk (draws centred on the walk point)."""
    goal_budget: Annotated[int, Field(ge=1)] = 60
    """Trials at most per goal (practice included) before the goal is given up as non-converged."""
    stage_budget: Annotated[int, Field(ge=1)] = 1000
    """Trials at most in this stage before it is given up (the episode then ends, not converged)."""
    demonstrations: DemonstrationSpec | None = None
    """This stage's own demonstrations: a list of {x0, h}, {perturb, scale} or {source: backend}."""
    learner: LearnerChoice | None = None
    """Overrides of the regimen's learner for this stage (fields given replace; another kind replaces it whole)."""
    base_at: Literal["target", "achieved"] = "target"
    """What a trial's stored correction is relative to: the frozen stages' kick for the trial's target (the paper), or for the outcome it achieved, so that base plus correction is the executed kick at the input it is stored under. A stage needs 'achieved' when it sees an xf component an earlier stage sees: its base then moves with what it learns."""
    creps: CREPSSpec | None = None
    """Options of ``strategy: creps``."""
    gpreps: GPREPSSpec | None = None
    """Options of ``strategy: gpreps``."""

    @model_validator(mode="after")
    def _strategy_options(self):
        for search in POLICY_SEARCHES:
            if getattr(self, search) is not None and self.strategy != search:
                raise ValueError(f"{search}: its options are for strategy {search!r} (this stage's strategy is "
                                 f"{self.strategy!r})")
        if self.strategy in POLICY_SEARCHES:
            for name in _GOAL_LOOP_FIELDS:  # (at its default it says nothing: a resolved regimen lists every field)
                if getattr(self, name) != type(self).model_fields[name].default:
                    raise ValueError(f"{name}: does not apply to strategy {self.strategy!r} (a policy search over "
                                     f"rollouts; its options go under {self.strategy})")
        return self

    @field_validator("conditions")
    @classmethod
    def _intervals(cls, v):
        for name, value in v.items():
            if isinstance(value, tuple) and not value[0] <= value[1]:
                raise ValueError(f"{name}: interval must have low <= high (got [{value[0]}, {value[1]}])")
        return v


#: The strategies that are policy searches over rollouts, not goal-by-goal loops (each with its
#: options under the field of its name).
POLICY_SEARCHES = ("creps", "gpreps")

#: Stage fields of the goal-by-goal loops, which a policy-search stage does not have (its
#: length is its rollouts; the episode's budget still caps it).
_GOAL_LOOP_FIELDS = ("delta", "prowess", "stop", "repeats", "eta", "mu", "goal_sampling", "goal_candidates", "walk_step",
                     "goal_budget", "base_at",
                     "stage_budget", "learner")


class EvaluationSpec(_Model):
    """How a trained model is judged: kicks with the memory frozen."""

    conditions: Annotated[int, Field(ge=1), _MAX_CONDITIONS] = 50
    """Number of evaluation kicks per episode."""
    mode: Literal["random", "grid", "points"] = "random"
    """How the evaluation goals are placed: drawn at random, on a grid, or at the given ``points``."""
    points: tuple[tuple[float, float], ...] = ()
    """Goal-plane points (y, z) for ``mode: points`` (x0 drawn over the task's ranges)."""
    margin: Annotated[float, Field(ge=0)] = 0.0
    """Goal points are kept this far (m) inside the goal mouth."""
    seed: int = 12345
    """Seed of the evaluation conditions (the same for every episode and run, so runs are compared on the same kicks)."""
    tolerance: Annotated[float, Field(gt=0)] | None = None
    """A kick within this goal-plane error (m) counts as a success; default: the last stage's tolerance."""


class GoalSpec(_Model):
    """The task's goal, moved or resized: any field not given keeps the task's value.

    The loader fills in every field it can (a task that draws its goal distance
    per goal has none), so a run's resolved regimen records the geometry it was
    trained on. ``y`` and ``z`` ranges follow the goal mouth.
    """

    distance: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    """Distance (m) of the goal plane from the kick spot."""
    width: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    """Width (m) of the goal mouth, centred on the line ``y = 0``."""
    height: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    """Height (m) of the goal mouth above the ground."""


class Regimen(_Model):
    """A training programme for one task."""

    task: Annotated[str, _registered(TASKS)]
    """A task of :data:`kickctl.tasks.TASKS`."""
    backend: Annotated[str, _registered(BACKENDS, first=_DEFAULT_BACKEND)] = _DEFAULT_BACKEND
    """A backend of :data:`kickctl.backends.BACKENDS`."""
    backend_options: dict[str, Union[float, int, str, bool]] = Field(default_factory=dict)
    """Options handed to the backend (for instance the hardware ``bridge`` address)."""
    description: str = ""
    """One line saying what the regimen is for."""
    seed: int = 0
    """Root seed: the episodes' seeds are ``SeedSequence(seed).spawn(episodes)``."""
    budget: Annotated[int, Field(ge=1)] = 2000
    """Trials at most per episode, demonstrations included."""
    learner: LearnerChoice = Field(default_factory=default_learner)
    """The stages' learner (``kind`` and its options; default the GP forward model, :data:`DEFAULT_LEARNER_KIND`)."""
    demonstrations: DemonstrationSpec | None = None
    """Demonstrations of the first stage (a stage's own ``demonstrations`` wins)."""
    stages: tuple[StageSpec, ...] = Field(min_length=1)
    """The stages, learned in order, each correcting the stack of those before it."""
    evaluation: EvaluationSpec = EvaluationSpec()
    """How a trained model is judged (memory frozen)."""
    goal: GoalSpec | None = None
    """The task's goal, moved or resized (default: the task's own); checked against what the backend can reach."""
    ranges: dict[str, tuple[float, float]] = Field(default_factory=dict)
    """x0 ranges narrowed, ``{component: [low, high]}`` inside the task's: ``range`` draws and the evaluation use them."""

    @model_validator(mode="before")
    @classmethod
    def _stage_learners_inherit_kind(cls, data):
        # a stage's learner that names no kind overrides fields of the regimen's learner, of its kind
        if not (isinstance(data, dict) and isinstance(data.get("stages"), (list, tuple))):
            return data
        top = data.get("learner")
        kind = top.get("kind", DEFAULT_LEARNER_KIND) if isinstance(top, dict) \
            else getattr(top, "kind", DEFAULT_LEARNER_KIND)
        stages = [{**st, "learner": {**st["learner"], "kind": kind}}
                  if isinstance(st, dict) and isinstance(st.get("learner"), dict) and "kind" not in st["learner"]
                  else st for st in data["stages"]]
        return {**data, "stages": stages}

    @model_validator(mode="after")
    def _peer_has_one_stage(self):
        # an RL or ES peer (kickctl.training.rl) learns the whole task in one stage: its conditions,
        # xf and tolerance say where its kicks are aimed and what a success is
        if self.learner.kind in RL_KINDS:
            st = self.stages[0]
            if len(self.stages) != 1:
                raise ValueError(f"learner kind {self.learner.kind!r} learns the whole task in one stage "
                                 f"(this regimen has {len(self.stages)})")
            if st.strategy in POLICY_SEARCHES or st.learner is not None:
                raise ValueError(f"learner kind {self.learner.kind!r} drives the episode itself: its stage has no "
                                 "strategy creps/gpreps and no learner of its own")
            if set(st.xf) != {"y", "z"}:
                raise ValueError(f"learner kind {self.learner.kind!r} aims at goal points: its stage's xf is [y, z] "
                                 f"(got {list(st.xf)})")
            if "demonstrated" in st.conditions.values():
                raise ValueError(f"learner kind {self.learner.kind!r} runs no demonstrations: its stage's "
                                 "conditions cannot be 'demonstrated'")
        elif any(st.learner is not None and st.learner.kind in RL_KINDS for st in self.stages):
            raise ValueError(f"learner kinds {' and '.join(RL_KINDS)} are the regimen's learner, not a stage's")
        return self

    def demonstrations_for(self, i: int) -> DemonstrationSpec | None:
        """Stage ``i``'s own demonstrations, else (first stage only) the regimen's; None if neither."""
        own = self.stages[i].demonstrations
        return own if own is not None else (self.demonstrations if i == 0 else None)

    def learner_for(self, stage: StageSpec):
        """The regimen's learner settings with the fields ``stage`` gives replaced, or the stage's own
        learner when it is of another kind (not re-checked here: the loader checks each stage's
        merged settings with their ``check()``)."""
        if stage.learner is None:
            return self.learner
        if stage.learner.kind != self.learner.kind:
            return stage.learner
        return self.learner.model_copy(update=stage.learner.model_dump(exclude_unset=True))
