"""An episode of a deep-RL or evolution-strategy peer: ``learner: {kind: sb3 | cmaes}`` (the ``rl`` extra).

:func:`train_peer_episode` is what :func:`~kickctl.training.episode.train_episode` runs for a regimen
whose learner is a peer (:data:`~kickctl.regimen.schema.RL_KINDS`). The agent learns online from its
own kicks on the run's backend, one kick a trial:

* Trial ``n``'s context, x0 and the goal point, is drawn from the regimen's one stage's conditions
  with ``default_rng(context words + [n])``, its measurement noise from ``default_rng(noise words +
  [n])`` (both word lists from the episode's SeedSequence): a pure function of ``n``, whoever asks.
  The agent sees it normalised (:class:`~kickctl.learning.codec.KickCodec`, over the x0 ranges and the
  goal mouth less the evaluation margin) and answers an action in ``[-1, 1]``, which the codec turns
  into ``h``. The reward is minus the evaluation's error (a miss scores the miss error).
* Every kick is a ``rollout`` trial in ``trials.jsonl`` (its ``walk`` says which agent, and for
  CMA-ES which generation, candidate and kick). The episode budget is the number of kicks; the
  agent runs no demonstrations, and the stage's goal-loop fields (prowess, walk step, ...) do not
  apply (its conditions, xf and tolerance do).
* SB3 (:func:`kickctl.learning.rl.make_sb3`) runs its own ``learn()``, as published (exploration,
  ``learning_starts``, updates), on a one-step environment whose ``step`` is the logged kick, in
  chunks of whole update periods (``train_freq`` or PPO's ``n_steps``, :func:`~kickctl.learning.rl.
  sb3_unit`) that end at the checkpoints; with a constant learning rate a chunked ``learn()`` is the
  uninterrupted one. SB3 seeds Python's, numpy's and torch's global generators and the action
  space's from one integer drawn from the episode's SeedSequence (SB3 draws from the global ones:
  replay sampling, PPO's minibatches, TD3's noise); the replay buffer holds at most the budget's
  transitions (``min(buffer_size, budget)``: one that never fills samples as a bigger one would).
* CMA-ES (:class:`~kickctl.learning.rl.ContextualCMAES`) starts at the backend's nominal kick for
  every context; each candidate's fitness is the mean error of ``kicks_per_candidate`` consecutive
  kicks; its random numbers come from a Generator of the episode's SeedSequence.

Checkpoints, under the episode's folder
---------------------------------------
``policies/tNNNNNN.zip`` (SB3: ``policy.save``) or ``policies/tNNNNNN.json`` (CMA-ES: the mean
``W``) is the agent's deterministic policy after ``NNNNNN`` trials, at 0 (the initial policy), at
:data:`POLICY_SCHEDULE`'s counts below the budget (an SB3 count rounded down to a whole update
period: the policy does not change in between, so it *is* the policy after the scheduled count), and
at the last trial (a resumed episode's SB3 checkpoints have the uninterrupted one's weights; the
zip's pickled constructor arguments may differ in bytes). :func:`peer_model` rebuilds "the model after t trials" from the latest checkpoint
at or below t (``policy_at`` in an evaluation says which). ``agent.pkl`` is the agent's full state
(SB3: the model with its optimisers, the replay buffer and the generators' states; CMA-ES: the
pickled search), saved every ``state_every`` trials (on an SB3 update period's boundary, a CMA-ES
generation's).

Resume
------
A stopped episode (a signal, a killed process) resumes from ``agent.pkl``: the agent is reloaded at
its trial count and the logged trials after it are replayed, the agent answering again, its answer
checked against the log (:class:`~kickctl.record.ReplayComparator`) and the logged outcome served
(no kick is made again), so that it reaches the state it had; then it goes on. A stop is seen
before a kick, inside SB3's step, where the agent's state is mid-update: nothing is saved then, and
the trials since the last ``agent.pkl`` are replayed. Guaranteed: on the machine that logged them,
the resumed episode is bit for bit the uninterrupted one (tested). On another machine torch's
rounding may change the agent's answers in the last bits; they are checked within the replay
tolerance, the logged trials stay what the episode learned from (their outcomes served), and the
agent's own networks learn from its recomputed actions, so its later trials may differ from what an
uninterrupted run there would do. The logged trials are authoritative.
"""

from __future__ import annotations

