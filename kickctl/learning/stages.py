"""Projections and the additive stack of stages (the paper's transfer learning, section 3.1): the stack and its parts.

A stage sees a projection of the conditions: some components of ``x0`` and some
of ``xf`` (:class:`StagePlan`). Its learner maps that projection to its part
of the trajectory parameters. The executed trajectory is the sum of every
stage's output (:class:`StageStack`): the first stage gives absolute
parameters, each later one a correction learned on top of the frozen earlier
ones. While a stage learns, the components it does not see are drawn from
their conditions (uniformly over a range), so it learns to average over them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from kickctl.learning.learners import Observation, make_learner
from kickctl.learning.memory import Memory
from kickctl.regimen.schema import POLICY_SEARCHES, LearnerChoice, Regimen, StageSpec
from kickctl.tasks import Task

__all__ = ["Condition", "StagePlan", "StageStack", "CarriedExperiences", "CARRYING_LEARNERS", "first_stage_kind",
           "resolve_conditions", "make_plans", "bind_demonstrated", "full_target"]

#: The learners whose first stage takes another run's trials as experiences of its own model
#: (``--init-from``, :class:`CarriedExperiences`); an LWR first stage aims the other run's model instead.
CARRYING_LEARNERS = ("gp-forward", "gp-inverse")


def first_stage_kind(regimen: Regimen) -> str:
    """How a regimen's first stage learns: its policy search (``creps``, ``gpreps``), else its learner's kind."""
    first = regimen.stages[0]
    return first.strategy if first.strategy in POLICY_SEARCHES else regimen.learner_for(first).kind


@dataclass(frozen=True)
class Condition:
    """How one component is set for a trial: fixed (low == high) or uniform on [low, high].

    ``demonstrated`` marks a component fixed at the demonstrations' mean outcome,
    unknown (NaN) until the first stage's demonstrations have run
    (:func:`bind_demonstrated`).
    """

    low: float
    high: float
    demonstrated: bool = False

    @property
    def fixed(self) -> bool:
        return self.demonstrated or self.low == self.high

    @property
    def centre(self) -> float:
        return 0.5 * (self.low + self.high)

    def draw(self, rng: np.random.Generator) -> float:
        return self.low if self.fixed else float(rng.uniform(self.low, self.high))


def _condition(task: Task, name: str, value) -> Condition:
    c = task.component(name)
    if value == "range":
        return Condition(c.low, c.high)
    if value == "demonstrated":
        return Condition(math.nan, math.nan, demonstrated=True)
    if isinstance(value, (tuple, list)):
        return Condition(float(value[0]), float(value[1]))
    return Condition(float(value), float(value))


def resolve_conditions(regimen: Regimen, task: Task) -> list[dict[str, Condition]]:
    """Each stage's full condition map, after inheritance from earlier stages.

    A component a stage does not mention keeps the previous stage's setting; an
    x0 component nobody mentions is drawn over the task's range; a component a
    stage sees but nobody set is drawn over the task's range too.
    """
    out: list[dict[str, Condition]] = []
    current: dict[str, Condition] = {}
    for spec in regimen.stages:
        current = dict(current)
        for name, value in spec.conditions.items():
            current[name] = _condition(task, name, value)
        for name in task.x0_names + tuple(spec.xf):
            current.setdefault(name, _condition(task, name, "range"))
        out.append(current)
    return out


@dataclass
class StagePlan:
    """What one stage sees and how its goals are drawn.

    ``x0_idx`` / ``xf_idx`` index the stage's projection into the task's full
    x0 / xf vectors. Inputs of the stage's learner are ``(x0[x0_idx], xf[xf_idx])``;
    ``learner`` is its settings (the regimen's, with the stage's overrides).
    """

    index: int
    spec: StageSpec
    task: Task
    conditions: dict[str, Condition]
    learner: LearnerChoice

    def __post_init__(self):
        self.x0_idx = np.array(self.task.x0_index(self.spec.x0), dtype=int)
        self.xf_idx = np.array(self.task.xf_index(self.spec.xf), dtype=int)
        x0s, xfs = self.task.x0_scale(), self.task.xf_scale()
        self.scale = np.concatenate([x0s[self.x0_idx], xfs[self.xf_idx]])
        lo = [self.task.component(n).low for n in self.spec.x0 + self.spec.xf]
        hi = [self.task.component(n).high for n in self.spec.x0 + self.spec.xf]
        self.input_low, self.input_high = np.array(lo, float), np.array(hi, float)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def n_x0(self) -> int:
        return self.x0_idx.size

    # -- goals -------------------------------------------------------------
    def draw_goal(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A fresh goal: full x0, and full xf target (NaN where not targeted)."""
        x0 = np.array([self.conditions[n].draw(rng) for n in self.task.x0_names], dtype=float)
        xf = np.array([self.conditions[n].draw(rng) if n in self.conditions else np.nan
                       for n in self.task.xf_names], dtype=float)
        return x0, xf

    def default_target(self) -> np.ndarray:
        """Full xf target from the conditions alone (interval centres), NaN where free."""
        return np.array([self.conditions[n].centre if n in self.conditions else np.nan
                         for n in self.task.xf_names], dtype=float)

    # -- projections ---------------------------------------------------------
    def input_of(self, x0, xf) -> np.ndarray:
        """The stage learner's input for full vectors ``x0`` and ``xf``."""
        return np.concatenate([np.asarray(x0, float)[self.x0_idx], np.asarray(xf, float)[self.xf_idx]])

    def with_input(self, x0, xf, u) -> tuple[np.ndarray, np.ndarray]:
        """Full vectors with the stage's projection replaced by ``u`` (clipped to the task ranges)."""
        u = np.clip(np.asarray(u, float), self.input_low, self.input_high)
        x0 = np.array(x0, float)
        xf = np.array(xf, float)
        x0[self.x0_idx] = u[: self.n_x0]
        xf[self.xf_idx] = u[self.n_x0:]
        return x0, xf

    def noise_std(self) -> np.ndarray:
        """Standard deviations (physical units) of practice draws around a point: eta for x0, mu for xf."""
        return np.concatenate([np.full(self.n_x0, self.spec.eta), np.full(self.xf_idx.size, self.spec.mu)]) * self.scale

    def distance(self, u, v) -> float:
        """Distance between two stage inputs in normalised units."""
        return float(np.linalg.norm((np.asarray(u, float) - np.asarray(v, float)) / self.scale))

    def error(self, xf_achieved, xf_target) -> float:
        """The stage's outcome error: Euclidean over its xf components, physical units."""
        a = np.asarray(xf_achieved, float)[self.xf_idx]
        t = np.asarray(xf_target, float)[self.xf_idx]
        return float(np.linalg.norm(a - t))

    @property
    def delta(self) -> float:
        s = self.spec
        return s.delta if s.delta is not None else max(0.1, 3.0 * max(s.eta, s.mu))


