"""Projections and the additive stack of stages (the paper's transfer learning, section 3.1).

A stage sees a projection of the conditions: some components of ``x0`` and some
of ``xf`` (:class:`StagePlan`). Its learner maps that projection to its part
of the trajectory parameters. The executed trajectory is the sum of every
stage's output (:class:`StageStack`): the first stage gives absolute
parameters, each later one a correction learned on top of the frozen earlier
ones. While a stage learns, the components it does not see are drawn from
their conditions (uniformly over a range), so it learns to average over them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from kickctl.learning.learners import Observation, make_learner
from kickctl.learning.memory import Memory
from kickctl.regimen.schema import LearnerChoice, Regimen, StageSpec
from kickctl.tasks import Task

__all__ = ["Condition", "StagePlan", "StageStack", "resolve_conditions", "make_plans", "bind_demonstrated"]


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


class StageStack:
    """The additive stack: one memory and one learner per stage; the trajectory is the sum of stage outputs.

    A stage corrects only the h components its spec names (``StageSpec.h``, all
    by default): its memory stores, and its learner predicts, just those; the
    others of its correction are zero (for the first stage, whose output is
    absolute, the others are the backend's nominal kick). This is the output-side counterpart of
    the input projection. Each stage's learner
    (:func:`~kickctl.learning.learners.make_learner`) answers from the stage's
    memory and sees every trial of the stage (:meth:`observe`).
    """

    def __init__(self, plans: list[StagePlan], h_space):
        self.plans = plans
        self.h_space = h_space
        self.h_dim = h_space.dim
        self.h_idx = []
        for plan in plans:
            names = plan.spec.h or h_space.names
            unknown = [n for n in names if n not in h_space.names]
            if unknown:
                raise ValueError(f"stage {plan.name!r} corrects h component(s) {', '.join(unknown)}, "
                                 f"which the backend does not have (its h: {', '.join(h_space.names)})")
            self.h_idx.append(np.array([h_space.names.index(n) for n in names], dtype=int))
        self.memories = [Memory(p.scale, idx.size) for p, idx in zip(plans, self.h_idx)]
        self.learners = [make_learner(p, h_space, idx) for p, idx in zip(plans, self.h_idx)]
        # base(upto, x0, xf) is a pure function of its arguments while stages < upto are
        # unchanged; a goal attempted again asks for the same base, so it is kept
        self._base_cache: dict[tuple[int, bytes, bytes], np.ndarray] = {}

    def _changed(self, i: int) -> None:
        if any(upto > i for upto, _, _ in self._base_cache):
            self._base_cache.clear()  # a stage below some cached base changed

    def store(self, i: int, u, h_stage, **meta) -> int:
        """Add an experience to stage ``i``'s memory (``h_stage`` full length; its own components kept)."""
        self._changed(i)
        return self.memories[i].add(u, np.asarray(h_stage, float)[self.h_idx[i]], **meta)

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

    def stage_vector(self, i: int, y) -> np.ndarray:
        """Stage ``i``'s full-length output for its own components ``y``: the first stage gives
        absolute h, the components it does not learn staying at the nominal kick; a later one
        a correction, zero in the components it does not learn."""
        out = np.array(self.h_space.nominal, float) if i == 0 else np.zeros(self.h_dim)
        out[self.h_idx[i]] = y
        return out

    def box(self, i: int, x0, xf_target) -> tuple[np.ndarray, np.ndarray]:
        """What stage ``i``'s own components may take: the h box, less the frozen stages' sum for a later stage."""
        idx = self.h_idx[i]
        low, high = np.asarray(self.h_space.low, float), np.asarray(self.h_space.high, float)
        if i == 0:
            return low[idx], high[idx]
        base = self.base(i, x0, xf_target)
        return (low - base)[idx], (high - base)[idx]

    def stage_output(self, i: int, x0, xf_target) -> tuple[np.ndarray, dict]:
        """Stage ``i``'s prediction (full length) for desired conditions; zero while the memory its
        learner learns from is empty."""
        mem, plan, learner = self.memories[i], self.plans[i], self.learners[i]
        if len(mem) == 0 and learner.uses_memory:
            if i == 0:
                raise ValueError("the first stage has no experiences: it needs demonstrations")
            return self.stage_vector(i, np.zeros(self.h_idx[i].size)), {"k": 0, "fallback": "empty memory",
                                                                        "predicted_error": math.inf}
        box = self.box(i, x0, xf_target) if learner.uses_box else None
        y, info = learner.predict(mem, plan.input_of(x0, xf_target), box)
        return self.stage_vector(i, y), info

    def base(self, upto: int, x0, xf_target) -> np.ndarray:
        """Sum of the outputs of stages ``0 .. upto-1`` (the frozen ones)."""
        key = (upto, np.asarray(x0, float).tobytes(), np.asarray(xf_target, float).tobytes())
        cached = self._base_cache.get(key)
        if cached is None:
            cached = np.zeros(self.h_dim)
            for i in range(upto):
                cached += self.stage_output(i, x0, xf_target)[0]
            if len(self._base_cache) > 1024:
                self._base_cache.clear()
            self._base_cache[key] = cached
        return cached.copy()
