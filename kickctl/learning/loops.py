"""The three learning loops of the paper (section 2.2), each at one goal.

A loop decides *what to try*; the :class:`Practice` context it is given
executes a trial (base trajectory of the frozen stages + this stage's
prediction, backend, logging, storing into memory) and answers the stage's
learner queries. Every loop stops with a :class:`GoalResult`: success, or a
non-convergence reason (the goal's budget spent, a limit cycle where the same
trajectory repeats, or the stage/episode running out), never by running on.

How the paper's pseudo-code maps onto this code, and where we chose, is
written down in docs/algorithm.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from kickctl.learning.stages import StagePlan

__all__ = ["TrialResult", "GoalResult", "Practice", "zero_beat", "stochastic", "directed_random",
           "STRATEGIES", "LimitCycleDetector"]


@dataclass(frozen=True)
class TrialResult:
    """What a loop needs to know of an executed trial."""

    feasible: bool
    error: float  # stage metric, physical units; inf when infeasible
    success: bool  # feasible and error < tolerance
    u: np.ndarray | None  # achieved stage input (x0 projection, achieved xf projection); None if infeasible
    h: np.ndarray  # the stage's output as executed: its part of h, or (a stage aiming a prior) its aim offset


@dataclass
class GoalResult:
    """How learning at one goal ended."""

    status: str  # "success" | "goal_budget" | "limit_cycle" | "stopped" (stage/episode budget, interrupt)
    trials: int = 0
    reason: str = ""
    errors: list[float] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.status == "success"


class Practice(Protocol):
    """The context a loop runs in (implemented by the episode)."""

    plan: StagePlan
    rng: np.random.Generator

    def predict(self, x0: np.ndarray, xf: np.ndarray) -> np.ndarray:
        """This stage's estimate of its part of h for desired conditions."""

    def check_reach(self, x0: np.ndarray, xf: np.ndarray, trials: int) -> np.ndarray | None:
        """Raise if the goal, with ``trials`` kicks at it so far, is now found out of reach (asked before
        each further trial at it); else the goal's kick, as :meth:`predict` answers it now, if it solved
        for one (None if it asked nothing)."""

    def trial(self, kind: str, x0: np.ndarray, xf: np.ndarray, h_stage: np.ndarray,
              walk: dict | None = None) -> TrialResult:
        """Execute, log and store one trial."""

    def nearest(self, u: np.ndarray) -> np.ndarray:
        """Input of the stored experience nearest to ``u`` (normalised distance)."""

    def stop_reason(self) -> str | None:
        """Why no further trial may run (stage or episode budget, interrupt), else None."""


class LimitCycleDetector:
    """Flags a trajectory tried again at one goal (the paper's limit cycles).

    With an unchanged neighbourhood LWR returns the same h for the same query,
    so a repeat means the memory stopped informing the prediction (for
    instance, the last outcome fell outside the neighbourhood, or the kicks are
    infeasible and are not stored). One detector serves one goal.
    """

    def __init__(self, rtol: float = 1e-9):
        self.rtol = rtol
        self.seen: list[np.ndarray] = []

    def repeats(self, h: np.ndarray) -> bool:
        """Whether ``h`` was seen before at this goal (and remember it if not)."""
        for g in self.seen:
            if np.linalg.norm(g - h) <= self.rtol * max(1.0, np.linalg.norm(h)):
                return True
        self.seen.append(np.array(h, float))
        return False


class _Attempts:
    """Bookkeeping shared by the loops at one goal: the result so far, the
    limit-cycle detector, and the stop checks."""

    def __init__(self, ctx: Practice, x0: np.ndarray, xf: np.ndarray, first: TrialResult | None):
        self.ctx = ctx
        self.x0, self.xf = x0, xf
        self.goal = ctx.plan.input_of(x0, xf)
        self.res = GoalResult("goal_budget")
        self.cycles = LimitCycleDetector()
        self.best = math.inf
        if first is not None:
            self._count(first, at_goal=True)
            self.cycles.repeats(first.h)

    def _count(self, r: TrialResult, *, at_goal: bool) -> None:
        self.res.trials += 1
        self.res.errors.append(r.error)
        if at_goal:
            self.best = min(self.best, r.error)
            if r.success:
                self.res.status = "success"

    @property
    def done(self) -> bool:
        return self.res.status != "goal_budget"

    def may_continue(self, budget: int) -> bool:
        """False when the goal is reached, its budget spent, or the stage/episode must stop."""
        if self.done or self.res.trials >= budget:
            return False
        if (why := self.ctx.stop_reason()) is not None:
            self.res.status, self.res.reason = "stopped", why
            return False
        return True

    def check_reach(self) -> np.ndarray | None:
        """Ask the context whether the goal is out of reach now (it raises if so), with the trials spent here;
        the goal's kick if it solved for one."""
        return self.ctx.check_reach(self.x0, self.xf, self.res.trials)

    def repeats(self, h: np.ndarray) -> bool:
        """Whether ``h`` was already tried at the goal itself (checked before an attempt)."""
        return self.cycles.repeats(h)

    def trial(self, kind: str, x0, xf, h, walk=None, *, at_goal: bool = False) -> TrialResult:
        r = self.ctx.trial(kind, x0, xf, h, walk)
        self._count(r, at_goal=at_goal)
        return r

    def finish(self, budget: int, reason: str = "") -> GoalResult:
        if self.res.status == "goal_budget":
            self.res.reason = reason or f"{budget} trials at this goal without success"
        return self.res

    def limit_cycle(self) -> GoalResult:
        self.res.status = "limit_cycle"
        self.res.reason = "the same trajectory was predicted again for the same goal"
        return self.res


