"""The Gymnasium environments: one kick per episode, on any backend, for every task.

:class:`KickEnv` is the flat form (a ``Box`` observation), :class:`GoalKickEnv` the
goal-conditioned form (a ``Dict`` observation and a vectorised :meth:`GoalKickEnv.compute_reward`,
for hindsight experience replay). One subclass of each per task gives the environment of an id
of :data:`kickctl.gym.ENVIRONMENTS`; its class docstring is its specification.
"""

from __future__ import annotations

from copy import deepcopy
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from kickctl.gym.world import KickWorld
from kickctl.record import record_floats

__all__ = ["KickEnv", "GoalKickEnv", "StandKickEnv", "RollingKickEnv", "Rolling5DEnv", "Rolling6DEnv",
           "StandKickGoalEnv", "RollingKickGoalEnv", "Rolling5DGoalEnv", "Rolling6DGoalEnv"]

_ACTIONS = """
    ## Action space

    ``Box(-1, 1, (n,), float32)``: the backend's trajectory parameters ``h``, each mapped affinely
    from its range to ``[-1, 1]`` (:meth:`KickCodec.h <kickctl.gym.world.KickCodec.h>`;
    ``env.unwrapped.world.backend.h_space`` names them). An action outside ``[-1, 1]`` asks for an
    ``h`` outside the parameter space: nothing is executed and the kick is a miss
    (``reason`` ``"out_of_range"``). Per backend:

    ========== ======= ============================================================
    backend    task    h
    ========== ======= ============================================================
    analytic   rolling timing, swing_speed, yaw, loft (n = 4)
    analytic   stand   impact_height, swing_speed, yaw, loft (n = 4)
    pybullet   rolling timing, yaw, loft, speed, duration (n = 5)
    pybullet   stand   yaw, loft, speed, duration (n = 4)
    hardware   stand   its trajectory generator's (PyBullet's by default: n = 4)
    ========== ======= ============================================================
"""

_COMMON = """
    ## Rewards

    Minus the task's error (m; a goal-conditioned environment's reward is its ``compute_reward``, which
    equals it to rounding), as the evaluation scores a kick
    (:meth:`TrialOutcome.score <kickctl.backends.contract.TrialOutcome.score>`): the distance in the goal
    plane between the ball's crossing and the goal point; a kick that is not feasible (the foot missed
    the ball, the ball never reached the goal plane, the trajectory was refused or out of range) is
    scored with the distance from the goal point to the goal mouth's farthest corner.

    ## Starting state

    :meth:`reset` draws a context uniformly: each x0 component over its range and the goal point over
    the goal mouth, at least ``margin`` inside its edges, from the environment's ``np_random`` (seeded
    by ``reset(seed=...)``). ``reset(options={"context": {"x0": [...], "goal": [y, z]}})`` (or a pair
    ``(x0, goal)``, in physical units) poses a context instead and draws nothing: an evaluation's
    conditions, for instance. Measurement noise, where the backend models it (``backend_options``:
    ``noise`` for the analytic backend, ``tracker_noise`` for PyBullet's stand scene), is drawn from
    ``np_random`` as well, so that the same seed, context and action give the same outcome.

    ## Episode end

    One kick per episode: every :meth:`step` returns ``terminated=True, truncated=False``; call
    :meth:`reset` before the next kick. The ids are registered without a time limit.

    ## Information

    :meth:`reset`'s ``info`` has the context in physical units (``x0``, ``goal``). :meth:`step`'s
    adds ``h`` (the trajectory parameters executed), ``xf`` (the final conditions vx, vy, vz, y, z,
    as the trial log records them: ``None`` for a value that does not exist), ``error`` (m),
    ``feasible``, ``reason`` (why not feasible, else ``None``), ``in_goal``, ``success`` (feasible and
    ``error < tolerance``) and ``is_success`` (the same, under the name Stable-Baselines3 logs).

    ## Arguments

    Keyword arguments of ``gymnasium.make`` (:meth:`KickWorld.build <kickctl.gym.world.KickWorld.build>`):

    * ``backend``: ``"analytic"``, ``"pybullet"`` or ``"hardware"`` (default: the regimen's, else
      ``"pybullet"``, as for a regimen that names none), or a backend already built for the task
      (which the environment then does not close).
    * ``backend_options``: the backend's options; ``bridge``: the hardware bridge's address
      (``tcp://HOST:PORT``).
    * ``regimen``: a regimen file (or a loaded regimen) of the task, whose goal geometry, x0 ranges,
      backend and options, evaluation margin and success tolerance are the defaults of the others.
    * ``goal``: the goal moved or resized (``{"distance", "width", "height"}``, m); ``ranges``: x0
      ranges narrowed (``{component: (low, high)}``).
    * ``tolerance``: success tolerance (m; default the regimen's evaluation tolerance, else its last
      stage's, else 0.3 for the rolling tasks and 0.1 for the stand task); ``margin``: goal points
      this far (m) inside the mouth (default the regimen's evaluation margin, else 0).

    ``gymnasium.make_vec(id, n, vectorization_mode="async", ...)`` builds the backend in each worker
    process (PyBullet: a client per process); with one-step episodes pass
    ``vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}`` so that every
    step kicks (the default next-step autoreset spends every other step on a reset).
"""

