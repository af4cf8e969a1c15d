"""The Gymnasium environments (kickctl.gym), checked by suites others wrote and against kickctl's own worlds.

* Gymnasium's and Stable-Baselines3's environment checkers pass on every registered id, on the analytic
  and the PyBullet backend, and on the hardware backend over an emulated bridge on loopback (the stand
  task: the only one a cell can kick). Each PyBullet scene is built once for the module and handed to
  the environments built (a backend given built is used as it is and not closed).
* The same seed, context and action give the outcome that ``kickctl train``'s backend gives for the same
  x0, h and noise generator, bit for bit (measurement noise on), through one environment, through the
  vector environments (each async worker builds its own PyBullet client) and through the bridge.
* Rewards are minus the evaluation's error: a miss scored by the farthest corner of the goal mouth
  (closed forms here), a kick by its goal-plane distance; the goal-conditioned form's compute_reward
  agrees with the step's reward, batch and single.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import kickctl  # noqa: F401  (registers the ids)
from kickctl.backends import make_backend
from kickctl.backends.hardware.emulator import QUIET_TRACKER, EmulatedCell, PyBulletWorld
from kickctl.gym import ENVIRONMENTS
from kickctl.gym.world import DEFAULT_TOLERANCE, KickCodec
from kickctl.regimen import load_regimen
from kickctl.tasks import get_task
from kickctl.training.jobs import BackendSpec, build_backend
from tests.support.paths import ROOT


STAND_IDS = [i for i in ENVIRONMENTS if "Stand" in i]


def _task_of(env_id: str) -> str:
    from importlib import import_module

    module, cls = ENVIRONMENTS[env_id].split(":")
    return getattr(import_module(module), cls).task_name


@pytest.fixture(scope="module")
def pybullet_worlds():
    """One PyBullet backend per task, built on first use and closed at the module's end."""
    built: dict = {}

    def get(task: str):
        if task not in built:
            built[task] = make_backend("pybullet", task)
        return built[task]

    yield get
    for be in built.values():
        be.close()


@pytest.fixture(scope="module")
def cell():
    """An emulated cell (the PyBullet stand scene behind a real loopback socket, a quiet tracker)."""
    with EmulatedCell(PyBulletWorld, tracker=QUIET_TRACKER) as c:
        yield c


@pytest.fixture(scope="module")
def hardware_stand(cell):
    from kickctl.backends.hardware import HardwareBackend

    with HardwareBackend(get_task("stand"), bridge=cell.address, timeout=5.0, give_up_after=20.0) as be:
        yield be


