"""Every kicking task as a Gymnasium environment, on any backend.

``import kickctl`` (or ``import kickctl.gym``) registers the ids of :data:`ENVIRONMENTS`, then::

    import gymnasium as gym
    import kickctl

    env = gym.make("kickctl/RollingKick-v0", backend="pybullet")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

One kick per episode; the environments' class docstrings (:mod:`kickctl.gym.envs`) are their
specifications. What they kick in and how they encode a kick (:mod:`kickctl.gym.world`) does not
depend on Gymnasium, for learner adapters.

Importing this package stays cheap: it imports neither Gymnasium nor numpy. When Gymnasium is
already imported the ids are registered at once; otherwise when it is first imported (a one-shot
import hook on ``sys.meta_path``), so that ``import kickctl`` costs nothing to a program that never
uses Gymnasium. :func:`register_environments` registers them explicitly (it is idempotent).
"""

from __future__ import annotations

import sys

__all__ = ["ENVIRONMENTS", "register_environments"]

#: Environment id -> entry point (``module:Class``), loaded by ``gymnasium.make`` on first use.
ENVIRONMENTS: dict[str, str] = {
    "kickctl/StandKick-v0": "kickctl.gym.envs:StandKickEnv",
    "kickctl/RollingKick-v0": "kickctl.gym.envs:RollingKickEnv",
    "kickctl/Rolling5D-v0": "kickctl.gym.envs:Rolling5DEnv",
    "kickctl/Rolling6D-v0": "kickctl.gym.envs:Rolling6DEnv",
    "kickctl/StandKickGoal-v0": "kickctl.gym.envs:StandKickGoalEnv",
    "kickctl/RollingKickGoal-v0": "kickctl.gym.envs:RollingKickGoalEnv",
    "kickctl/Rolling5DGoal-v0": "kickctl.gym.envs:Rolling5DGoalEnv",
    "kickctl/Rolling6DGoal-v0": "kickctl.gym.envs:Rolling6DGoalEnv",
}


def register_environments() -> None:
    """Register the ids of :data:`ENVIRONMENTS` with Gymnasium (those not registered yet).

    No ``max_episode_steps``: an episode is one kick and ends ``terminated``; a time limit of one
    step would mark it ``truncated`` too.
    """
    import gymnasium

    for env_id, entry_point in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)


class _RegisterWhenImported:
    """A one-shot ``sys.meta_path`` finder: lets Gymnasium's own import run, then registers."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)
        from importlib.util import find_spec

        spec = find_spec(fullname)     # the real finders' spec (this one is gone)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            register_environments()

        spec.loader.exec_module = exec_module
        return spec


if "gymnasium" in sys.modules:
    register_environments()
elif not any(isinstance(f, _RegisterWhenImported) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterWhenImported())