def zero_beat(ctx: Practice, x0: np.ndarray, xf: np.ndarray, *, budget: int,
              first: TrialResult | None = None) -> GoalResult:
    """Predict, try, store, until within tolerance (paper, eq. 8 and its loop).

    ``first`` is the goal's already executed first attempt, counted as the
    loop's first iteration.
    """
    a = _Attempts(ctx, x0, xf, first)
    while a.may_continue(budget):
        h = a.check_reach()   # the goal's kick, solved once when the reach rule asks for it
        if h is None:
            h = ctx.predict(x0, xf)
        if a.repeats(h):
            return a.limit_cycle()
        a.trial("practice", x0, xf, h, at_goal=True)
    return a.finish(budget)


def _draw(ctx: Practice, centre_u: np.ndarray) -> np.ndarray:
    std = ctx.plan.noise_std()
    return centre_u + std * ctx.rng.standard_normal(centre_u.size)


def stochastic(ctx: Practice, x0: np.ndarray, xf: np.ndarray, *, budget: int,
               first: TrialResult | None = None) -> GoalResult:
    """Stochastic learning: practise at targets drawn around the goal.

    Practice targets are ``x0^ ~ N(x0, eta)`` and ``xf^ ~ N(xf, mu)`` over the
    stage's projection (standard deviations as fractions of each component's
    range). A practice trial counts when its target lies within ``delta`` of
    the goal (normalised units) and its outcome within ``tolerance`` of its
    target; the loop ends after ``repeats`` (the paper's n) counted trials and
    then demonstrates the goal itself: a success there ends the goal, a
    failure starts another round.
    """
    plan = ctx.plan
    a = _Attempts(ctx, x0, xf, first)
    counted = 0
    while a.may_continue(budget):
        if counted >= plan.spec.repeats:
            h = ctx.predict(x0, xf)
            if a.repeats(h):
                return a.limit_cycle()
            a.trial("goal", x0, xf, h, walk={"phase": "demonstrate", "counted": counted}, at_goal=True)
            counted = 0
            continue
        a.check_reach()
        tx0, txf = plan.with_input(x0, xf, _draw(ctx, a.goal))
        near = plan.distance(plan.input_of(tx0, txf), a.goal) < plan.delta  # after clipping to the ranges
        r = a.trial("practice", tx0, txf, ctx.predict(tx0, txf),
                    walk={"phase": "practice", "counted": counted, "near_goal": near})
        if near and r.success:
            counted += 1
    return a.finish(budget)


def directed_random(ctx: Practice, x0: np.ndarray, xf: np.ndarray, *, budget: int,
                    first: TrialResult | None = None) -> GoalResult:
    """Directed random learning: a random walk from the nearest experience to the goal.

    The walk starts at the stored experience nearest to the goal (eq. 9).
    Practice targets are drawn around the walk point with eta and mu (centred
    ``walk_step`` ahead of it, toward the goal, when that is set); when a
    trial's outcome is acceptable (within ``tolerance`` of its target) and its
    achieved conditions lie closer to the goal than the walk point, the walk
    advances to them. Once the walk point is within ``delta`` of the goal, the
    goal's neighbourhood is known and the goal itself is attempted, zero-beat
    style; success ends the loop (the walk reached the goal and demonstrated
    it). A failed attempt is itself a new experience next to the goal, so
    attempts go on while they improve on the best error at this goal and change
    the prediction; otherwise the walk draws again (which adds the missing
    information) and attempts resume after the next advance. Before each draw
    the goal is checked against the stage's reach rule (``ctx.check_reach``):
    a walk stalled at the h box's end short of a goal the model is sure the box
    cannot reach ends the goal there. (So do the other loops, before each trial.)
    """
    plan = ctx.plan
    a = _Attempts(ctx, x0, xf, first)
    g = a.goal
    # a failed first attempt is itself an experience: the walk starts from the nearest one
    w = ctx.nearest(g)
    d_w = plan.distance(w, g)
    steps = 0
    attempt = True
    while a.may_continue(budget):
        walk = {"point": w.tolist(), "distance": d_w, "steps": steps}
        if d_w < plan.delta and attempt:
            h = ctx.predict(x0, xf)
            if a.repeats(h):
                attempt = False  # the memory no longer informs the prediction: explore first
                continue
            best = a.best
            r = a.trial("goal", x0, xf, h, walk={**walk, "phase": "attempt"}, at_goal=True)
            if not r.error < best:
                attempt = False  # not improving: walk around the goal before the next attempt
            if r.feasible and plan.distance(r.u, g) < d_w:
                w, d_w = r.u, plan.distance(r.u, g)
            continue
        a.check_reach()
        centre = w
        if plan.spec.walk_step > 0:
            centre = w + (g - w) * min(1.0, plan.spec.walk_step / max(d_w, 1e-12))
        tx0, txf = plan.with_input(x0, xf, _draw(ctx, centre))
        r = a.trial("practice", tx0, txf, ctx.predict(tx0, txf), walk={**walk, "phase": "walk"})
        if r.success and plan.distance(r.u, g) < d_w:
            w, d_w = r.u, plan.distance(r.u, g)
            steps += 1
            attempt = True
    return a.finish(budget, f"{budget} trials at this goal; the walk got within {d_w:.3f} (normalised) of it")


STRATEGIES = {"zero-beat": zero_beat, "stochastic": stochastic, "directed-random": directed_random}