def full_target(plan: StagePlan, task: Task, target) -> np.ndarray:
    """The full xf vector a wanted outcome ``target`` names: ``{component: value}`` or a vector whose NaN
    entries are unset; what it leaves unset comes from ``plan``'s conditions (their centres)."""
    xf = plan.default_target()
    if isinstance(target, dict):
        for name, v in target.items():
            xf[task.xf_names.index(name)] = float(v)
    else:
        t = np.asarray(target, float)
        xf = np.where(np.isfinite(t), t, xf)
    return xf


def bind_demonstrated(plans: list[StagePlan], demo_xf: np.ndarray) -> list[str]:
    """Fix every ``demonstrated`` condition at the mean of the demonstrations' outcomes.

    ``demo_xf`` has one row per feasible first-stage demonstration (full xf).
    Returns the names bound; raises ``ValueError`` if there is nothing to average.
    """
    bound = []
    for plan in plans:
        for name, c in list(plan.conditions.items()):
            if c.demonstrated and math.isnan(c.low):
                j = plan.task.xf_names.index(name)
                values = np.asarray(demo_xf, float).reshape(-1, len(plan.task.xf_names))[:, j]
                values = values[np.isfinite(values)]
                if values.size == 0:
                    raise ValueError(f"stage {plan.name!r}: {name} is 'demonstrated' but no demonstration "
                                     "of the first stage produced it")
                v = float(values.mean())
                plan.conditions[name] = replace(c, low=v, high=v)
                bound.append(name)
    return sorted(set(bound))


def make_plans(regimen: Regimen, task: Task) -> list[StagePlan]:
    """One plan per stage of ``regimen``, in order."""
    conds = resolve_conditions(regimen, task)
    return [StagePlan(i, spec, task, conds[i], regimen.learner_for(spec))
            for i, spec in enumerate(regimen.stages)]