_GOAL = """
    ## Observation space

    ``Dict`` of

    * ``observation``: ``Box(-1, 1, (len(x0),), float32)``, the x0 components normalised as the
      flat environment's (the stand task has none: shape ``(0,)``);
    * ``desired_goal``: ``Box(low, high, (3,), float64)``: the goal point ``(y, z)`` (m) and 1;
    * ``achieved_goal``: the same space: after a feasible kick its crossing ``(y, z)`` (m) and 1;
      after a miss, and before the kick, ``(0, 0, 0)``. The third component says that a crossing
      exists, so that :meth:`compute_reward` scores a miss as the evaluation does.

    ``low`` and ``high`` are the goal mouth widened by one goal width on either side and raised to
    three goal heights: ``y`` in ``[-1.5 width, 1.5 width]``, ``z`` in ``[0, 3 height]``, the third
    component in ``[0, 1]``. A crossing outside them is reported clipped to them (its error, over a
    goal width, is in ``info["error"]`` exactly).

    ## Goal-conditioned reward

    The step's reward is :meth:`compute_reward` of the observation's achieved and desired goal:
    minus the distance between the two points, or, where the achieved goal's third component is 0
    (a miss), minus the distance from the desired point to the goal mouth's farthest corner. For a
    crossing inside the bounds it equals minus the evaluation's error (``info["error"]``, see
    Rewards below) to rounding, exactly for a miss.
"""


def _spec(*sections: str):
    """Append the shared sections to a class's docstring (so that each one is its whole spec)."""
    def deco(cls):
        cls.__doc__ = (cls.__doc__ or "").rstrip() + "\n" + "".join(sections)
        return cls
    return deco


@_spec(_ACTIONS, _COMMON)
class KickEnv(gym.Env):
    """A kicking task as a one-step Gymnasium environment (the base of the tasks' environments).

    ## Description

    A robot kicks a ball into a goal (:mod:`kickctl.tasks`), in the world of a kickctl backend.
    Each episode is one kick: the agent sees the initial conditions ``x0`` and the goal point it
    must hit, and answers with the kick's trajectory parameters ``h``.

    ## Observation space

    ``Box(-1, 1, (len(x0) + 2,), float32)``: the context, each component mapped affinely from its
    range to ``[-1, 1]`` (:meth:`KickCodec.observation <kickctl.gym.world.KickCodec.observation>`):
    the task's x0 components, then the goal point's ``y`` and ``z`` over the goal mouth (less the
    margin). A range narrowed to one value maps to 0. ``info["x0"]`` and ``info["goal"]`` hold the
    context in physical units.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    #: the task of :data:`kickctl.tasks.TASKS` that the environment kicks for
    task_name: ClassVar[str] = "rolling"

    def __init__(self, **settings: Any):
        self.world = KickWorld.build(self.task_name, **settings)
        codec = self.world.codec
        self.observation_space = self._observation_space()
        self.action_space = spaces.Box(-1.0, 1.0, (codec.h_space.dim,), np.float32)
        self._x0: np.ndarray | None = None
        self._goal: np.ndarray | None = None
        self._obs = None     # the episode's observation before its kick

    def _observation_space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (len(self.world.codec.context_names),), np.float32)

    def _observation(self, achieved: np.ndarray | None = None):
        return self.world.codec.observation(self._x0, self._goal)

    # -- the Gymnasium API -----------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode: a context drawn, or posed by ``options={"context": ...}``."""
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"context"}
        if unknown:
            raise ValueError(f"reset options are {{'context': ...}}; got {sorted(options)}")
        if options.get("context") is not None:
            self._x0, self._goal = self.world.codec.check_context(options["context"])
        else:
            self._x0, self._goal = self.world.codec.draw(self.np_random)
        self._obs = self._observation()
        return deepcopy(self._obs), {"x0": self._x0.copy(), "goal": self._goal.copy()}

    def step(self, action):
        """Kick once; the episode ends (``terminated=True``)."""
        if self._x0 is None:
            raise RuntimeError("call reset() before step(): an episode is one kick")
        world = self.world
        h = world.codec.h(action)
        outcome, feasible, error, success = world.kick(self._x0, self._goal, h, self.np_random)
        info = {"x0": self._x0.copy(), "goal": self._goal.copy(), "h": h, "xf": record_floats(outcome.xf),
                "error": error, "feasible": feasible, "reason": None if feasible else outcome.reason,
                "in_goal": bool(outcome.in_goal), "success": success, "is_success": success}
        achieved = self._achieved(outcome, feasible)
        obs = self._obs if achieved is None else self._observation(achieved)   # the context is as it was
        reward = self._reward(obs, error, info)
        self._x0 = self._goal = self._obs = None
        return obs, reward, True, False, info

    def _achieved(self, outcome, feasible: bool) -> np.ndarray | None:
        return None

    def _reward(self, obs, error: float, info: dict) -> float:
        return -error

    def close(self) -> None:
        world = getattr(self, "world", None)
        if world is not None:
            world.close()
            self.world = None


