"""A regimen's stage (:class:`StageSpec`) and what only a stage says: its conditions, demonstrations, stopping
rule and policy search (``strategy: creps`` / ``gpreps``: :class:`CREPSSpec`, :class:`GPREPSSpec`).

See :mod:`kickctl.regimen.schema` for what the condition values mean.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Discriminator, Field, Tag, field_validator, model_validator

from kickctl.learning.params import CREPSParams, GPREPSParams, REACH_RULES, VALUE_FEATURES
from kickctl.regimen.schema.base import _Model, _at_most
from kickctl.regimen.schema.learners import LearnerChoice, _GPModelOptions

__all__ = ["ConditionValue", "CREPSSpec", "GPREPSSpec", "ExplicitDemo", "PerturbDemos", "BackendDemos",
           "DemonstrationSpec", "ProwessStop", "StopCalibration", "PredictedErrorStop", "StopChoice", "StageSpec", "POLICY_SEARCHES",
           "GOAL_LOOP_FIELDS"]


ConditionValue = Union[float, tuple[float, float], Literal["range", "demonstrated"]]

#: the policy searches' defaults
_CREPS, _GPREPS = CREPSParams(), GPREPSParams()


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
    reach: Literal[REACH_RULES] = "limits"
    """When a goal is given up as out of reach, with no trial spent on it (kickctl.training.reach): ``feasibility``: no executable kick is found, or the answer had to be moved onto the feasibility boundary and the forward model is sure it misses (asked before a goal's first kick); ``limits`` (the default): also when a forward model's answer for the goal lies on an end of the h box and it is sure that both this kick and its mean's own optimum miss, asked before every further trial at the goal once 5 kicks were made at it."""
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
            for name in GOAL_LOOP_FIELDS:  # (at its default it says nothing: a resolved regimen lists every field)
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
GOAL_LOOP_FIELDS = ("delta", "prowess", "stop", "repeats", "eta", "mu", "goal_sampling", "goal_candidates", "walk_step",
                     "goal_budget", "reach", "base_at",
                     "stage_budget", "learner")