@dataclass(frozen=True)
class CarriedExperiences:
    """Another run's trials, carried over (``--init-from``) into the model of a first stage learned by a
    Gaussian process (:data:`CARRYING_LEARNERS`): each feasible trial's x0, executed h and achieved xf, in
    log order, and the achieved xf of its first-stage demonstrations (what ``demonstrated`` conditions bind to).

    They enter the model as experiences of another world: the model's input gets one more component,
    :data:`~kickctl.learning.gp.SOURCE_FLAG` for a carried experience and 0 for the run's own, and the
    likelihood fits its length scale, i.e. how far the carried outcomes are the new world's. With no own
    experience yet the model answers as the carried world (input flagged as carried); the model is again a
    pure function of its data. Why data and not a frozen model: a Gaussian process keeps every experience
    and knows how sure it is, so the carried ones count where the new world agrees with them and fade where
    it does not; an aim learned on top of a frozen model (LWR's way) cannot unlearn a prior that is wrong.
    """

    x0: np.ndarray          # (n, x0 dim)
    h: np.ndarray           # (n, h dim), as executed
    xf: np.ndarray          # (n, xf dim), as achieved
    demonstrated: tuple     # xf of the feasible first-stage demonstrations

    @classmethod
    def of(cls, records) -> CarriedExperiences:
        """From a trial log's records (:class:`~kickctl.record.TrialRecord`)."""
        keep = [r for r in records if r.feasible and np.all(np.isfinite(r.xf)) and np.all(np.isfinite(r.h))]
        if not keep:
            return cls(np.empty((0, 0)), np.empty((0, 0)), np.empty((0, 0)), ())
        return cls(np.array([r.x0 for r in keep], float), np.array([r.h for r in keep], float),
                   np.array([r.xf for r in keep], float),
                   tuple(np.array(r.xf, float) for r in keep if r.kind == "demo" and r.stage == 0))

    def stage_data(self, plan: StagePlan, h_idx: np.ndarray, h_space) -> tuple[np.ndarray, np.ndarray]:
        """The experiences of the first stage ``plan`` (learning the h components ``h_idx``): stage inputs
        (n, input dim) and h components (n, len(h_idx)). A trial whose other h components are not the
        nominal kick's (a later stage's correction in the other run) is not an experience of this stage's
        map, and is left out, as is one whose stage input is not finite."""
        if len(self.h) == 0:
            return np.empty((0, plan.n_x0 + plan.xf_idx.size)), np.empty((0, len(h_idx)))
        if self.h.shape[1] != h_space.dim:
            raise ValueError(f"the carried trials have {self.h.shape[1]} h components, this backend {h_space.dim}")
        other = np.setdiff1d(np.arange(h_space.dim), h_idx)
        nominal = np.asarray(h_space.nominal, float)[other]
        U, H = [], []
        for x0, h, xf in zip(self.x0, self.h, self.xf):
            if not np.allclose(h[other], nominal, rtol=0, atol=1e-12):
                continue
            u = plan.input_of(x0, xf)
            if np.all(np.isfinite(u)):
                U.append(u)
                H.append(h[h_idx])
        return np.array(U, float).reshape(len(U), -1), np.array(H, float).reshape(len(H), len(h_idx))


