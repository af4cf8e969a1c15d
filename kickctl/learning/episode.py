"""One training episode: demonstrations, then the stages in order, each until it shows prowess.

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
confidence: :meth:`_Episode.model_sure`).
A failure resets the streak and the stage practises at that goal with its
strategy (zero-beat, stochastic or directed-random) until it succeeds or a
budget runs out, then draws the next goal. A ``strategy: creps`` stage instead
runs batches of rollouts ("rollout" trials), each at a fresh goal with h drawn
from its policy, which is updated after each batch
(:class:`~kickctl.learning.learners.CREPSLearner`), until its batches are done; a
``strategy: gpreps`` stage likewise runs its rollouts, its policy improved on a learned
model's artificial rollouts (:class:`~kickctl.learning.learners.GPREPSLearner`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from kickctl.backends.base import Backend, ParameterSpace, TrialOutcome
from kickctl.learning.design import most_informative, predicted_error, predicted_success
from kickctl.learning.loops import STRATEGIES, TrialResult
from kickctl.learning.stages import StagePlan, StageStack, bind_demonstrated, make_plans
from kickctl.record import ReplayComparator, ReplayMismatch, TrialRecord, as_logged, as_records, record_floats
from kickctl.regimen.schema import POLICY_SEARCHES, BackendDemos, PerturbDemos, Regimen
from kickctl.stopping import StopRequested
from kickctl.tasks import Task, task_of

__all__ = ["compact_outcome", "record_floats", "train_episode", "EpisodeResult", "TrainedModel",
           "plan_demonstrations", "ResumeMismatch", "ReplayMismatch"]



#: seed of the probe conditions of ``stop: predicted-error`` (with the stage's index): the same probes in
#: every episode, and none drawn from the episode's generator
PROBE_SEED = 20260

#: the name resume has always caught (a replayed trial that is not the logged one)
ResumeMismatch = ReplayMismatch


def compact_outcome(outcome: TrialOutcome) -> dict[str, Any]:
    """The outcome as a record, without large arrays (trajectories stay out of the log)."""
    rec = outcome.to_record()
    rec["info"] = {k: v for k, v in rec["info"].items()
                   if not isinstance(v, list) or len(v) <= 16}
    return rec


# ---------------------------------------------------------------------------
# demonstrations
# ---------------------------------------------------------------------------

def _demo_spec(regimen: Regimen, i: int, h_dim: int):
    spec = regimen.demonstrations_for(i)
    if spec is None:
        n_own = len(regimen.stages[i].h) or h_dim
        spec = BackendDemos(source="backend") if i == 0 else PerturbDemos(perturb=n_own + 2, scale=0.03)
    return spec


def _stage_demos(regimen: Regimen, plan: StagePlan, backend: Backend, h_space: ParameterSpace,
                 rng: np.random.Generator, prior: bool = False) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, str]]:
    """The stage's demonstrations as (x0, xf_target, h_stage, note); h_stage absolute for stage 0.
    On a ``prior`` the first stage has none: it aims the prior's kicks, which are its demonstrations."""
    out = []
    if prior and plan.index == 0:
        return out
    spec = _demo_spec(regimen, plan.index, h_space.dim)
    if isinstance(spec, BackendDemos):
        demos = backend.demonstrations()
        if spec.count is not None:
            demos = demos[: spec.count]
        if plan.index > 0:
            raise ValueError(f"stage {plan.name!r}: backend demonstrations give absolute kicks; "
                             "a later stage needs 'perturb' demonstrations or an explicit list")
        for d in demos:
            out.append((np.array(d.x0, float), plan.default_target(), np.array(d.h, float), d.note or "backend"))
    elif isinstance(spec, PerturbDemos):
        span = h_space.high - h_space.low
        if isinstance(spec.scale, dict):
            std = np.array([spec.scale.get(n, 0.0) for n in h_space.names], float)
        else:
            std = spec.scale * span
        own = np.zeros(h_space.dim, bool)
        own[[h_space.names.index(n) for n in (plan.spec.h or h_space.names) if n in h_space.names]] = True
        std = np.where(own, std, 0.0)
        centre = np.array(h_space.nominal, float) if plan.index == 0 else np.zeros(h_space.dim)
        for j in range(spec.perturb):
            x0, xf = plan.draw_goal(rng)
            h = centre if j == 0 else centre + std * rng.standard_normal(h_space.dim)
            out.append((x0, xf, h, "nominal" if j == 0 else f"perturbation {j}"))
    else:  # explicit list
        for d in spec:
            out.append((np.array(d.x0, float), plan.default_target(), np.array(d.h, float), "explicit"))
    return out