def _both_checkers(env):
    """Run both checkers on the raw environment; every warning they give is a failure."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gymnasium_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


# -- registration --------------------------------------------------------------------------------
def test_import_kickctl_registers_the_ids_and_stays_cheap():
    """``import kickctl`` does not import Gymnasium, and the ids are there once gymnasium is imported,
    whichever comes first."""
    code = ("import sys, kickctl; cheap = 'gymnasium' not in sys.modules; "
            "import gymnasium; print(cheap, sorted(i for i in gymnasium.registry if i.startswith('kickctl/')))")
    before = "import gymnasium, kickctl; print(sorted(i for i in gymnasium.registry if i.startswith('kickctl/')))"
    out = [subprocess.run([sys.executable, "-c", c], capture_output=True, text=True, check=True).stdout.strip()
           for c in (code, before)]
    assert out[0] == f"True {sorted(ENVIRONMENTS)}"
    assert out[1] == str(sorted(ENVIRONMENTS))
    for env_id in ENVIRONMENTS:
        assert gym.spec(env_id).max_episode_steps is None     # a time limit of 1 would truncate


# -- the checkers ------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", sorted(ENVIRONMENTS))
def test_checkers_pass_on_the_analytic_backend(env_id):
    env = gym.make(env_id, backend="analytic")
    _both_checkers(env)
    env.close()


@pytest.mark.parametrize("env_id", sorted(ENVIRONMENTS))
def test_checkers_pass_on_the_pybullet_backend(env_id, pybullet_worlds):
    env = gym.make(env_id, backend=pybullet_worlds(_task_of(env_id)))
    _both_checkers(env)
    env.close()
    assert env.unwrapped.world is None and pybullet_worlds(_task_of(env_id)).scene is not None  # not closed


@pytest.mark.parametrize("env_id", STAND_IDS)
def test_checkers_pass_on_the_hardware_backend_over_an_emulated_bridge(env_id, hardware_stand):
    env = gym.make(env_id, backend=hardware_stand)
    _both_checkers(env)
    env.close()


def test_a_hardware_environment_kicks_through_the_bridge_it_is_given(cell, hardware_stand):
    env = gym.make("kickctl/StandKick-v0", backend="hardware", bridge=cell.address,
                   backend_options={"timeout": 5.0})
    assert env.unwrapped.world.backend.name == "hardware"
    action = np.array([0.3, -0.2, 0.1, 0.0], np.float32)
    env.reset(seed=5, options={"context": {"goal": [0.2, 0.5]}})
    info = env.step(action)[-1]
    assert info["feasible"] and info["h"].tolist() == env.unwrapped.world.codec.h(action).tolist()
    # the cell's world is deterministic with a quiet tracker: the module's backend sees the same kick
    assert info["xf"] == hardware_stand.trial((), info["h"]).xf.tolist()
    env.close()


# -- the same outcome as kickctl train's backend -------------------------------------------------------
@pytest.mark.parametrize("regimen, options, context", [
    ("stand-kick-noisy.yaml", {}, {"goal": [0.3, 0.6]}),                      # PyBullet, tracker noise
    ("rolling-6d.yaml", {"backend": "analytic", "noise": 0.05}, {"x0": [3.1, 0.4, 7.5, -0.3], "goal": [-1.0, 1.2]}),
])
def test_same_seed_and_action_give_kickctl_trains_outcome_bit_for_bit(regimen, options, context):
    options = dict(options)
    backend = options.pop("backend", None)
    reg = load_regimen(ROOT / "regimens" / regimen)
    if backend:
        reg = reg.model_copy(update={"backend": backend})
    trained = build_backend(BackendSpec.of(reg, **options))     # as `kickctl train` builds it
    env = gym.make({"stand": "kickctl/StandKick-v0", "rolling-6d": "kickctl/Rolling6D-v0"}[reg.task],
                   regimen=ROOT / "regimens" / regimen, backend=reg.backend, backend_options=options)
    world = env.unwrapped.world
    assert type(world.backend) is type(trained) and world.backend.describe() == trained.describe()
    rng = np.random.default_rng(7)
    for k in range(3):
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        seed = 100 + k
        obs, info0 = env.reset(seed=seed, options={"context": context})
        _, reward, terminated, truncated, info = env.step(action)
        noise, _ = seeding.np_random(seed)       # what reset(seed=...) seeds; a posed context draws nothing
        h = world.codec.h(action)
        out = trained.trial(info0["x0"], h, noise)
        assert np.array_equal(info["h"], h) and info["xf"] == [None if not np.isfinite(v) else v for v in out.xf]
        feasible, error = out.score(world.task, np.asarray(context["goal"]))
        assert (info["feasible"], info["error"], reward) == (feasible, error, -error)
        assert (terminated, truncated) == (True, False)
    env.close()
    trained.close()


# -- rewards, success, contexts -------------------------------------------------------------------------
def test_a_miss_is_scored_by_the_farthest_corner_of_the_goal_mouth():
    env = gym.make("kickctl/RollingKick-v0", backend="analytic")
    w, hgt = 7.32, 2.44
    for goal, far in [((0.0, 0.0), np.hypot(w / 2, hgt)), ((w / 2, hgt), np.hypot(w, hgt)),
                      ((-1.0, 1.22), np.hypot(w / 2 + 1.0, 1.22))]:
        env.reset(options={"context": ([2.0, 0.1], goal)})
        _, reward, _, _, info = env.step(np.full(4, 1.5, np.float32))     # outside [-1, 1]: h out of range
        assert not info["feasible"] and info["reason"] == "out_of_range" and not info["success"]
        assert reward == pytest.approx(-far, abs=1e-12) and info["xf"] == [None] * 5
    env.close()


def test_a_kick_is_scored_by_its_crossing_and_succeeds_within_the_tolerance(pybullet_worlds):
    """The stand scene's nominal kick, aimed at its own crossing and at points 0.09 m and 0.11 m away."""
    be = pybullet_worlds("stand")
    crossing = be.trial((), be.h_space.nominal).crossing
    env = gym.make("kickctl/StandKick-v0", backend=be, tolerance=0.1)
    action = env.unwrapped.world.codec.action(be.h_space.nominal)
    for offset, success in [(0.0, True), (0.09, True), (0.11, False)]:
        env.reset(options={"context": {"goal": crossing + [0.0, offset]}})
        _, reward, _, _, info = env.step(action)
        assert info["feasible"] and info["success"] is success and info["is_success"] is success
        assert reward == pytest.approx(-offset, abs=1e-4)      # the action is float32: h to 1e-7
    env.close()


