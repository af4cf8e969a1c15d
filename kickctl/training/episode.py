"""One training episode: demonstrations, then the stages in order, each until it shows prowess (one state machine).

:func:`train_episode` is the whole learning programme of a regimen on one
backend, from an empty memory, driven by one seed. It calls ``on_trial`` with
a :class:`~kickctl.record.TrialRecord` after every executed trial (the run
layer appends it to ``trials.jsonl``), and can *replay* a log: each trial of
``replay`` is re-derived from the logged prefix and checked against the logged
one by a :class:`~kickctl.record.ReplayComparator` (decisions equal, values
within a tolerance of their ranges), and then the logged trial is used, its
outcome served instead of running the backend (or, with ``rerun``, run again
and checked too). A resumed run therefore continues exactly what was logged,
on the machine that logged it or on any other.

Per stage (see docs/algorithm.md): run the stage's demonstrations; then draw a
fresh goal from the stage's conditions and attempt it once with the current
model (a "goal" trial). A success extends the streak of first-attempt
successes; ``prowess`` of them in a row and the stage is learned and frozen
(``stop: {kind: prowess}``, the default; with ``stop: {kind: predicted-error}``
the stage is learned instead when, before a fresh goal, its forward model
predicts a success rate over its probe conditions of at least the rule's
confidence: :func:`~kickctl.training.stop_rules.model_sure`).
A failure resets the streak and the stage practises at that goal with its
strategy (zero-beat, stochastic or directed-random) until it succeeds or a
budget runs out, then draws the next goal. A ``strategy: creps`` stage instead
runs batches of rollouts ("rollout" trials), each at a fresh goal with h drawn
from its policy, which is updated after each batch
(:class:`~kickctl.learning.learners.CREPSLearner`), until its batches are done; a
``strategy: gpreps`` stage likewise runs its rollouts, its policy improved on a learned
model's artificial rollouts (:class:`~kickctl.learning.learners.GPREPSLearner`).

This module is the state machine; the parts it asks are modules of their own:
the demonstrations (:mod:`kickctl.training.demonstrations`), the fresh goals
(:mod:`kickctl.training.goals`), the stop rules (:mod:`kickctl.training.stop_rules`),
the practice loops at one goal (:mod:`kickctl.learning.loops`) and the model the
episode leaves behind (:class:`~kickctl.learning.model.TrainedModel`).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Callable, Sequence

import numpy as np

from kickctl.backends.contract import Backend
from kickctl.learning.calibration import miss_score
from kickctl.learning.loops import STRATEGIES, TrialResult
from kickctl.learning.model import TrainedModel, carried_demonstrations
from kickctl.learning.stages import StagePlan, StageStack, bind_demonstrated, make_plans
from kickctl.record import (ReplayComparator, ReplayMismatch, TrialRecord, UnreachableGoal, as_log, as_logged,
                            compact_outcome)
from kickctl.regimen.schema import POLICY_SEARCHES, RL_KINDS, Regimen
from kickctl.tasks import task_of
from kickctl.training.kick import Interrupted, kick
from kickctl.training.result import EpisodeResult
from kickctl.training.demonstrations import stage_demonstrations
from kickctl.training.goals import draw_goal
from kickctl.training.reach import EVIDENCE, MAX_IN_A_ROW, held_by_limits, unreachable
from kickctl.training.stop_rules import stage_learned

__all__ = ["train_episode", "EpisodeResult", "ResumeMismatch"]

#: the name resume has always caught (a replayed trial that is not the logged one)
ResumeMismatch = ReplayMismatch


class _Unreachable(Exception):
    """No executable kick for a target: what the episode logs instead of a trial."""

    def __init__(self, kind: str, x0, xf, why: str, h=None):
        super().__init__(why)
        self.kind, self.x0, self.xf, self.why, self.h = kind, x0, xf, why, h


class _Episode:
    """State of one running episode; also the loops' :class:`~kickctl.learning.loops.Practice`."""

    def __init__(self, regimen, backend, seed, on_trial, replay, should_stop, prior,
                 replay_check=None, rerun=False):
        self.regimen, self.backend = regimen, backend
        self.task = task_of(regimen)
        if backend.task.name != self.task.name:
            raise ValueError(f"backend is set up for task {backend.task.name!r}, regimen wants {self.task.name!r}")
        self.h_space = backend.h_space
        # the stages solve only for kicks the backend would execute (a plain predicate: learning knows no robot)
        self.stack = StageStack(make_plans(regimen, self.task), self.h_space, prior, feasible=backend.feasible_many)
        learn_ss, noise_ss = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key).spawn(2)
        self.rng = np.random.default_rng(learn_ss)
        self.noise_words = [int(w) for w in noise_ss.generate_state(2)]
        self.on_trial, self.should_stop = on_trial, should_stop
        logged = as_log(replay)
        self.replay = [r for r in logged if isinstance(r, TrialRecord)]
        self.replay_unreachable = [r for r in logged if isinstance(r, UnreachableGoal)]
        self.unreachable = 0  # unreachable goals met in the episode (logged, not trials)
        self.replay_check = replay_check or ReplayComparator.of(self.task, self.h_space)
        self.rerun = rerun
        self.n = 0  # trials executed in the episode
        self.stage_trials = 0
        self.plan: StagePlan | None = None
        self.goal = 0
        self.last_error = math.nan
        self.demo_xf: list[np.ndarray] = []
        self.demonstrated: list[str] = []
        self.probes: dict[int, list] = {}  # stage -> its probe goals (stop: predicted-error)
        # stage -> the miss scores of its kicks after the demonstrations (stop: predicted-error, calibrate)
        self.scores: dict[int, list[float]] = {}

    def _verify(self, stage: int, n: int, logged, derived) -> None:
        """A logged refit optimised again (``models`` replay): checked against the log's."""
        self.replay_check.refit(self.n, stage, n, logged, derived)

    # -- Practice protocol -------------------------------------------------
    def predict(self, x0, xf) -> np.ndarray:
        """The stage's kick for the target, one the backend executes; :class:`_Unreachable` if there is none
        that is predicted to reach it (:func:`~kickctl.training.reach.unreachable`)."""
        return self._answer(x0, xf)

    def check_reach(self, x0, xf, trials: int) -> np.ndarray | None:
        """:class:`_Unreachable` if the goal ``(x0, xf)``, with ``trials`` kicks at it so far, is now found out
        of reach by the stage's ``reach: limits`` rule (:func:`~kickctl.training.reach.held_by_limits`; asked
        between practice trials at it, from :data:`~kickctl.training.reach.EVIDENCE` kicks on); else the
        goal's kick it solved for (what :meth:`predict` would answer now), or None where it asked nothing:
        under ``reach: feasibility``, before EVIDENCE kicks, and for a learner without an outcome model."""
        i, spec = self.plan.index, self.plan.spec
        if spec.reach != "limits" or trials < EVIDENCE or not self.stack.predicts_outcomes(i):
            return None
        return self._answer(x0, xf, limits=True)

    def _answer(self, x0, xf, *, limits: bool = False) -> np.ndarray:
        """The stage's answer for the target with the reach rules applied (``limits``: the box's too)."""
        i, tolerance = self.plan.index, self.plan.spec.tolerance
        out, info = self.stack.stage_output(i, x0, xf, feasible=True)
        why = unreachable(info, tolerance)
        if why is None and limits:
            why = held_by_limits(info, tolerance, lambda: self.stack.stage_output(
                i, x0, xf, feasible=True, solve={"variance_weight": 0.0})[1])
        if why is not None:
            raise _Unreachable("goal", x0, xf, why, self.stack.kick(i, x0, xf, out)[0])
        return out

    def log_unreachable(self, u: _Unreachable) -> None:
        """Log a target found out of reach (no trial: nothing was sent), or check it against the log."""
        plan = self.plan
        event = UnreachableGoal(trial=self.n, stage=plan.index, stage_name=plan.name, kind=u.kind, goal=self.goal,
                                x0=np.asarray(u.x0, float), xf_target=np.asarray(u.xf, float), why=u.why,
                                h=None if u.h is None else np.asarray(u.h, float))
        k = self.unreachable
        self.unreachable += 1
        if k >= len(self.replay_unreachable) and self.n < len(self.replay):
            raise ReplayMismatch(self.n, "kind", self.replay[self.n].kind, "unreachable",
                                 f"the goal is found out of reach ({u.why}) where the log has a trial")
        if k < len(self.replay_unreachable):
            self.replay_check.check_event(self.replay_unreachable[k], UnreachableGoal.from_json(event.to_json()))
        elif self.on_trial is not None:
            self.on_trial(event)

    def nearest(self, u) -> np.ndarray:
        mem = self.stack.memories[self.plan.index]
        if len(mem) == 0:  # a stage on a prior, before its first feasible trial: the prior covers u
            return np.asarray(u, float)
        _, rows = mem.nearest(u, 1)
        return mem.input(rows[0])

    def stop_reason(self) -> str | None:
        if self.n >= self.regimen.budget:
            return f"episode budget of {self.regimen.budget} trials spent"
        if self.plan.spec.strategy not in POLICY_SEARCHES and self.stage_trials >= self.plan.spec.stage_budget:
            return f"stage budget of {self.plan.spec.stage_budget} trials spent"
        if self.should_stop is not None and self.n >= len(self.replay) and self.should_stop():
            raise Interrupted()
        return None

    def trial(self, kind, x0, xf, h_stage, walk=None) -> TrialResult:
        plan = self.plan
        x0 = np.asarray(x0, float)
        xf = np.asarray(xf, float)
        base = self.stack.base(plan.index, x0, xf)
        h, aim = self.stack.kick(plan.index, x0, xf, h_stage)
        # the stage's output as executed: its aim offset, or what it added to the frozen stages' kick
        executed = np.asarray(h_stage, float) if aim is not None else h - base
        h_stage = h - base
        if not self.backend.feasibility(x0, h).ok:   # never sent: a refused kick is no trial
            raise _Unreachable(kind, x0, xf, "refused", h)
        noise_seed = self.noise_words + [self.n]
        replayed = self.n < len(self.replay)
        logged = self.replay[self.n] if replayed else None
        outcome = kick(self.backend, x0, h, noise_seed, logged=logged, rerun=self.rerun,
                       should_stop=self.should_stop)
        xf_got = outcome.xf
        feasible = bool(outcome.feasible) and bool(np.all(np.isfinite(xf_got[plan.xf_idx])))
        error = plan.error(xf_got, xf) if feasible else math.inf
        # a demonstration's target may be undefined ('demonstrated' before it is bound)
        scored = math.isfinite(error)
        success = scored and error < plan.spec.tolerance
        record = TrialRecord(
            trial=self.n, stage=plan.index, stage_name=plan.name, kind=kind, goal=self.goal,
            x0=x0, xf_target=xf, h=h, h_stage=h_stage, xf=xf_got, error=error if scored else None,
            success=bool(success), feasible=feasible, reason=outcome.reason if not feasible else None,
            walk=walk, noise_seed=tuple(noise_seed), outcome=compact_outcome(outcome), aim=aim)
        if replayed:
            # decisions equal, values within the tolerance: then the log is the truth and the
            # episode goes on from exactly what was logged, on whatever machine replays it
            if record.line() != logged.line():
                self.replay_check.check(logged, as_logged(record))
            record = logged
            x0, xf, h, h_stage, xf_got = record.x0, record.xf_target, record.h, record.h_stage, record.xf
            aim = record.aim
            feasible, success = record.feasible, record.success
            error = record.error if record.error is not None else error
            if aim is None:
                executed = h_stage
            # the refits it led to: the log's hyper-parameters, optimised again only to check them
            self.stack.keep(logged.model, self._verify if self.replay_check.models else None)
        u = plan.input_of(x0, xf_got) if feasible else None
        if feasible:
            stored = self.stack.correction(plan.index, x0, xf, xf_got, h, h_stage, aim)
            if kind != "demo" and self._calibrates(plan):
                # the model's prediction of this kick before it is stored: a held-out check that costs no kick
                prediction = self.stack.predicted_outcome(plan.index, u, stored)
                if prediction is not None:
                    self.scores.setdefault(plan.index, []).append(miss_score(prediction, u[plan.n_x0:]))
            self.stack.store(plan.index, u, stored, trial=self.n, kind=kind, stage=plan.index, x0=x0, xf=xf_got)
            if kind == "demo" and plan.index == 0:
                self.demo_xf.append(xf_got)
        self.stack.observe(plan.index, kind, plan.input_of(x0, xf), u, h_stage,
                           error if math.isfinite(error) else None)
        # the model kept with the log: the hyper-parameters of the refits this trial led to (run now)
        refits = self.stack.fitted_state(plan.index)
        if replayed:
            self.replay_check.fitted_state(self.n, logged.model, refits)
        else:
            record = replace(record, model=tuple(refits) or None)
        self.n += 1
        self.stage_trials += 1
        self.last_error = error
        if not replayed and self.on_trial is not None:
            self.on_trial(record)
        return TrialResult(feasible, error, success, u, executed)

    @staticmethod
    def _calibrates(plan: StagePlan) -> bool:
        """Whether the stage's stop rule checks its model against its own kicks (``calibrate``)."""
        return getattr(plan.spec.stop, "calibrate", None) is not None

    # -- stages ------------------------------------------------------------
    def run_stage(self, plan: StagePlan) -> dict:
        self.plan, self.stage_trials, self.goal = plan, 0, 0
        spec = plan.spec
        info = {"name": plan.name, "status": "learned", "trials": 0, "demonstrations": 0, "goals": 0,
                "first_try_successes": 0, "goals_failed": 0, "limit_cycles": 0, "unreachable": 0, "reason": ""}
        self.stage_info = info      # what an interruption reports of this stage (its counts so far)
        for x0, xf, h, note in stage_demonstrations(self.regimen, plan, self.backend, self.h_space, self.rng,
                                                    self.stack.carries):
            if (why := self.stop_reason()) is not None:
                info.update(status="not_converged", reason=why)
                break
            try:
                self.trial("demo", x0, xf, h, walk={"note": note})
            except _Unreachable as u:   # a demonstration the backend would refuse is not run
                self.log_unreachable(u)
                info["unreachable"] += 1
                continue
            info["demonstrations"] += 1
        on_prior = plan.index == 0 and self.stack.carries
        if len(self.stack.memories[plan.index]) == 0 and not on_prior:
            if info["status"] == "learned":  # (a budget that stopped the demonstrations says so itself)
                info.update(status="not_converged", reason="no feasible demonstration: nothing to learn from")
        elif plan.index == 0:
            # on a prior without demonstrations of its own, 'demonstrated' is what the prior's were
            demo_xf = self.demo_xf or (carried_demonstrations(self.stack) if on_prior else [])
            try:
                self.demonstrated = bind_demonstrated(self.stack.plans, np.array(demo_xf))
            except ValueError as exc:
                info.update(status="not_converged", reason=str(exc))
        if spec.strategy in POLICY_SEARCHES:
            if info["status"] == "learned":
                self.policy_search(plan, info)
            info["trials"] = self.stage_trials
            return info
        loop = STRATEGIES[spec.strategy]
        streak = 0
        in_a_row = 0   # unreachable goals since the last goal that was kicked at
        scores = self.scores.setdefault(plan.index, [])   # (grown by trial(), read by the stop rule)
        while info["status"] == "learned" and not stage_learned(plan, self.stack, streak, info, self.probes, scores):
            if (why := self.stop_reason()) is not None:
                info.update(status="not_converged", reason=why)
                break
            if in_a_row >= MAX_IN_A_ROW:
                info.update(status="not_converged", reason=f"{in_a_row} goals in a row had no executable kick "
                                                           "predicted to reach them")
                break
            self.goal += 1
            info["goals"] += 1
            x0, xf = draw_goal(plan, self.stack, self.rng)
            try:
                first = self.trial("goal", x0, xf, self.predict(x0, xf), walk=None)
            except _Unreachable as u:   # out of reach for this x0: an answer, not a trial; the next goal
                self.log_unreachable(u)
                info["unreachable"] += 1
                in_a_row += 1
                continue
            in_a_row = 0
            if first.success:
                streak += 1
                info["first_try_successes"] += 1
                continue
            streak = 0
            budget = spec.goal_budget
            try:
                res = loop(self, x0, xf, budget=budget, first=first)
            except _Unreachable as u:   # practice found no executable kick near the goal: the goal is left
                self.log_unreachable(u)
                info["unreachable"] += 1
                info["goals_failed"] += 1
                continue
            if res.status == "limit_cycle":
                info["limit_cycles"] += 1
            if res.status == "stopped":
                info.update(status="not_converged", reason=res.reason)
            elif not res.success:
                info["goals_failed"] += 1
        info["trials"] = self.stage_trials
        return info


    def policy_search(self, plan: StagePlan, info: dict) -> None:
        """A policy-search stage after its demonstrations: ``strategy: creps``, ``batches`` batches of
        ``batch`` rollouts; ``strategy: gpreps``, ``rollouts`` rollouts (the learner's model refits
        and policy updates happen as it observes them).

        Each rollout draws a goal from the stage's conditions, then h from the
        policy at it (in that order, from the episode's generator), and runs it;
        the learner updates the policy as each batch fills. The stage is done
        when every batch has run.
        """
        learner = self.stack.learners[plan.index]
        spec = learner.spec
        gpreps = plan.spec.strategy == "gpreps"
        for j in range(spec.rollouts if gpreps else spec.batch * spec.batches):
            if (why := self.stop_reason()) is not None:
                info.update(status="not_converged", reason=why)
                break
            self.goal += 1
            info["goals"] += 1
            x0, xf = plan.draw_goal(self.rng)
            u = plan.input_of(x0, xf)
            y = learner.sample(u, self.rng)
            # a draw the backend would refuse is projected onto what it executes (toward the nearest stored kick)
            y, found = self.stack.project(plan.index, u, y, self.stack.stage_check(plan.index, x0, xf))
            try:
                if not found["feasible"]:
                    raise _Unreachable("rollout", x0, xf, "no_feasible_kick",
                                       self.stack.kick(plan.index, x0, xf, self.stack.stage_vector(plan.index, y))[0])
                r = self.trial("rollout", x0, xf, self.stack.stage_vector(plan.index, y),
                               walk={"phase": "gpreps", "rollout": j} if gpreps else
                               {"phase": "creps", "batch": j // spec.batch, "rollout": j % spec.batch})
            except _Unreachable as e:
                self.log_unreachable(e)
                info["unreachable"] += 1
                continue
            info["first_try_successes"] += int(r.success)
        info["updates"] = learner.updates


def train_episode(regimen: Regimen, backend: Backend, seed: np.random.SeedSequence, *,
                  on_trial: Callable[[TrialRecord], None] | None = None, replay: Sequence[TrialRecord] = (),
                  should_stop: Callable[[], bool] | None = None,
                  prior: TrainedModel | None = None, replay_check: ReplayComparator | None = None,
                  rerun: bool = False, episode_dir=None) -> EpisodeResult:
    """Train one episode of ``regimen`` on ``backend`` from an empty memory, or on a prior model.

    Parameters
    ----------
    regimen : Regimen
    backend : Backend
        Set up for the regimen's task.
    seed : numpy.random.SeedSequence
        Drives every decision of the episode (goals, practice draws, perturbations)
        and the per-trial measurement-noise generators.
    on_trial : callable, optional
        Called with each new trial's :class:`~kickctl.record.TrialRecord` (not for replayed ones).
    replay : sequence of TrialRecord (or parsed log lines)
        Records of a previous, interrupted execution of the same episode: each is
        re-derived, checked by ``replay_check`` and then used as logged; a mismatch
        raises :class:`~kickctl.record.ReplayMismatch` naming the trial and field.
    should_stop : callable, optional
        Polled before every new trial; True interrupts the episode.
    prior : TrainedModel or CarriedExperiences, optional
        What another run's episode (its task and h space this one's) learned. A
        model: the first stage (LWR) learns where to aim it (:class:`StageStack
        <kickctl.learning.stages.StageStack>`), later stages correct its kick as
        usual. Its trials (:class:`~kickctl.learning.stages.CarriedExperiences`):
        the first stage's Gaussian process takes them as experiences of another
        world. Either way the first stage runs no demonstrations of its own, and a
        ``demonstrated`` condition is bound to the other run's demonstrations'
        outcomes.
    replay_check : ReplayComparator, optional
        How a replayed trial is checked (default: the task's and parameter space's
        ranges at :data:`~kickctl.record.REPLAY_TOLERANCE`).
    rerun : bool
        Run each replayed trial on the backend again and check its outcome against the
        logged one too (the golden tests); by default the logged outcome is served.
    episode_dir : path, optional
        The episode's folder in its run: where an RL or ES peer (``learner: {kind: sb3 | cmaes}``,
        whose episode :func:`kickctl.training.rl.train_peer_episode` drives) keeps its checkpoints.
    """
    if regimen.learner.kind in RL_KINDS:
        from kickctl.training.rl import train_peer_episode

        return train_peer_episode(regimen, backend, seed, on_trial=on_trial, replay=replay, should_stop=should_stop,
                                  episode_dir=episode_dir, replay_check=replay_check, prior=prior)
    t0 = time.perf_counter()
    ep = _Episode(regimen, backend, seed, on_trial, replay, should_stop, prior, replay_check, rerun)
    stages: list[dict] = []
    status = "completed"
    try:
        for plan in ep.stack.plans:
            info = ep.run_stage(plan)
            stages.append(info)
            if info["status"] != "learned":
                status = "not_converged"
                # Out of budget, or the first stage has nothing to give the later ones their
                # absolute base (no feasible demonstration): the episode ends here.
                if ep.n >= regimen.budget or len(ep.stack.memories[0]) == 0:
                    break
    except Interrupted:
        status = "interrupted"
        if ep.plan is not None and (not stages or stages[-1]["name"] != ep.plan.name):
            info = getattr(ep, "stage_info", None)
            info = dict(info) if info is not None and info.get("name") == ep.plan.name else {"name": ep.plan.name}
            info.update(status="interrupted", trials=ep.stage_trials)   # the demonstrations it ran are counted
            stages.append(info)
    converged = status == "completed" and all(s["status"] == "learned" for s in stages)
    return EpisodeResult(
        status=status, converged=converged, trials_total=ep.n,
        trials_by_stage={s["name"]: s["trials"] for s in stages},
        demonstrations=sum(s.get("demonstrations", 0) for s in stages),
        demonstrations_by_stage={s["name"]: s.get("demonstrations", 0) for s in stages},
        stages=stages, wall_time=time.perf_counter() - t0,
        model=TrainedModel(regimen, ep.task, ep.h_space, ep.stack))