@_spec(_GOAL, _ACTIONS, _COMMON)
class GoalKickEnv(KickEnv):
    """A kicking task as a goal-conditioned one-step environment (for hindsight experience replay).

    ## Description

    As :class:`KickEnv`, with the goal point apart from the rest of the context, as
    Gymnasium-Robotics' goal-conditioned environments have it, and a :meth:`compute_reward` that
    scores any achieved goal against any desired goal.
    """

    def _observation_space(self) -> spaces.Space:
        codec, g = self.world.codec, self.world.task.goal
        box = spaces.Box(np.array([-1.5 * g.width, 0.0, 0.0]), np.array([1.5 * g.width, 3.0 * g.height, 1.0]),
                         (3,), np.float64)
        self._goal_low, self._goal_high = box.low.copy(), box.high.copy()
        return spaces.Dict({"observation": spaces.Box(-1.0, 1.0, (codec.n_x0,), np.float32),
                            "achieved_goal": box, "desired_goal": box})

    def _observation(self, achieved: np.ndarray | None = None):
        n = self.world.codec.n_x0
        return {"observation": self.world.codec.observation(self._x0, self._goal)[:n],
                "achieved_goal": np.zeros(3) if achieved is None else achieved,
                "desired_goal": np.array([self._goal[0], self._goal[1], 1.0])}

    def _achieved(self, outcome, feasible: bool) -> np.ndarray:
        if not feasible:
            return np.zeros(3)
        iy, iz = self.world.task.xf_index(("y", "z"))
        xf = outcome.xf
        return np.clip(np.array([xf[iy], xf[iz], 1.0]), self._goal_low, self._goal_high)

    def _reward(self, obs, error: float, info: dict) -> float:
        return float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """Minus the error of each achieved goal against its desired goal (see the class docstring).

        Parameters
        ----------
        achieved_goal, desired_goal : array_like, shape (..., 3)
            Goals as the observation has them.
        info : ignored
            (the Gymnasium-Robotics signature; a batch passes an array of infos).

        Returns
        -------
        ndarray, shape (...)
        """
        a = np.asarray(achieved_goal, dtype=float)
        d = np.asarray(desired_goal, dtype=float)
        hit = np.hypot(a[..., 0] - d[..., 0], a[..., 1] - d[..., 1])
        miss = np.asarray(self.world.task.miss_error(d[..., :2]))
        return -np.where(a[..., 2] > 0.5, hit, miss)


@_spec(_ACTIONS, _COMMON)
class StandKickEnv(KickEnv):
    """``kickctl/StandKick-v0``: a ball resting on a stand kicked into a 2 m x 1 m goal 3 m away.

    ## Description

    The paper's hardware trial (task ``stand``): the ball lies on a stand in front of the foot, the
    goal mouth is 2 m wide and 1 m high, its plane 3 m from the kick spot (a regimen's ``goal`` may
    move or resize it). There are no initial conditions to vary: only the goal point changes.

    ## Observation space

    ``Box(-1, 1, (2,), float32)``: the goal point ``y`` (m, over ``[-1, 1]``) and ``z`` (m, over
    ``[0, 1]``), normalised to ``[-1, 1]`` over the goal mouth less the margin.
    """

    task_name = "stand"