def test_the_tolerance_margin_goal_and_ranges_come_from_the_regimen_or_the_arguments():
    env = gym.make("kickctl/StandKick-v0", regimen=ROOT / "regimens" / "stand-kick.yaml", backend="analytic")
    world = env.unwrapped.world
    assert world.tolerance == 0.1 and world.codec.margin == 0.1            # its evaluation's
    assert world.codec.context_low == pytest.approx([-0.9, 0.1])
    assert world.codec.context_high == pytest.approx([0.9, 0.9])
    env.close()
    env = gym.make("kickctl/RollingKick-v0", backend="analytic", goal={"distance": 7.0, "width": 5.0},
                   ranges={"speed": (2.0, 2.0)})
    world = env.unwrapped.world
    assert world.tolerance == DEFAULT_TOLERANCE["rolling"] and world.task.goal.distance == 7.0
    assert world.backend.task.goal.distance == 7.0
    obs, info = env.reset(seed=0)
    assert info["x0"][0] == 2.0 and obs[0] == 0.0 and abs(info["goal"][0]) <= 2.5   # a range of one value: 0
    env.close()


@pytest.mark.parametrize("kwargs, message", [
    ({"regimen": ROOT / "regimens" / "stand-kick.yaml"}, "trains task 'stand', not 'rolling'"),
    ({"goal": {"distance": 40.0}}, "supports goal planes 5-13 m"),
    ({"goal": {"depth": 1.0}}, "goal must be a mapping of distance, width, height"),
    ({"ranges": {"speed": (0.5, 2.0)}}, "inside \\[1, 4\\]"),
    ({"bridge": "tcp://127.0.0.1:1"}, "bridge is the hardware backend's address"),
    ({"backend_options": {"nosie": 0.1}}, "has no option 'nosie'"),
    ({"tolerance": -1.0}, "tolerance must be"),
    ({"margin": 2.0}, "margin must be"),
])
def test_bad_settings_are_one_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("kickctl/RollingKick-v0", **{"backend": "analytic", **kwargs})


def test_a_posed_context_is_checked_and_draws_nothing():
    env = gym.make("kickctl/Rolling5D-v0", backend="analytic")
    for bad, message in [({"x0": [2.0, 0.0, 13.0], "goal": [0, 1]}, "distance = 13 lies outside the x0 range"),
                         ({"x0": [2.0, 0.0], "goal": [0, 1]}, "has x0 of 3 numbers"),
                         ({"x0": [2.0, 0.0, 9.0], "goal": [0, 3.0]}, "z = 3 lies outside the goal points"),
                         ({"x0": [2.0, 0.0, 9.0]}, "a context is")]:
        with pytest.raises(ValueError, match=message):
            env.reset(options={"context": bad})
    _, info = env.reset(seed=3, options={"context": {"x0": [2.0, 0.0, 9.0], "goal": [0.5, 1.0]}})
    assert env.unwrapped.np_random.bit_generator.state == seeding.np_random(3)[0].bit_generator.state
    assert info["x0"].tolist() == [2.0, 0.0, 9.0] and info["goal"].tolist() == [0.5, 1.0]
    env.close()