class StageStack:
    """The additive stack: one memory and one learner per stage; the trajectory is the sum of stage outputs.

    A stage corrects only the h components its spec names (``StageSpec.h``, all
    by default): its memory stores, and its learner predicts, just those; the
    others of its correction are zero (for the first stage, whose output is
    absolute, the others are the backend's nominal kick). This is the output-side counterpart of
    the input projection. Each stage's learner
    (:func:`~kickctl.learning.learners.make_learner`) answers from the stage's
    memory and sees every trial of the stage (:meth:`observe`).

    With a ``prior`` (a frozen model learned before, anything with ``predict(x0,
    xf) -> h``: a :class:`~kickctl.learning.model.TrainedModel`) the stack is
    built on it, and its first stage learns *where to aim the prior*: its memory
    maps the stage's input ``(x0, xf)`` to an offset of the xf components it sees,
    and its kick is the prior's kick for the target plus that offset
    (:meth:`aim`, :meth:`kick`); with an empty memory it aims at the target
    itself. Later stages correct ``h`` on top, as usual. (Why an aim and not a
    correction of ``h``: several kicks reach one point, and a correction between
    the prior's choice at one input and a new experience's at another would jump
    wherever the two choose differently; the aim is a map between goal points,
    as smooth as the flight.) The stage that aims is learned by LWR (an aim is
    not an ``h``: the h box of a forward model or a policy's does not apply).

    With a ``prior`` of :class:`CarriedExperiences` (another run's trials) the
    first stage's Gaussian process takes them into its model instead
    (:data:`CARRYING_LEARNERS`; ``learner.carry``), and the stack is otherwise
    one trained from scratch whose first stage can answer before its memory
    holds anything (:attr:`carries`).
    """

    #: Nearest stored experiences a projection onto the feasible set tries as its anchor (:meth:`project`).
    PROJECTION_ANCHORS = 16
    #: Halvings of the segment from that anchor to an infeasible answer (the boundary to 2^-10 of it).
    PROJECTION_BISECTIONS = 10

    def __init__(self, plans: list[StagePlan], h_space, prior=None, feasible=None):
        self.plans = plans
        self.h_space = h_space
        #: ``feasible(x0, H) -> bool array``: which full kicks (rows of H) the world would execute at x0;
        #: None: every kick in the box (a plain function: the episode or evaluation builds it from the backend)
        self.feasible = feasible
        self.source = prior if isinstance(prior, CarriedExperiences) else None
        self.prior = None if self.source is not None else prior
        prior = self.prior
        self.h_dim = h_space.dim
        self.h_idx = []
        for plan in plans:
            names = plan.spec.h or h_space.names
            unknown = [n for n in names if n not in h_space.names]
            if unknown:
                raise ValueError(f"stage {plan.name!r} corrects h component(s) {', '.join(unknown)}, "
                                 f"which the backend does not have (its h: {', '.join(h_space.names)})")
            self.h_idx.append(np.array([h_space.names.index(n) for n in names], dtype=int))
        self.memories = [Memory(p.scale, p.xf_idx.size if self._aims(i) else idx.size)
                         for i, (p, idx) in enumerate(zip(plans, self.h_idx))]
        searches = plans[0].spec.strategy in POLICY_SEARCHES
        kind = plans[0].spec.strategy if searches else plans[0].learner.kind
        if prior is not None and kind != "lwr":
            raise ValueError(f"stage {plans[0].name!r} aims a prior model (--init-from), which only LWR does "
                             f"(its learner: {kind})")
        self.learners = [make_learner(p, h_space, idx) for p, idx in zip(plans, self.h_idx)]
        if self.source is not None:
            if kind not in CARRYING_LEARNERS:
                raise ValueError(f"stage {plans[0].name!r} learns by {kind}, which cannot take carried trials "
                                 f"(--init-from) as experiences; {', '.join(CARRYING_LEARNERS)} can")
            U, H = self.source.stage_data(plans[0], self.h_idx[0], h_space)
            if len(U) == 0:
                raise ValueError(f"none of the carried trials is an experience of stage {plans[0].name!r} "
                                 "(feasible, with the other h components at the nominal kick)")
            self.learners[0].carry(U, H)
        # base(upto, x0, xf) is a pure function of its arguments while stages < upto are
        # unchanged; a goal attempted again asks for the same base, so it is kept
        self._base_cache: dict[tuple[int, bytes, bytes], np.ndarray] = {}

    @property
    def carries(self) -> bool:
        """Whether the first stage starts from another run (``--init-from``): it aims a prior model, or its
        learner holds carried experiences."""
        return self.prior is not None or self.source is not None

    def _answers_empty(self, i: int) -> bool:
        """Whether stage ``i`` answers with an empty memory: its learner needs none, or holds carried trials."""
        return not self.learners[i].uses_memory or (i == 0 and self.source is not None)

    def _aims(self, i: int) -> bool:
        """Whether stage ``i`` aims the prior (the first stage of a stack on a prior)."""
        return i == 0 and self.prior is not None

    def _changed(self, i: int) -> None:
        if any(upto > i for upto, _, _ in self._base_cache):
            self._base_cache.clear()  # a stage below some cached base changed

    def store(self, i: int, u, h_stage, **meta) -> int:
        """Add an experience to stage ``i``'s memory (``h_stage`` full length, its own components
        kept; for the stage that aims the prior, the aim offset itself: :meth:`correction`)."""
        self._changed(i)
        own = np.asarray(h_stage, float)
        return self.memories[i].add(u, own if self._aims(i) else own[self.h_idx[i]], **meta)

    def observe(self, i: int, kind: str, target, achieved, h_stage, error: float | None) -> None:
        """Tell stage ``i``'s learner of one of its trials (every trial, in log order, feasible or not).

        ``target`` and ``achieved`` are stage inputs (``achieved`` None if
        infeasible), ``h_stage`` the executed output (full length), ``error`` the
        stage's error (None if infeasible or not aimed).
        """
        self._changed(i)
        self.learners[i].observe(Observation(kind, np.asarray(target, float),
                                             None if achieved is None else np.asarray(achieved, float),
                                             np.asarray(h_stage, float)[self.h_idx[i]], error))

    def fitted_state(self, i: int | None = None) -> list[dict]:
        """The learners' hyper-parameter refits since the last call, as a trial record keeps them
        (``{"stage", "n", "theta"}`` each, :attr:`kickctl.record.TrialRecord.model`); stage ``i``'s model
        fitted to its memory first, so that the refit its last trial led to is among them."""
        out = []
        for j, (learner, mem) in enumerate(zip(self.learners, self.memories)):
            state = getattr(learner, "fitted_state", None)
            for n, thetas in (state(mem, j == i) if state is not None else ()):
                out.append({"stage": j, "n": int(n), "theta": [[float(v) for v in t] for t in thetas]})
        return out

    def keep(self, refits, verify=None) -> None:
        """Take logged refits (:meth:`fitted_state`'s) into the learners: each is used instead of optimising
        that refit again. ``verify(stage, n, logged, derived)``, if given, is shown each refit optimised again."""
        for e in refits or ():
            stage = int(e["stage"])
            if not 0 <= stage < len(self.learners):
                raise ValueError(f"a logged refit names stage {stage}, the regimen has {len(self.learners)}")
            keep = getattr(self.learners[stage], "keep", None)
            if keep is not None:
                keep(e["n"], e["theta"], None if verify is None else functools.partial(verify, stage))

    def correction(self, i: int, x0, xf_target, xf_achieved, h, h_stage, aim=None) -> np.ndarray:
        """What stage ``i`` stores for a trial that executed ``h`` (``h_stage`` on its base at
        ``xf_target``; for the stage that aims the prior, at the full xf ``aim``) and achieved
        ``xf_achieved``.

        The stage that aims the prior stores ``aim - achieved`` over its xf components: the
        offset that, added to the achieved point, gives where the prior was aimed to reach
        it. Another stage stores ``h_stage`` (the paper), unless its ``base_at`` is
        ``"achieved"`` or the stack is on a prior: then the correction relative to the base
        at the achieved outcome (the stage's xf components as achieved). Where the base
        depends on the very outcome the stage learns (an earlier stage that sees one of
        this stage's xf components, or the prior), the same ``h`` is a different correction
        at another target, and a correction stored against the achieved input must be the
        one that, added to the base there, gives ``h``.
        """
        idx = self.plans[i].xf_idx
        if self._aims(i):
            return np.asarray(aim, float)[idx] - np.asarray(xf_achieved, float)[idx]
        if self.prior is None and self.plans[i].spec.base_at == "target":
            return np.asarray(h_stage, float)
        xf_at = np.array(xf_target, float)
        xf_at[idx] = np.asarray(xf_achieved, float)[idx]
        return np.asarray(h, float) - self.base(i, x0, xf_at)

    def aim(self, x0, xf_target, offset=None) -> np.ndarray:
        """Where the first stage aims the prior for ``xf_target``: the target plus ``offset``
        (default: the stage's prediction) over the stage's xf components."""
        plan = self.plans[0]
        out = np.array(xf_target, float)
        off = self.stage_output(0, x0, xf_target)[0] if offset is None else np.asarray(offset, float)
        out[plan.xf_idx] += off
        return out

    def trajectory(self, i: int, x0, xf_target, out) -> tuple[np.ndarray, np.ndarray | None]:
        """The kick stage ``i``'s output ``out`` (:meth:`stage_output`'s) asks for, before clipping to
        the parameter space, and the aim (None but for the stage that aims the prior)."""
        if self._aims(i):
            aim = self.aim(x0, xf_target, out)
            return np.asarray(self.prior.predict(np.asarray(x0, float), aim), float), aim
        return self.base(i, x0, xf_target) + np.asarray(out, float), None

    def kick(self, i: int, x0, xf_target, out) -> tuple[np.ndarray, np.ndarray | None]:
        """The kick stage ``i`` executes for its output ``out`` (:meth:`stage_output`'s), clipped
        to the parameter space, and the aim (None but for the stage that aims the prior)."""
        h, aim = self.trajectory(i, x0, xf_target, out)
        return self.h_space.clip(h), aim

    def stage_vector(self, i: int, y) -> np.ndarray:
        """Stage ``i``'s full-length output for its own components ``y``: the first stage (unless it
        aims a prior) gives absolute h, the components it does not learn staying at the nominal
        kick; a later one a correction, zero in the components it does not learn."""
        out = np.array(self.h_space.nominal, float) if i == 0 and self.prior is None else np.zeros(self.h_dim)
        out[self.h_idx[i]] = y
        return out

    def box(self, i: int, x0, xf_target) -> tuple[np.ndarray, np.ndarray]:
        """What stage ``i``'s own components may take: the h box, less the frozen stages' sum for a later stage."""
        idx = self.h_idx[i]
        low, high = np.asarray(self.h_space.low, float), np.asarray(self.h_space.high, float)
        if i == 0 and self.prior is None:
            return low[idx], high[idx]
        base = self.base(i, x0, xf_target)
        return (low - base)[idx], (high - base)[idx]

    def _output(self, i: int, y) -> np.ndarray:
        """Stage ``i``'s output (what :meth:`stage_output` returns) for its own components ``y``."""
        return np.asarray(y, float) if self._aims(i) else self.stage_vector(i, y)

    def stage_check(self, i: int, x0, xf_target):
        """The predicate ``check(Y) -> bool array`` on rows of stage ``i``'s own components (its h
        components, or the aim offsets): whether the world executes the kick each gives at
        ``(x0, xf_target)``, on the frozen stages' base, clipped to the parameter space
        (:meth:`kick`). Needs :attr:`feasible`."""
        x0 = np.asarray(x0, float)
        width = self.memories[i].h_dim

        def check(Y) -> np.ndarray:
            Y = np.asarray(Y, float).reshape(-1, width)
            H = np.array([self.kick(i, x0, xf_target, self._output(i, y))[0] for y in Y]).reshape(len(Y), -1)
            return np.asarray(self.feasible(x0, H), bool)

        return check

    def project(self, i: int, u, y, check) -> tuple[np.ndarray, dict]:
        """``y`` (stage ``i``'s own components for the stage input ``u``) if ``check`` passes it, else
        its projection onto the feasible set: the segment from the nearest stored experience (by
        stage input) whose output passes ``check`` toward ``y``, halved
        :attr:`PROJECTION_BISECTIONS` times to the feasibility boundary, the anchor's side kept.

        Returns ``(y or its projection, info)`` with ``feasible`` (False when no stored experience
        among the :attr:`PROJECTION_ANCHORS` nearest passes: ``y`` is then returned unchanged and
        must not be executed), ``constrained`` and ``checks``.
        """
        y = np.asarray(y, float)
        if bool(check(y[None])[0]):
            return y, {"feasible": True, "constrained": False, "checks": 1}
        mem = self.memories[i]
        if len(mem) == 0:
            return y, {"feasible": False, "constrained": True, "checks": 1}
        _, rows = mem.nearest(u, min(len(mem), self.PROJECTION_ANCHORS))
        anchors = mem.arrays()[1][np.asarray(rows, int)]
        ok = np.asarray(check(anchors), bool)
        checks = 1 + len(anchors)
        if not ok.any():
            return y, {"feasible": False, "constrained": True, "checks": checks}
        a = anchors[int(np.argmax(ok))]
        lo, hi = 0.0, 1.0
        for _ in range(self.PROJECTION_BISECTIONS):
            mid = 0.5 * (lo + hi)
            checks += 1
            if bool(check((a + mid * (y - a))[None])[0]):
                lo = mid
            else:
                hi = mid
        return a + lo * (y - a), {"feasible": True, "constrained": True, "checks": checks}

    def stage_output(self, i: int, x0, xf_target, *, feasible: bool = False,
                     solve: dict | None = None) -> tuple[np.ndarray, dict]:
        """Stage ``i``'s prediction for desired conditions: its part of ``h`` (full length), or,
        for the stage that aims the prior, the aim offset of its xf components; zero while the
        memory its learner learns from is empty.

        With ``feasible`` (and :attr:`feasible` set), the prediction is one whose kick the world
        executes: a learner that ``solves_feasible`` solves with :meth:`stage_check`, another's
        answer is :meth:`project`-ed; ``info["feasible"]`` False says none was found (the answer
        must then not be executed). ``solve``: options of a forward model's solve that replace the
        regimen's for this one answer (:meth:`GPForwardLearner.predict
        <kickctl.learning.learners.GPForwardLearner.predict>`).
        """
        mem, plan, learner = self.memories[i], self.plans[i], self.learners[i]
        check = self.stage_check(i, x0, xf_target) if feasible and self.feasible is not None else None
        own = self.h_idx[i]
        if len(mem) == 0 and not self._answers_empty(i):
            if i == 0 and self.prior is None:
                raise ValueError("the first stage has no experiences: it needs demonstrations")
            zero = np.zeros(mem.h_dim) if self._aims(i) else np.zeros(own.size)
            info = {"k": 0, "fallback": "empty memory", "predicted_error": math.inf}
            if check is not None:
                info["feasible"] = bool(check(zero[None])[0])
            return self._output(i, zero), info
        u = plan.input_of(x0, xf_target)
        box = self.box(i, x0, xf_target) if learner.uses_box else None
        options = solve or {}
        if check is not None and learner.solves_feasible:
            y, info = learner.predict(mem, u, box, feasible=check, **options)
        else:
            y, info = learner.predict(mem, u, box, **options)
            if check is not None:
                y, extra = self.project(i, u, y, check)
                info = {**info, **extra}
        return self._output(i, y), info

    def predicts_outcomes(self, i: int) -> bool:
        """Whether stage ``i``'s learner is a forward model whose prediction info is about outcomes
        (``predicted``, ``std``, ``residual`` in the stage's xf units) and batches (``predict_many``)."""
        return hasattr(self.learners[i], "predict_many") and not self._aims(i)

    def predicted_outcome(self, i: int, u, h_stage) -> dict | None:
        """Stage ``i``'s predictive distribution of the outcome of the experience ``(u, h_stage)`` (as
        :meth:`store` takes it), from its memory as it is (``predicted``, ``std``, ``noise_std``: the
        learner's ``outcome``); None where the learner predicts no outcomes or its memory is empty."""
        if not self.predicts_outcomes(i) or (len(self.memories[i]) == 0 and not self._answers_empty(i)):
            return None
        return self.learners[i].outcome(self.memories[i], u, np.asarray(h_stage, float)[self.h_idx[i]])

    def stage_predictions(self, i: int, goals) -> list[dict]:
        """Stage ``i``'s prediction info (what its learner returns beside the estimate) at each goal
        ``(x0, xf_target)``: one batched solve where the learner has ``predict_many`` (the same answers as
        one :meth:`stage_output` per goal), else one prediction per goal; ``{}`` for an empty memory."""
        mem, plan, learner = self.memories[i], self.plans[i], self.learners[i]
        goals = list(goals)
        if len(mem) == 0 and not self._answers_empty(i):
            return [{} for _ in goals]
        if self.predicts_outcomes(i) and goals:
            boxes = [self.box(i, x0, xf) for x0, xf in goals]
            out = learner.predict_many(mem, np.array([plan.input_of(x0, xf) for x0, xf in goals]), boxes)
            return [info for _, info in out]
        return [self.stage_output(i, x0, xf)[1] for x0, xf in goals]

    def base(self, upto: int, x0, xf_target) -> np.ndarray:
        """Sum of the outputs of stages ``0 .. upto-1`` (the frozen ones); on a prior, the prior's
        kick for the target (``upto`` 0) or for the first stage's aim, plus the later stages'."""
        key = (upto, np.asarray(x0, float).tobytes(), np.asarray(xf_target, float).tobytes())
        cached = self._base_cache.get(key)
        if cached is None:
            first = 0
            if self.prior is None:
                cached = np.zeros(self.h_dim)
            else:
                aim = self.aim(x0, xf_target) if upto > 0 else np.asarray(xf_target, float)
                cached = np.array(self.prior.predict(np.asarray(x0, float), aim), float)
                first = 1
            for i in range(first, upto):
                cached += self.stage_output(i, x0, xf_target)[0]
            if len(self._base_cache) > 1024:
                self._base_cache.clear()
            self._base_cache[key] = cached
        return cached.copy()