@_spec(_ACTIONS, _COMMON)
class RollingKickEnv(KickEnv):
    """``kickctl/RollingKick-v0``: a rolling ball kicked into a FIFA goal 9 m away (the 4-D task).

    ## Description

    Task ``rolling``: a ball rolled along the ground at 1-4 m/s from a 90 degree arc is kicked into
    a 7.32 m x 2.44 m goal whose plane is 9 m from the kick spot.

    ## Observation space

    ``Box(-1, 1, (4,), float32)``, each normalised to ``[-1, 1]`` over its range: ``speed`` (m/s,
    ``[1, 4]``), ``angle`` (rad, ``[-pi/4, pi/4]``, the ball's direction of travel from +y toward
    -x), the goal point ``y`` (m, ``[-3.66, 3.66]``) and ``z`` (m, ``[0, 2.44]``), less the margin.
    """

    task_name = "rolling"


@_spec(_ACTIONS, _COMMON)
class Rolling5DEnv(KickEnv):
    """``kickctl/Rolling5D-v0``: the rolling task with the goal 6-12 m away, drawn per kick (5-D).

    ## Description

    Task ``rolling-5d``: the rolling task with the goal plane's distance from the kick spot an
    initial condition of its own.

    ## Observation space

    ``Box(-1, 1, (5,), float32)``, each normalised to ``[-1, 1]`` over its range: ``speed`` (m/s,
    ``[1, 4]``), ``angle`` (rad, ``[-pi/4, pi/4]``), ``distance`` (m, ``[6, 12]``), the goal point
    ``y`` (m, ``[-3.66, 3.66]``) and ``z`` (m, ``[0, 2.44]``), less the margin.
    """

    task_name = "rolling-5d"


@_spec(_ACTIONS, _COMMON)
class Rolling6DEnv(KickEnv):
    """``kickctl/Rolling6D-v0``: the 5-D rolling task with the kick spot drawn along the ball's path (6-D).

    ## Description

    Task ``rolling-6d``: ``rolling-5d`` with the robot taking the ball up to 0.5 m either side of
    the reference kick spot along its path, which moves the goal in the kicker's frame (crossings
    are reported in the world frame).

    ## Observation space

    ``Box(-1, 1, (6,), float32)``, each normalised to ``[-1, 1]`` over its range: ``speed`` (m/s,
    ``[1, 4]``), ``angle`` (rad, ``[-pi/4, pi/4]``), ``distance`` (m, ``[6, 12]``), ``spot`` (m,
    ``[-0.5, 0.5]``), the goal point ``y`` (m, ``[-3.66, 3.66]``) and ``z`` (m, ``[0, 2.44]``), less
    the margin.
    """

    task_name = "rolling-6d"


@_spec(_GOAL, _ACTIONS, _COMMON)
class StandKickGoalEnv(GoalKickEnv):
    """``kickctl/StandKickGoal-v0``: :class:`StandKickEnv` goal-conditioned.

    ``observation`` has shape ``(0,)`` (the stand task has no initial conditions to vary); the goal
    bounds are ``y`` in ``[-3, 3]`` m and ``z`` in ``[0, 3]`` m.
    """

    task_name = "stand"


@_spec(_GOAL, _ACTIONS, _COMMON)
class RollingKickGoalEnv(GoalKickEnv):
    """``kickctl/RollingKickGoal-v0``: :class:`RollingKickEnv` goal-conditioned.

    ``observation`` is ``speed``, ``angle`` normalised; the goal bounds are ``y`` in
    ``[-10.98, 10.98]`` m and ``z`` in ``[0, 7.32]`` m.
    """

    task_name = "rolling"


@_spec(_GOAL, _ACTIONS, _COMMON)
class Rolling5DGoalEnv(GoalKickEnv):
    """``kickctl/Rolling5DGoal-v0``: :class:`Rolling5DEnv` goal-conditioned.

    ``observation`` is ``speed``, ``angle``, ``distance`` normalised; the goal bounds are ``y`` in
    ``[-10.98, 10.98]`` m and ``z`` in ``[0, 7.32]`` m.
    """

    task_name = "rolling-5d"


@_spec(_GOAL, _ACTIONS, _COMMON)
class Rolling6DGoalEnv(GoalKickEnv):
    """``kickctl/Rolling6DGoal-v0``: :class:`Rolling6DEnv` goal-conditioned.

    ``observation`` is ``speed``, ``angle``, ``distance``, ``spot`` normalised; the goal bounds are
    ``y`` in ``[-10.98, 10.98]`` m and ``z`` in ``[0, 7.32]`` m.
    """

    task_name = "rolling-6d"