def test_the_codec_maps_ranges_to_the_unit_box_and_back():
    task = get_task("rolling-6d")
    be = make_backend("analytic", task)
    codec = KickCodec(task, be.h_space, margin=0.2)
    low, high = be.h_space.low, be.h_space.high
    assert np.array_equal(codec.h(np.full(4, -1.0)), low) and np.array_equal(codec.h(np.full(4, 1.0)), high)
    assert be.h_space.contains(codec.h(np.ones(4, np.float32))) and not be.h_space.contains(codec.h(np.full(4, 1.01)))
    h = (low + high) / 2 + 0.1 * (high - low)
    assert np.allclose(codec.h(codec.action(h)), h, rtol=1e-6)
    assert codec.context_low[-2:] == pytest.approx([-3.46, 0.2])
    assert codec.context_high[-2:] == pytest.approx([3.46, 2.24])
    x0, goal = [1.0, np.pi / 4, 12.0, 0.0], [codec.context_low[-2], codec.context_high[-1]]
    obs = codec.observation(x0, goal)
    assert obs.dtype == np.float32 and obs.tolist() == [-1.0, 1.0, 1.0, 0.0, -1.0, 1.0]
    back = codec.context(obs)
    assert np.allclose(np.concatenate(back), x0 + goal, rtol=1e-6)
    be.close()


# -- goal-conditioned ------------------------------------------------------------------------------------
def test_goal_conditioned_reward_is_compute_reward_and_minus_the_error():
    env = gym.make("kickctl/RollingKickGoal-v0", backend="analytic")
    u, box = env.unwrapped, env.observation_space["achieved_goal"]
    rewards, achieved, desired, inside = [], [], [], []
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        assert obs["achieved_goal"].tolist() == [0.0, 0.0, 0.0] and obs["desired_goal"][2] == 1.0
        obs, reward, _, _, info = env.step(env.action_space.sample())
        crossing = np.array([info["xf"][3], info["xf"][4], 1.0]) if info["feasible"] else np.zeros(3)
        assert np.array_equal(obs["achieved_goal"], np.clip(crossing, box.low, box.high))
        assert obs["desired_goal"].tolist() == [*info["goal"], 1.0]
        if not info["feasible"]:
            assert reward == -info["error"]                   # a miss: exactly the evaluation's
        if box.contains(crossing):
            assert reward == pytest.approx(-info["error"], rel=0, abs=1e-12)
            inside.append(seed)
        rewards.append(reward), achieved.append(obs["achieved_goal"]), desired.append(obs["desired_goal"])
    assert inside
    batch = u.compute_reward(np.array(achieved), np.array(desired), np.array([{}] * len(achieved)))
    assert batch.shape == (40,) and batch.tolist() == rewards
    hits = np.array([a for a in achieved if a[2] == 1.0])
    assert len(hits) and np.all(u.compute_reward(hits, hits) == 0.0)   # a relabelled goal is hit exactly
    env.close()


# -- vector environments ------------------------------------------------------------------------------
def test_vector_environments_kick_as_the_backend_does(pybullet_worlds):
    """async (two worker processes, each building its own PyBullet client) and sync give the kicks that
    the module's own PyBullet backend gives, bit for bit, every step a kick (same-step autoreset)."""
    be = pybullet_worlds("rolling")
    actions = np.random.default_rng(3).uniform(-1, 1, (3, 2, be.h_space.dim)).astype(np.float32)
    got = {}
    for mode in ("async", "sync"):
        venv = gym.make_vec("kickctl/RollingKick-v0", num_envs=2, vectorization_mode=mode, backend="pybullet",
                            vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
        venv.reset(seed=11)
        got[mode] = []
        for step in actions:
            _, reward, terminated, truncated, info = venv.step(step)
            assert terminated.all() and not truncated.any()
            final = info["final_info"]
            got[mode].append((final["x0"], final["goal"], final["h"], final["xf"].tolist(), reward))
        venv.close()
    for (x0, goal, h, xf, reward), (x0s, goals, hs, xfs, rewards) in zip(got["async"], got["sync"]):
        assert np.array_equal(x0, x0s) and np.array_equal(h, hs) and xf == xfs and np.array_equal(reward, rewards)
        for i in range(2):
            out = be.trial(x0[i], h[i])
            assert xf[i] == [None if not np.isfinite(v) else v for v in out.xf]
            assert reward[i] == -out.score(be.task, goal[i])[1]


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(5)