import io
import json
import math
import pickle
import random
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from kickctl.backends.contract import Backend
from kickctl.learning.codec import KickCodec
from kickctl.learning.peer_policy import peer_model
from kickctl.learning.stages import make_plans
from kickctl.record import ReplayComparator, TrialRecord, as_logged, as_records, compact_outcome
from kickctl.runs import write_text_atomic
from kickctl.tasks import task_of
from kickctl.training.kick import Interrupted, kick
from kickctl.training.result import EpisodeResult

__all__ = ["POLICY_SCHEDULE", "train_peer_episode"]

#: Trial counts at which the agent's policy is checkpointed (besides 0 and the last trial): the
#: learning curves' geometric schedule.
POLICY_SCHEDULE = (10, 25, 50, 100, 250, 500, 1000, 2500, 5000, 10000, 25000, 50000)



class _BudgetSpent(Exception):
    pass


class _Kicker:
    """The episode's trials: trial ``n``'s context, its kick (or its logged outcome) and its record."""

    def __init__(self, regimen, backend, seed, on_trial, replay, should_stop, replay_check):
        self.regimen, self.backend = regimen, backend
        self.task = task_of(regimen)
        self.plan = make_plans(regimen, self.task)[0]
        self.codec = KickCodec(self.task, backend.h_space, regimen.evaluation.margin)
        self.iyz = np.array(self.task.xf_index(("y", "z")), dtype=int)
        ctx_ss, noise_ss, agent_ss = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key).spawn(3)
        self.context_words = [int(w) for w in ctx_ss.generate_state(2)]
        self.noise_words = [int(w) for w in noise_ss.generate_state(2)]
        self.agent_seed = agent_ss
        self.on_trial, self.should_stop = on_trial, should_stop
        self.replay = as_records(replay)
        self.replay_check = replay_check or ReplayComparator.of(self.task, backend.h_space)
        self.budget = regimen.budget
        self.n = 0
        self.successes = 0

    def context(self, n: int):
        """Trial ``n``'s ``(x0, xf target, observation)``."""
        x0, xf = self.plan.draw_goal(np.random.default_rng(self.context_words + [int(n)]))
        return x0, xf, self.codec.observation(x0, xf[self.iyz])

    def kick(self, action, walk: dict) -> float:
        """Trial ``n``: the kick ``action`` asks for at trial ``n``'s context; its reward (minus the
        evaluation's error)."""
        n = self.n
        if n >= self.budget:
            raise _BudgetSpent()
        x0, xf, _ = self.context(n)
        h = self.codec.h(action)
        noise_seed = self.noise_words + [n]
        replayed = n < len(self.replay)
        logged = self.replay[n] if replayed else None
        outcome = kick(self.backend, x0, h, noise_seed, logged=logged, should_stop=self.should_stop)
        plan = self.plan
        feasible = bool(outcome.feasible) and bool(np.all(np.isfinite(outcome.xf[plan.xf_idx])))
        error = plan.error(outcome.xf, xf) if feasible else None
        success = error is not None and error < plan.spec.tolerance
        record = TrialRecord(
            trial=n, stage=0, stage_name=plan.name, kind="rollout", goal=n + 1, x0=x0, xf_target=xf, h=h,
            h_stage=h, xf=outcome.xf, error=error, success=bool(success), feasible=feasible,
            reason=None if feasible else outcome.reason, walk=walk, noise_seed=tuple(noise_seed),
            outcome=compact_outcome(outcome))
        if replayed:
            if record.line() != logged.line():
                self.replay_check.check(logged, as_logged(record))
            record = logged
        elif self.on_trial is not None:
            self.on_trial(record)
        self.n += 1
        self.successes += int(record.success)
        return -float(outcome.score(self.task, xf[self.iyz])[1])


# ---------------------------------------------------------------------------
# checkpoints
# ---------------------------------------------------------------------------

def _policy_points(budget: int, unit: int) -> set[int]:
    return {0, budget} | {(t // unit) * unit for t in POLICY_SCHEDULE if t < budget}


def _state_points(budget: int, every: int) -> set[int]:
    return set(range(every, budget, every))


def _atomic_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, data)


def _load_state(episode_dir: Path, logged: int) -> dict | None:
    """The agent's last full state, if it is at or below the ``logged`` trials (else None: start over)."""
    path = episode_dir / "agent.pkl"
    if not path.exists():
        return None
    with open(path, "rb") as f:
        state = pickle.load(f)
    return state if state["trials"] <= logged else None


def _global_rngs() -> dict:
    import torch

    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}