def plan_demonstrations(regimen: Regimen, backend: Backend, seed: np.random.SeedSequence):
    """Every (stage index, x0, absolute h) of the first stage's demonstrations, exactly as the
    episode will send them first.

    A later stage's demonstrations are corrections on top of the stages learned
    before it, and their conditions are drawn after those stages' practice, so
    they cannot be known before the episode runs; a backend with a safety
    envelope checks them when they are sent, like every other trial.
    """
    task = task_of(regimen)
    plans = make_plans(regimen, task)
    learn_ss, _ = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key).spawn(2)
    rng = np.random.default_rng(learn_ss)
    return [(0, x0, h) for x0, _xf, h, _note in _stage_demos(regimen, plans[0], backend, backend.h_space, rng)]


def demonstrated_outcomes(model: "TrainedModel") -> list[np.ndarray]:
    """The full xf of the feasible first-stage demonstrations ``model`` learned from."""
    mem = model.stack.memories[0]
    return [np.array(mem.meta(r).xf, float) for r in range(len(mem))
            if mem.meta(r).kind == "demo" and mem.meta(r).xf is not None]


def carried_demonstrations(stack: StageStack) -> list[np.ndarray]:
    """The full xf of the first-stage demonstrations of the run a stack starts from (``--init-from``):
    those the prior model learned from, or those among the carried experiences; none for a stack
    trained from scratch."""
    if stack.prior is not None:
        return demonstrated_outcomes(stack.prior)
    if stack.source is not None:
        return list(stack.source.demonstrated)
    return []


# ---------------------------------------------------------------------------
# the trained model
# ---------------------------------------------------------------------------

class TrainedModel:
    """The frozen stack of stage learners: maps (x0, wanted xf) to h."""

    def __init__(self, regimen: Regimen, task: Task, h_space: ParameterSpace,
                 stack: StageStack | None = None, prior: "TrainedModel | None" = None):
        self.regimen, self.task, self.h_space = regimen, task, h_space
        self.stack = stack if stack is not None else StageStack(make_plans(regimen, task), h_space, prior)

    @property
    def plans(self) -> list[StagePlan]:
        return self.stack.plans

    @classmethod
    def from_records(cls, regimen: Regimen, task: Task, h_space: ParameterSpace,
                     records: Iterable[TrialRecord], prior: "TrainedModel | None" = None) -> "TrainedModel":
        """Rebuild the memories and learners from a trial log's records;
        ``prior``: the model the episode was trained on (``train_episode``'s).

        The conditions ``demonstrated`` are bound to the mean outcome of the
        first stage's feasible demonstrations among ``records`` (else the prior's).
        """
        model = cls(regimen, task, h_space, prior=prior)
        records = as_records(records)
        demo_xf = [r.xf for r in records if r.kind == "demo" and r.stage == 0 and r.feasible]
        if not demo_xf:
            demo_xf = carried_demonstrations(model.stack)
        if demo_xf:
            bind_demonstrated(model.stack.plans, np.array(demo_xf))
        model.extend(records)
        return model

    def extend(self, records: Iterable[TrialRecord]) -> None:
        """Learn from further trial records, in log order, as the episode did: each feasible one
        stored in its stage's memory, every one shown to its stage's learner."""
        for rec in as_records(records):
            i = rec.stage
            plan = self.stack.plans[i]
            u = plan.input_of(rec.x0, rec.xf) if rec.feasible else None
            if u is not None:
                stored = self.stack.correction(i, rec.x0, rec.xf_target, rec.xf, rec.h, rec.h_stage, rec.aim)
                self.stack.store(i, u, stored, trial=rec.trial, kind=rec.kind, stage=i, x0=rec.x0, xf=rec.xf)
            self.stack.observe(i, rec.kind, plan.input_of(rec.x0, rec.xf_target), u, rec.h_stage, rec.error)

    @property
    def usable(self) -> bool:
        """Whether the model can kick: it starts from another run (``--init-from``), or its first stage
        (absolute trajectories) has experiences."""
        return self.stack.carries or len(self.stack.memories[0]) > 0

    def full_target(self, target: dict[str, float] | Sequence[float]) -> np.ndarray:
        """Full xf vector: given components, the rest from the last stage's conditions (centres)."""
        xf = self.plans[-1].default_target()
        if isinstance(target, dict):
            for name, v in target.items():
                xf[self.task.xf_names.index(name)] = float(v)
        else:
            t = np.asarray(target, float)
            xf = np.where(np.isfinite(t), t, xf)
        return xf

    def predict(self, x0, target) -> np.ndarray:
        """Trajectory parameters for initial conditions ``x0`` and a wanted outcome.

        ``target`` maps xf component names to wanted values (e.g. ``{"y": 0.5, "z": 1.2}``), or is
        a full xf vector with NaN for components left to the stages' conditions.
        """
        xf = self.full_target(target)
        n = len(self.plans)
        h = self.stack.base(n, np.asarray(x0, float), xf)
        return self.h_space.clip(h)


