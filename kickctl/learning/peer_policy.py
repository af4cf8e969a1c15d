"""A deep-RL or evolution-strategy peer's policy after t trials, from its checkpoints.

A peer (``learner: {kind: sb3 | cmaes}``, :mod:`kickctl.training.rl`) keeps its deterministic policy
at the trial counts of a schedule under its episode's folder, ``policies/tNNNNNN.zip`` (SB3) or
``.json`` (CMA-ES's mean W). :func:`peer_model` loads "the model after t trials", the latest
checkpoint at or below t, as a model the evaluation kicks with. It reads files and maps contexts to
``h``; it knows nothing of a backend or a run.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Callable

import numpy as np

from kickctl.learning.codec import KickCodec
from kickctl.learning.stages import full_target, make_plans

__all__ = ["POLICY_FILE", "policy_checkpoints", "PeerModel", "peer_model"]

#: a policy checkpoint's file name: the trials it was saved after, and the format
POLICY_FILE = re.compile(r"^t(\d+)\.(zip|json)$")


def policy_checkpoints(episode_dir: Path | str) -> dict[int, Path]:
    """``{trials: file}`` of the policy checkpoints under ``episode_dir/policies``."""
    folder = Path(episode_dir) / "policies"
    out = {}
    if folder.is_dir():
        for p in folder.iterdir():
            m = POLICY_FILE.match(p.name)
            if m:
                out[int(m.group(1))] = p
    return dict(sorted(out.items()))




class PeerModel:
    """A peer's deterministic policy as a model the evaluation kicks with (:func:`kickctl.evaluation.evaluate_model`).

    ``policy_at``: the trial count of the checkpoint it was loaded from.
    """

    usable = True

    def __init__(self, regimen, task, h_space, act: Callable[[np.ndarray], np.ndarray], policy_at: int):
        self.regimen, self.task, self.h_space = regimen, task, h_space
        self.plans = make_plans(regimen, task)
        self.codec = KickCodec(task, h_space, regimen.evaluation.margin)
        self.iyz = np.array(task.xf_index(("y", "z")), dtype=int)
        self.act, self.policy_at = act, int(policy_at)

    def full_target(self, target) -> np.ndarray:
        """Full xf vector: given components, the rest from the stage's conditions (centres)."""
        return full_target(self.plans[-1], self.task, target)

    def predict(self, x0, target) -> np.ndarray:
        """The policy's h for initial conditions ``x0`` and the wanted crossing ``target``."""
        xf = self.full_target(target)
        obs = self.codec.observation(np.asarray(x0, float), xf[self.iyz])
        return self.h_space.clip(self.codec.h(self.act(obs[None, :])[0]))

    def predict_all(self, conditions) -> list[np.ndarray]:
        """:meth:`predict` for every ``(x0, (y, z))`` of ``conditions`` in one batch of the policy."""
        if not conditions:
            return []
        obs = np.array([self.codec.observation(np.asarray(x0, float), np.asarray(g, float)) for x0, g in conditions])
        return [self.h_space.clip(self.codec.h(a)) for a in self.act(obs)]


def peer_model(regimen, task, h_space, episode_dir: Path | str, trials: int | None = None) -> PeerModel | None:
    """The model after ``trials`` trials (default: the last checkpoint): the policy of the latest
    checkpoint at or below it (its ``policy_at``); None if the episode has none."""
    found = {t: p for t, p in policy_checkpoints(episode_dir).items() if trials is None or t <= trials}
    if not found:
        return None
    at = max(found)
    path = found[at]
    if path.suffix == ".json":
        from kickctl.learning.rl import policy_actions

        data = json.loads(path.read_text())
        W, features = np.array(data["W"], float), data["features"]
        return PeerModel(regimen, task, h_space, lambda S: policy_actions(W, features, S), at)
    from kickctl.learning.rl import load_sb3_policy

    policy = load_sb3_policy(regimen.learner.algo, path)
    return PeerModel(regimen, task, h_space,
                     lambda S: np.asarray(policy.predict(np.asarray(S, np.float32), deterministic=True)[0], float), at)