def _set_global_rngs(states: dict) -> None:
    import torch

    random.setstate(states["python"])
    np.random.set_state(states["numpy"])
    torch.set_rng_state(states["torch"])


# ---------------------------------------------------------------------------
# SB3
# ---------------------------------------------------------------------------

def _peer_env(kicker: _Kicker, algo: str):
    """The one-step environment SB3 learns on, vectorised (``DummyVecEnv``: no ``Monitor``, whose
    reset-before-step rule a resumed agent, mid-stream, would break): its ``step`` is the episode's
    next trial."""
    import gymnasium as gym
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import DummyVecEnv

    class PeerKickEnv(gym.Env):
        metadata = {"render_modes": []}

        def __init__(self):
            self.observation_space = spaces.Box(-1.0, 1.0, (len(kicker.codec.context_names),), np.float32)
            self.action_space = spaces.Box(-1.0, 1.0, (kicker.codec.h_space.dim,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return kicker.context(kicker.n)[2], {}

        def step(self, action):
            obs = kicker.context(kicker.n)[2]
            reward = kicker.kick(action, {"phase": "sb3", "algo": algo})
            return obs, reward, True, False, {}

    env = PeerKickEnv()
    return DummyVecEnv([lambda: env])


def _drive_sb3(kicker: _Kicker, spec, episode_dir: Path) -> None:
    from stable_baselines3 import PPO, SAC, TD3

    from kickctl.learning.rl import SB3_DEFAULTS, make_sb3, sb3_unit

    if spec.algo != "ppo" and (spec.buffer_size or SB3_DEFAULTS[spec.algo]["buffer_size"]) > kicker.budget:
        spec = spec.model_copy(update={"buffer_size": kicker.budget})   # never full: samples as a bigger one
    cls = {"sac": SAC, "td3": TD3, "ppo": PPO}[spec.algo]
    env = _peer_env(kicker, spec.algo)
    unit = sb3_unit(spec)
    state = _load_state(episode_dir, len(kicker.replay))
    if state is not None:
        model = cls.load(io.BytesIO(state["model"]), env=env, device="cpu", force_reset=False)
        if state["buffer"] is not None:
            model.load_replay_buffer(io.BytesIO(state["buffer"]))
        _set_global_rngs(state["rngs"])
        model.action_space.np_random.bit_generator.state = state["action_space"]
        kicker.n = state["trials"]
    else:
        model = make_sb3(spec, env, int(kicker.agent_seed.generate_state(1)[0] % 2 ** 31))
    budget = kicker.budget
    policies = _policy_points(budget, unit)
    states = _state_points(budget, unit * math.ceil(spec.state_every / unit))
    if kicker.n == 0:
        _save_sb3_policy(model, episode_dir, 0)
    for stop in sorted(policies | states):
        if stop <= kicker.n:
            continue
        try:
            model.learn(stop - kicker.n, reset_num_timesteps=False)
        except _BudgetSpent:   # the budget ended inside an update period: the policy is the last update's
            pass
        if stop in policies:
            _save_sb3_policy(model, episode_dir, stop)
        if stop in states:
            model_bytes, buffer = io.BytesIO(), None
            model.save(model_bytes)
            if spec.algo != "ppo":
                buffer = io.BytesIO()
                model.save_replay_buffer(buffer)
                buffer = buffer.getvalue()
            _atomic_bytes(episode_dir / "agent.pkl", pickle.dumps({
                "trials": kicker.n, "model": model_bytes.getvalue(), "buffer": buffer, "rngs": _global_rngs(),
                "action_space": model.action_space.np_random.bit_generator.state}))


def _save_sb3_policy(model, episode_dir: Path, trials: int) -> None:
    path = episode_dir / "policies" / f"t{trials:06d}.zip"
    if path.exists():   # written before a stop: the logged run's, kept
        return
    buf = io.BytesIO()
    model.policy.save(buf)
    _atomic_bytes(path, buf.getvalue())


# ---------------------------------------------------------------------------
# CMA-ES
# ---------------------------------------------------------------------------

def _save_cmaes_policy(search, episode_dir: Path, trials: int) -> None:
    path = episode_dir / "policies" / f"t{trials:06d}.json"
    if path.exists():
        return
    _atomic_bytes(path, json.dumps({"trials": trials, "features": search.features, "d": search.d,
                                    "W": search.mean.tolist(), "generations": search.generations}).encode())


def _drive_cmaes(kicker: _Kicker, spec, episode_dir: Path) -> None:
    from kickctl.learning.rl import ContextualCMAES

    state = _load_state(episode_dir, len(kicker.replay))
    codec = kicker.codec
    if state is not None:
        search = pickle.loads(state["search"])
        kicker.n = state["trials"]
    else:
        search = ContextualCMAES(len(codec.context_names), codec.action(codec.h_space.nominal), spec.features,
                                 spec.sigma0, spec.popsize, np.random.default_rng(kicker.agent_seed))
    budget, k = kicker.budget, spec.kicks_per_candidate
    policies = _policy_points(budget, 1)
    saved_state = kicker.n
    if kicker.n == 0:
        _save_cmaes_policy(search, episode_dir, 0)
    while kicker.n < budget:
        if kicker.n - saved_state >= spec.state_every:
            saved_state = kicker.n
            _atomic_bytes(episode_dir / "agent.pkl", pickle.dumps({"trials": kicker.n, "search": pickle.dumps(search)}))
        candidates = search.ask()
        fitness, complete = [], True
        for i, W in enumerate(candidates):
            errors = []
            for j in range(k):
                if kicker.n >= budget:
                    complete = False
                    break
                obs = kicker.context(kicker.n)[2]
                errors.append(-kicker.kick(search.act(W, obs)[0], {"phase": "cmaes", "generation": search.generations,
                                                                    "candidate": i, "kick": j}))
                if kicker.n in policies and not (i == len(candidates) - 1 and j == k - 1):
                    _save_cmaes_policy(search, episode_dir, kicker.n)
            if not complete:
                break
            fitness.append(float(np.mean(errors)))
        if not complete:   # the budget ended inside a generation: the policy is the last one told
            break
        search.tell(candidates, fitness)
        if kicker.n in policies:
            _save_cmaes_policy(search, episode_dir, kicker.n)
    if kicker.n == budget:
        _save_cmaes_policy(search, episode_dir, kicker.n)


# ---------------------------------------------------------------------------
# the episode
# ---------------------------------------------------------------------------

def train_peer_episode(regimen, backend: Backend, seed: np.random.SeedSequence, *,
                       on_trial: Callable[[TrialRecord], None] | None = None, replay: Sequence = (),
                       should_stop: Callable[[], bool] | None = None, episode_dir: Path | str | None = None,
                       replay_check: ReplayComparator | None = None, prior=None):
    """Train (or resume) one episode of a peer; :func:`~kickctl.training.episode.train_episode`'s
    parameters and result (its ``model`` the final :class:`~kickctl.learning.peer_policy.PeerModel`, None if interrupted).

    ``episode_dir`` is the episode's folder, where its checkpoints are kept (see the module's
    docstring); a peer needs one.
    """
    if episode_dir is None:
        raise ValueError(f"learner kind {regimen.learner.kind!r} keeps its policies in the run's episode folder: "
                         "run it with the serial or process executor (not Ray)")
    if prior is not None:
        raise ValueError(f"learner kind {regimen.learner.kind!r} learns from its own kicks: --init-from does not apply")
    episode_dir = Path(episode_dir)
    t0 = time.perf_counter()
    kicker = _Kicker(regimen, backend, seed, on_trial, replay, should_stop, replay_check)
    status = "completed"
    try:
        if regimen.learner.kind == "sb3":
            _drive_sb3(kicker, regimen.learner, episode_dir)
        else:
            _drive_cmaes(kicker, regimen.learner, episode_dir)
    except Interrupted:
        status = "interrupted"
    name = kicker.plan.name
    stage = {"name": name, "status": "learned" if status == "completed" else "interrupted", "trials": kicker.n,
             "demonstrations": 0, "goals": kicker.n, "first_try_successes": kicker.successes,
             "reason": f"the agent's budget of {kicker.budget} kicks spent" if status == "completed" else ""}
    model = peer_model(regimen, kicker.task, backend.h_space, episode_dir) if status == "completed" else None
    return EpisodeResult(status=status, converged=status == "completed", trials_total=kicker.n,
                         trials_by_stage={name: kicker.n}, demonstrations=0, demonstrations_by_stage={name: 0},
                         stages=[stage], wall_time=time.perf_counter() - t0, model=model)


# ---------------------------------------------------------------------------
# the model after t trials
# ---------------------------------------------------------------------------

