"""The deep-RL and evolution-strategy peers as their libraries publish them (the ``rl`` extra).

Nothing here knows of robots or runs: an agent sees a normalised context ``s`` in ``[-1, 1]^d``
and answers an action ``a`` in ``[-1, 1]^p`` (:class:`~kickctl.gym.world.KickCodec` maps them to
and from physical units; :mod:`kickctl.training.rl` drives the agents through an episode).

* :func:`make_sb3`: a Stable-Baselines3 agent (SAC, TD3 or PPO) of a
  :class:`~kickctl.regimen.schema.SB3Spec`, its hyper-parameters :data:`SB3_DEFAULTS` where the
  spec leaves them out; :func:`load_sb3_policy` reads back a policy :meth:`save`'d by
  ``agent.policy.save``.
* :class:`ContextualCMAES`: CMA-ES (``cma``) over the weights ``W`` of a contextual policy
  ``a = clip(W phi(s), -1, 1)``, the C-CMA-ES form (Abdolmaleki et al., "Contextual covariance
  matrix adaptation evolutionary strategies", IJCAI 2017, without its context-dependent mean
  update): a contextual task asks for a kick for every context, so what is searched is a policy
  over contexts, not one ``h``. The policy is affine in the context (``phi(s) = (1, s)``) by
  default: the paper's local models and C-REPS' policy are affine too, it has few weights (20
  for the rolling task), and a quadratic ``phi`` is the option for more. Each candidate's fitness
  is the mean error of a batch of kicks at fresh contexts.

torch, Stable-Baselines3 and cma are imported only when an agent is made (:data:`RL_EXTRA`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from kickctl.learning.features import design_matrix

__all__ = ["RL_EXTRA", "SB3_DEFAULTS", "make_sb3", "load_sb3_policy", "sb3_unit", "ContextualCMAES",
           "policy_actions"]

#: The optional extra that holds Stable-Baselines3, cma, Gymnasium and torch.
RL_EXTRA = "rl"

#: Each algorithm's hyper-parameters where the spec leaves them out: the RL Zoo's defaults for
#: continuous control (``hyperparams/{sac,td3,ppo}.yml``, its MuJoCo entries: SAC lr 3e-4, batch 256,
#: 1e6 buffer, net [256, 256], ent_coef auto; TD3 lr 1e-3, batch 256, net [400, 300], Gaussian noise
#: 0.1; PPO lr 3e-4, n_steps 2048, batch 64, 10 epochs, net [64, 64]), which are SB3's own but for
#: two things: ``learning_starts`` is 100 here (the Zoo's 10000 would spend a fifth of a 50,000-kick
#: budget at random) and ``train_freq`` 1 with 1 gradient step, SB3's defaults.
SB3_DEFAULTS: dict[str, dict[str, Any]] = {
    "sac": {"learning_rate": 3e-4, "batch_size": 256, "buffer_size": 1_000_000, "learning_starts": 100,
            "train_freq": 1, "gradient_steps": 1, "tau": 0.005, "ent_coef": "auto", "net_arch": (256, 256)},
    "td3": {"learning_rate": 1e-3, "batch_size": 256, "buffer_size": 1_000_000, "learning_starts": 100,
            "train_freq": 1, "gradient_steps": 1, "tau": 0.005, "action_noise": 0.1, "net_arch": (400, 300)},
    "ppo": {"learning_rate": 3e-4, "batch_size": 64, "n_steps": 2048, "n_epochs": 10, "clip_range": 0.2,
            "net_arch": (64, 64)},
}


def _settings(spec) -> dict[str, Any]:
    """The spec's hyper-parameters, its algorithm's defaults where it leaves them out."""
    out = dict(SB3_DEFAULTS[spec.algo])
    for name in out:
        value = getattr(spec, name)
        if value is not None:
            out[name] = value
    return out


def sb3_unit(spec) -> int:
    """Kicks between two updates of the agent's policy: ``train_freq`` (SAC, TD3) or ``n_steps`` (PPO).
    The policy after t kicks is the one after the last multiple of it at or below t."""
    s = _settings(spec)
    return int(s["n_steps"] if spec.algo == "ppo" else s["train_freq"])


def make_sb3(spec, env, seed: int):
    """A Stable-Baselines3 agent of ``spec`` (:class:`~kickctl.regimen.schema.SB3Spec`) on ``env``.

    Parameters
    ----------
    spec : SB3Spec
    env : gymnasium.Env
        Its action space ``Box(-1, 1)``.
    seed : int
        SB3's ``seed``: Python's, numpy's and torch's global generators and the action space's
        (which SB3's random exploration and replay sampling draw from).
    """
    import torch
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise

    torch.set_num_threads(1)
    s = _settings(spec)
    arch = list(s.pop("net_arch"))
    common = {"learning_rate": float(s.pop("learning_rate")), "batch_size": int(s.pop("batch_size")),
              "seed": int(seed), "device": "cpu", "verbose": 0}
    if spec.algo == "ppo":
        return PPO("MlpPolicy", env, n_steps=int(s["n_steps"]), n_epochs=int(s["n_epochs"]),
                   clip_range=float(s["clip_range"]), policy_kwargs={"net_arch": {"pi": arch, "vf": arch}}, **common)
    off = {"buffer_size": int(s["buffer_size"]), "learning_starts": int(s["learning_starts"]),
           "train_freq": int(s["train_freq"]), "gradient_steps": int(s["gradient_steps"]), "tau": float(s["tau"]),
           "policy_kwargs": {"net_arch": arch}}
    if spec.algo == "sac":
        return SAC("MlpPolicy", env, ent_coef=s["ent_coef"], **off, **common)
    p = env.action_space.shape[0]
    noise = NormalActionNoise(np.zeros(p), float(s["action_noise"]) * np.ones(p)) if s["action_noise"] > 0 else None
    return TD3("MlpPolicy", env, action_noise=noise, **off, **common)


def load_sb3_policy(algo: str, path):
    """The policy ``agent.policy.save(path)`` wrote, on the CPU (a callable of :meth:`predict`)."""
    import torch

    torch.set_num_threads(1)
    if algo == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy as cls
    elif algo == "sac":
        from stable_baselines3.sac.policies import SACPolicy as cls
    else:
        from stable_baselines3.td3.policies import TD3Policy as cls
    return cls.load(str(path), device="cpu")


def policy_actions(W, features: str, S) -> np.ndarray:
    """The actions ``clip(W phi(s), -1, 1)`` of the contextual policy ``W`` (shape (p, n_features)) at
    contexts ``S`` (shape (m, d)): shape (m, p). ``features``: ``affine`` or ``quadratic``."""
    W = np.asarray(W, float)
    S = np.atleast_2d(np.asarray(S, float))
    Phi = design_matrix(S, np.zeros(S.shape[1]), 1 if features == "affine" else 2)
    return np.clip(Phi @ W.T, -1.0, 1.0)


class _Randn:
    """``randn(*shape)`` from a numpy Generator, for cma's ``randn`` option (picklable)."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def __call__(self, *shape):
        return self.rng.standard_normal(shape)


class ContextualCMAES:
    """CMA-ES over the weights of the contextual policy ``a = clip(W phi(s), -1, 1)``.

    ``W`` has one row per action component and one column per feature of ``phi(s)``: ``(1, s)``
    (``affine``) or ``(1, s, s_i s_j for i <= j)`` (``quadratic``). The search starts at ``W0``:
    the action ``a0`` for every context (its first column), no gain. :meth:`ask` gives a
    generation's candidates, :meth:`tell` their fitnesses (to minimise); :attr:`mean` is the
    distribution's mean, the policy the search believes best. Every random number is drawn from
    ``rng`` (cma's ``randn`` option), so a pickled instance continues bit for bit.

    Parameters
    ----------
    d : int
        Dimension of the normalised context.
    a0 : ndarray, shape (p,)
        The initial policy's action (in ``[-1, 1]``).
    features : {"affine", "quadratic"}
    sigma0 : float
        Initial step size.
    popsize : int or None
        Candidates per generation (None: cma's default).
    rng : numpy.random.Generator
    """

    def __init__(self, d: int, a0, features: str, sigma0: float, popsize: int | None, rng: np.random.Generator):
        import cma

        self.d, self.features, self.degree = int(d), features, 1 if features == "affine" else 2
        a0 = np.asarray(a0, float)
        self.shape = (a0.size, design_matrix(np.zeros((1, self.d)), np.zeros(self.d), self.degree).shape[1])
        W0 = np.zeros(self.shape)
        W0[:, 0] = a0
        opts = {"randn": _Randn(rng), "seed": float("nan"), "verbose": -9, "verb_disp": 0, "verb_log": 0,
                "verb_filenameprefix": "", "tolfun": 0, "tolfunhist": 0, "tolx": 0, "tolstagnation": 10 ** 9}
        if popsize is not None:
            opts["popsize"] = int(popsize)
        self.es = cma.CMAEvolutionStrategy(W0.ravel(), float(sigma0), opts)
        self.generations = 0

    @property
    def popsize(self) -> int:
        return int(self.es.popsize)

    def act(self, W, S) -> np.ndarray:
        """The actions of policy ``W`` (flat or shaped) at contexts ``S``: shape (m, p), in ``[-1, 1]``
        (:func:`policy_actions`)."""
        return policy_actions(np.asarray(W, float).reshape(self.shape), self.features, S)

    @property
    def mean(self) -> np.ndarray:
        """The search distribution's mean ``W`` (shape (p, n_features))."""
        return np.asarray(self.es.mean, float).reshape(self.shape).copy()

    def ask(self) -> list[np.ndarray]:
        """A generation's candidate weights (flat)."""
        return [np.asarray(x, float) for x in self.es.ask()]

    def tell(self, candidates, fitness) -> None:
        """The generation's fitnesses (mean errors, lower is better)."""
        self.es.tell(candidates, [float(f) for f in fitness])
        self.generations += 1