# ---------------------------------------------------------------------------
# the episode
# ---------------------------------------------------------------------------

@dataclass
class EpisodeResult:
    status: str  # "completed" | "not_converged" | "interrupted"
    converged: bool
    trials_total: int
    trials_by_stage: dict[str, int]
    demonstrations: int
    stages: list[dict]
    wall_time: float
    model: TrainedModel
    demonstrations_by_stage: dict[str, int] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "converged": self.converged,
            "trials_total": self.trials_total,
            "trials_by_stage": self.trials_by_stage,
            "demonstrations": self.demonstrations,
            "demonstrations_by_stage": self.demonstrations_by_stage,
            "stages": self.stages,
            "wall_time": self.wall_time,
        }


class _Interrupted(Exception):
    pass


class _Episode:
    """State of one running episode; also the loops' :class:`~kickctl.learning.loops.Practice`."""

    def __init__(self, regimen, backend, seed, on_trial, replay, progress, should_stop, prior,
                 replay_check=None, rerun=False):
        self.regimen, self.backend = regimen, backend
        self.task = task_of(regimen)
        if backend.task.name != self.task.name:
            raise ValueError(f"backend is set up for task {backend.task.name!r}, regimen wants {self.task.name!r}")
        self.h_space = backend.h_space
        self.stack = StageStack(make_plans(regimen, self.task), self.h_space, prior)
        learn_ss, noise_ss = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key).spawn(2)
        self.rng = np.random.default_rng(learn_ss)
        self.noise_words = [int(w) for w in noise_ss.generate_state(2)]
        self.on_trial, self.progress, self.should_stop = on_trial, progress, should_stop
        self.replay = as_records(replay)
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

    # -- Practice protocol -------------------------------------------------
    def predict(self, x0, xf) -> np.ndarray:
        return self.stack.stage_output(self.plan.index, x0, xf)[0]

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
            raise _Interrupted()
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
        noise_seed = self.noise_words + [self.n]
        replayed = self.n < len(self.replay)
        if replayed:
            logged = self.replay[self.n]
            if self.rerun:  # the outcome too is checked: the logged trial run again
                outcome = self.backend.trial(logged.x0, logged.h, np.random.default_rng(list(logged.noise_seed)))
            else:
                outcome = logged.trial_outcome()
        else:
            if self.should_stop is not None and self.should_stop():
                raise _Interrupted()
            try:
                outcome = self.backend.trial(x0, h, np.random.default_rng(noise_seed))
            except StopRequested:       # a signal while the backend waited (a hardware cell)
                raise _Interrupted() from None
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
        u = plan.input_of(x0, xf_got) if feasible else None
        if feasible:
            self.stack.store(plan.index, u, self.stack.correction(plan.index, x0, xf, xf_got, h, h_stage, aim),
                             trial=self.n, kind=kind, stage=plan.index, x0=x0, xf=xf_got)
            if kind == "demo" and plan.index == 0:
                self.demo_xf.append(xf_got)
        self.stack.observe(plan.index, kind, plan.input_of(x0, xf), u, h_stage,
                           error if math.isfinite(error) else None)
        self.n += 1
        self.stage_trials += 1
        self.last_error = error
        if not replayed and self.on_trial is not None:
            self.on_trial(record)
        if self.progress is not None:
            self.progress({"stage": plan.index, "stage_name": plan.name, "trials": self.n,
                           "stage_trials": self.stage_trials, "error": record.error, "kind": kind,
                           "success": success, "replayed": replayed})
        return TrialResult(feasible, error, success, u, executed)

    def draw_goal(self, plan: StagePlan) -> tuple[np.ndarray, np.ndarray]:
        """A fresh goal for the stage (see ``StageSpec.goal_sampling``)."""
        if plan.spec.goal_sampling == "uniform":
            return plan.draw_goal(self.rng)
        k = plan.spec.goal_candidates
        if plan.spec.goal_sampling == "informative":
            candidates = [plan.draw_goal(self.rng) for _ in range(k)]
            if self.stack.predicts_outcomes(plan.index):
                # a forward model: its uncertainty about the outcome of the kick it would send, among the
                # goals it predicts it can reach (within the tolerance): a predicted miss is not information
                infos = self.stack.stage_predictions(plan.index, candidates)
                errors = [float(np.linalg.norm(i["std"])) if i else math.inf for i in infos]
                inside = [bool(i) and i["residual"] < plan.spec.tolerance for i in infos]
                return candidates[most_informative(errors, inside)]
            errors, inside = [], []
            for x0, xf in candidates:
                out, info = self.stack.stage_output(plan.index, x0, xf)
                h = self.stack.trajectory(plan.index, x0, xf, out)[0]
                errors.append(predicted_error(info))
                inside.append(bool(np.all((h >= self.h_space.low) & (h <= self.h_space.high))))
            return candidates[most_informative(errors, inside)]
        mem = self.stack.memories[plan.index]
        candidates = [plan.draw_goal(self.rng) for _ in range(k)]
        if len(mem) == 0:  # a stage on a prior, before its first feasible trial: every one is as far
            return candidates[0]
        gaps = [mem.nearest(plan.input_of(x0, xf), 1)[0][0] for x0, xf in candidates]
        return candidates[int(np.argmax(gaps))]

    # -- stages ------------------------------------------------------------
    def run_stage(self, plan: StagePlan) -> dict:
        self.plan, self.stage_trials, self.goal = plan, 0, 0
        spec = plan.spec
        info = {"name": plan.name, "status": "learned", "trials": 0, "demonstrations": 0, "goals": 0,
                "first_try_successes": 0, "goals_failed": 0, "limit_cycles": 0, "reason": ""}
        self.stage_info = info      # what an interruption reports of this stage (its counts so far)
        for x0, xf, h, note in _stage_demos(self.regimen, plan, self.backend, self.h_space, self.rng,
                                            self.stack.carries):
            if (why := self.stop_reason()) is not None:
                info.update(status="not_converged", reason=why)
                break
            self.trial("demo", x0, xf, h, walk={"note": note})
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
        while info["status"] == "learned" and not self.stage_learned(plan, streak, info):
            if (why := self.stop_reason()) is not None:
                info.update(status="not_converged", reason=why)
                break
            self.goal += 1
            info["goals"] += 1
            x0, xf = self.draw_goal(plan)
            first = self.trial("goal", x0, xf, self.predict(x0, xf), walk=None)
            if first.success:
                streak += 1
                info["first_try_successes"] += 1
                continue
            streak = 0
            budget = spec.goal_budget
            res = loop(self, x0, xf, budget=budget, first=first)
            if res.status == "limit_cycle":
                info["limit_cycles"] += 1
            if res.status == "stopped":
                info.update(status="not_converged", reason=res.reason)
            elif not res.success:
                info["goals_failed"] += 1
        info["trials"] = self.stage_trials
        return info


    def stage_learned(self, plan: StagePlan, streak: int, info: dict) -> bool:
        """Whether the stage is learned before its next fresh goal, by its ``stop`` rule: ``prowess``
        first-attempt successes in a row, or (``predicted-error``) the model's own predicted outcome
        error at the stage's probe conditions (:meth:`model_sure`)."""
        rule = plan.spec.stop
        if rule.kind == "prowess":
            return streak >= plan.spec.prowess
        goals = info["goals"]
        if goals < rule.min_goals or (goals - rule.min_goals) % rule.every:
            return False
        return self.model_sure(plan, rule, info)

    def model_sure(self, plan: StagePlan, rule, info: dict) -> bool:
        """``stop: predicted-error``: the model's predicted success rate over the stage's probe conditions
        is at least ``rule.confidence``.

        At each probe goal the model predicts the probability that the kick it
        would send lands within ``rule.at`` (the stage's tolerance by default):
        :func:`~kickctl.learning.design.predicted_success`, its predictive
        distribution of the outcome (latent uncertainty plus fitted noise). The
        mean over the probes is its predicted success rate over the stage's
        conditions, what the evaluation's success rate measures. The probes are
        ``rule.probes`` goals drawn from the stage's conditions by a generator
        of their own (:data:`PROBE_SEED`, the stage's index), so they are the
        same in every episode and draw nothing from the episode's generator;
        the predictions are one batched solve of the current model, a pure
        function of the memory, so a replay re-derives the same decision.
        ``info["stop"]`` keeps the checks made and the last predicted rate."""
        probes = self.probes.get(plan.index)
        if probes is None:
            rng = np.random.default_rng([PROBE_SEED, plan.index])
            probes = self.probes[plan.index] = [plan.draw_goal(rng) for _ in range(rule.probes)]
        at = plan.spec.tolerance if rule.at == "tolerance" else float(rule.at)
        infos = self.stack.stage_predictions(plan.index, probes)
        rates = [predicted_success(i, xf[plan.xf_idx], at) if i else 0.0 for i, (_, xf) in zip(infos, probes)]
        rate = float(np.mean(rates))
        stop = info.setdefault("stop", {"kind": rule.kind, "checks": 0})
        stop.update(checks=stop["checks"] + 1, predicted_success=rate, at=at,
                    median_predicted_error=float(np.median([predicted_error(i) if i else math.inf for i in infos])))
        return rate >= rule.confidence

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
            y = learner.sample(plan.input_of(x0, xf), self.rng)
            r = self.trial("rollout", x0, xf, self.stack.stage_vector(plan.index, y),
                           walk={"phase": "gpreps", "rollout": j} if gpreps else
                           {"phase": "creps", "batch": j // spec.batch, "rollout": j % spec.batch})
            info["first_try_successes"] += int(r.success)
        info["updates"] = learner.updates


def train_episode(regimen: Regimen, backend: Backend, seed: np.random.SeedSequence, *,
                  on_trial: Callable[[TrialRecord], None] | None = None, replay: Sequence[TrialRecord] = (),
                  progress: Callable[[dict], None] | None = None,
                  should_stop: Callable[[], bool] | None = None,
                  prior: TrainedModel | None = None, replay_check: ReplayComparator | None = None,
                  rerun: bool = False) -> EpisodeResult:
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
    progress : callable, optional
        Called after every trial with a small dict for display.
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
    """
    t0 = time.perf_counter()
    ep = _Episode(regimen, backend, seed, on_trial, replay, progress, should_stop, prior, replay_check, rerun)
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
    except _Interrupted:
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
