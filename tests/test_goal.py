"""Goals that move and tasks whose goal is drawn per goal: the task, the regimen, the backends.

Truths used: the goal mouth's geometry (y and z ranges are its half-width and height), a
translation of the kicker along the ball's path (the same kick, the goal moved the other way),
flights that are the same up to the nearer plane, and the scene's own bodies.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from typer.testing import CliRunner

from kickctl.backends import make_backend
from kickctl.backends.analytic import AnalyticBackend
from kickctl.backends.contract import Reach
from kickctl.cli import app
from kickctl.evaluation import evaluation_conditions
from kickctl.regimen import RegimenError, check_against_backend, dump_regimen, regimen_from_text, resolve_regimen
from kickctl.tasks import ROLLING, ROLLING_5D, ROLLING_6D, STAND, TASKS, task_of
from kickctl.training import BackendSpec, build_backend
from tests.support.paths import ROOT

REGIMENS = ROOT / "regimens"


# -- the task ---------------------------------------------------------------------------

def test_a_moved_goal_keeps_the_task_and_a_resized_one_moves_y_and_z():
    t = ROLLING.with_goal(distance=11.0)
    assert t.goal.distance == 11.0 and (t.goal.width, t.goal.height) == (7.32, 2.44)
    assert t.x0 == ROLLING.x0 and t.xf == ROLLING.xf and t.name == "rolling"
    s = STAND.with_goal(width=1.5, height=0.8)
    assert (s.component("y").low, s.component("y").high) == (-0.75, 0.75)
    assert (s.component("z").low, s.component("z").high) == (0.0, 0.8)
    # launch velocities are what the robot can launch, wherever the goal is
    assert [s.component(n) for n in ("vx", "vy", "vz")] == [STAND.component(n) for n in ("vx", "vy", "vz")]
    # the task's own goal is the task itself, exactly
    assert ROLLING.with_goal(9.0, 7.32, 2.44) is ROLLING and ROLLING.with_ranges({}) is ROLLING
    for bad in ({"distance": 0.0}, {"width": -1.0}, {"height": math.inf}):
        with pytest.raises(ValueError, match="must be a finite number > 0"):
            ROLLING.with_goal(**bad)
    with pytest.raises(ValueError, match="draws its goal distance per goal"):
        ROLLING_5D.with_goal(distance=10.0)


def test_narrowed_ranges_stay_inside_the_task():
    t = ROLLING_5D.with_ranges({"speed": (1.5, 3.0), "distance": (8.0, 10.0)})
    assert (t.component("speed").low, t.component("speed").high) == (1.5, 3.0)
    assert t.plane_range() == (8.0, 10.0)
    assert t.component("angle") == ROLLING_5D.component("angle")
    with pytest.raises(ValueError, match=r"inside \[1, 4\] m/s"):
        ROLLING.with_ranges({"speed": (0.5, 3.0)})
    with pytest.raises(ValueError, match="has no x0 component 'y'"):
        ROLLING.with_ranges({"y": (-1.0, 1.0)})


def test_the_harder_tasks_extend_the_rolling_task():
    assert set(TASKS) == {"rolling", "stand", "rolling-5d", "rolling-6d"}
    assert ROLLING_5D.x0[:2] == ROLLING.x0 and ROLLING_6D.x0[:3] == ROLLING_5D.x0
    assert ROLLING_5D.x0_names[2:] == ("distance",) and ROLLING_6D.x0_names[3:] == ("spot",)
    assert (ROLLING_5D.component("distance").low, ROLLING_5D.component("distance").high) == (6.0, 12.0)
    assert all(t.scene == "rolling" and t.xf == ROLLING.xf for t in (ROLLING_5D, ROLLING_6D))
    assert not ROLLING.draws_goal and ROLLING_5D.draws_goal and ROLLING_6D.draws_goal


def test_the_goal_plane_of_a_kick_spot_along_the_balls_path():
    # independent truth: the kicker stands at P = spot * (direction of travel); the goal plane
    # x = D and the goal's centre line y = 0, seen from P
    for speed, angle, d, spot in ((2.0, 0.3, 10.0, 0.4), (3.0, -0.7, 6.5, -0.5), (1.0, 0.0, 9.0, 0.5)):
        px, py = spot * -math.sin(angle), spot * math.cos(angle)
        plane, offset = ROLLING_6D.goal_plane((speed, angle, d, spot))
        assert plane == pytest.approx(d - px, abs=1e-12) and offset == pytest.approx(py, abs=1e-12)
        assert ROLLING_6D.kick_spot((speed, angle, d, spot)) == pytest.approx((px, py), abs=1e-12)
    assert ROLLING_5D.goal_plane((2.0, 0.3, 7.5)) == (7.5, 0.0)
    assert ROLLING.goal_plane((2.0, 0.3)) == (9.0, 0.0)
    lo, hi = ROLLING_6D.plane_range()
    assert lo == pytest.approx(6.0 - 0.5 * math.sin(math.pi / 4))
    assert hi == pytest.approx(12.0 + 0.5 * math.sin(math.pi / 4))


# -- regimens -------------------------------------------------------------------------------

def test_set_goal_distance_moves_the_goal_and_the_resolved_regimen_records_it(tmp_path):
    res = resolve_regimen(REGIMENS / "one-stage-improved.yaml", ["goal.distance=11"])
    task = task_of(res.regimen)
    assert task.goal.distance == 11.0 and task.name == "rolling"
    text = dump_regimen(res)
    again = regimen_from_text(text).regimen
    assert again == res.regimen and again.goal.model_dump() == {"distance": 11.0, "width": 7.32, "height": 2.44}
    # a regimen that does not move its goal records the task's own
    plain = resolve_regimen(REGIMENS / "stand-kick.yaml").regimen
    assert plain.goal.model_dump() == {"distance": 3.0, "width": 2.0, "height": 1.0}
    assert task_of(plain) is STAND
    # a task that draws its distance records none
    assert resolve_regimen(REGIMENS / "rolling-5d.yaml").regimen.goal.distance is None


def test_goal_and_ranges_errors_name_their_line():
    text = (REGIMENS / "stand-kick.yaml").read_text()
    with pytest.raises(RegimenError) as exc:
        regimen_from_text(text + "ranges: {y: [-0.5, 0.5]}\n")
    assert "ranges.y: task 'stand' has no x0 component 'y' to narrow" in str(exc.value)
    assert "y and z follow the goal's width and height" in str(exc.value)
    with pytest.raises(RegimenError, match=r":\d+:\d+ goal.width: must be > 0 \(got -2\)"):
        regimen_from_text(text + "goal: {width: -2}\n")
    # a narrower goal narrows y: a condition outside it is reported at the condition
    with pytest.raises(RegimenError,
                       match=r"stages\[0\].conditions.y: interval must lie inside y's range \[-0.5, 0.5\]"):
        regimen_from_text(text + "goal: {width: 1.0}\n")
    five = REGIMENS / "rolling-5d.yaml"
    with pytest.raises(RegimenError, match=r"^--set goal.distance: task 'rolling-5d' draws its goal distance per goal"):
        resolve_regimen(five, ["goal.distance=10"])
    with pytest.raises(RegimenError, match=r"^--set ranges.distance: a narrowed range must be an interval inside "
                                           r"\[6, 12\] m \(got \[5, 10\]\)$"):
        resolve_regimen(five, ["ranges.distance=[5, 10]"])


def test_a_goal_out_of_reach_is_refused_at_its_line(tmp_path):
    f = tmp_path / "far.yaml"
    f.write_text((REGIMENS / "stand-kick.yaml").read_text() + "goal:\n  distance: 8.0\n")
    res = resolve_regimen(f)
    with build_backend(BackendSpec("analytic", task_of(res.regimen))) as be:
        with pytest.raises(RegimenError) as exc:
            check_against_backend(res, be)
    line = f.read_text().splitlines().index("  distance: 8.0") + 1
    assert str(exc.value) == (f"{f}:{line}:13 goal.distance: the analytic backend's stand scene supports goal planes "
                              f"2-5 m from the kick spot (got 8 m)")
    # from the command line: the override is named, exit 2, nothing run
    out = tmp_path / "runs"
    cli = CliRunner().invoke(app, ["train", str(REGIMENS / "stand-kick.yaml"), "--backend", "analytic",
                                   "--set", "goal.height=1.5", "--out", str(out), "--no-figures"])
    assert cli.exit_code == 2 and not out.exists()
    assert cli.stderr.strip() == ("--set goal.height: the analytic backend's stand scene supports goal mouths at "
                                  "most 1 m high (got 1.5 m)")


def test_a_backend_that_declares_no_reach_supports_its_own_goal_only():
    from kickctl.backends.contract import Backend

    class Fixed(Backend):
        name = "fixed"
        h_space = AnalyticBackend(STAND).h_space

        def _trial(self, x0, h, rng, record):
            raise NotImplementedError

        def demonstrations(self):
            return []

    assert Fixed(STAND.with_goal(distance=3.6)).reach == Reach((3.0, 3.0), 2.0, 1.0, "the task's own goal only")
    assert set(Fixed(STAND.with_goal(distance=3.6, height=1.2)).reach.problems(STAND.with_goal(3.6, 2.0, 1.2))) == \
        {"distance", "height"}
    assert Fixed(STAND).reach.problems(STAND) == {}


def test_the_evaluation_conditions_follow_the_moved_goal_and_the_narrowed_ranges():
    task = ROLLING_5D.with_ranges({"distance": (10.0, 11.0)}).with_goal(width=5.0, height=2.0)
    for mode in ("random", "grid"):
        conds = evaluation_conditions(task, 40, mode, 3, margin=0.11)
        x0 = np.array([c[0] for c in conds])
        yz = np.array([c[1] for c in conds])
        assert np.all((x0[:, 2] >= 10.0) & (x0[:, 2] <= 11.0))
        assert np.all(np.abs(yz[:, 0]) <= 2.5 - 0.11) and np.all((yz[:, 1] >= 0.11) & (yz[:, 1] <= 2.0 - 0.11))


# -- backends -----------------------------------------------------------------------------------

def test_the_backend_spec_carries_the_moved_goal_to_a_worker():
    reg = resolve_regimen(REGIMENS / "one-stage-improved.yaml", ["goal.distance=11", "backend=analytic"]).regimen
    spec = BackendSpec.of(reg)
    again = pickle.loads(pickle.dumps(spec))
    assert again == spec and hash(again) == hash(spec)
    with build_backend(again) as be:
        assert be.task.goal.distance == 11.0
    # a task's name is the registry's task
    assert BackendSpec("analytic", "rolling").task is ROLLING
    assert BackendSpec.of(resolve_regimen(REGIMENS / "one-stage-improved.yaml").regimen).task is ROLLING


@pytest.mark.parametrize("backend", ["analytic", "pybullet"])
def test_a_drawn_distance_is_the_same_kick_as_a_goal_moved_there(backend):
    if backend == "pybullet":
        pytest.importorskip("pybullet")
    rng = np.random.default_rng(4)
    with make_backend(backend, ROLLING_5D) as five, make_backend(backend, ROLLING_6D) as six:
        h_space = five.h_space
        for d in (6.0, 9.0, 11.0):
            with make_backend(backend, ROLLING.with_goal(distance=d)) as four:
                for _ in range(3):
                    x0 = (rng.uniform(1, 4), rng.uniform(-0.7, 0.7))
                    h = rng.uniform(h_space.low, h_space.high)
                    a, b, c = four.trial(x0, h), five.trial(x0 + (d,), h), six.trial(x0 + (d, 0.0), h)
                    assert np.array_equal(a.xf, b.xf, equal_nan=True) and np.array_equal(a.xf, c.xf, equal_nan=True)
                    assert a.in_goal == b.in_goal == c.in_goal
        # a kick spot along the ball's path: the same kick, the goal moved the other way
        for _ in range(4):
            speed, angle, d, spot = rng.uniform(1, 4), rng.uniform(-0.7, 0.7), rng.uniform(7, 11), rng.uniform(-.5, .5)
            h = np.array(h_space.nominal)
            moved = six.trial((speed, angle, d, spot), h)
            plain = five.trial((speed, angle, d + spot * math.sin(angle)), h)
            assert moved.feasible and plain.feasible
            assert np.array_equal(moved.launch_velocity, plain.launch_velocity)
            assert moved.crossing[0] == pytest.approx(plain.crossing[0] + spot * math.cos(angle), abs=1e-12)
            assert moved.crossing[1] == plain.crossing[1]


def test_the_pybullet_scene_moves_its_goal_frame_and_plane():
    pytest.importorskip("pybullet")
    import pybullet as p

    from kickctl.backends.pybullet import PyBulletBackend

    x0, task = (2.5, 0.0), ROLLING.with_goal(distance=11.0)
    with PyBulletBackend(ROLLING) as near, PyBulletBackend(task) as far:
        h = np.array(near.h_space.nominal)
        a, b = near.trial(x0, h), far.trial(x0, h, record=True)
        # the same flight, the far plane further along it: the far path passes the near crossing
        pos = b.info["ball_pos"]
        k = int(np.searchsorted(pos[:, 0], 9.0))
        w = (9.0 - pos[k - 1, 0]) / (pos[k, 0] - pos[k - 1, 0])
        at9 = pos[k - 1, 1:] + w * (pos[k, 1:] - pos[k - 1, 1:])
        assert np.abs(at9 - a.crossing).max() < 0.01
        assert np.array_equal(a.launch_velocity, b.launch_velocity) and b.crossing[1] < a.crossing[1]
        posts = [p.getBasePositionAndOrientation(body, physicsClientId=far.scene.client)[0][0]
                 for body in far.scene.goal_parts]
        assert posts[:3] == pytest.approx([11.06] * 3) and posts[3] == 11.0
    with PyBulletBackend(ROLLING_6D) as six:
        six.trial((2.5, 0.4, 7.0, 0.5), six.h_space.nominal)
        plane, offset = ROLLING_6D.goal_plane((2.5, 0.4, 7.0, 0.5))
        line = p.getBasePositionAndOrientation(six.scene.goal_parts[3], physicsClientId=six.scene.client)[0]
        assert line[:2] == pytest.approx((plane, -offset))


@pytest.mark.parametrize("backend", ["analytic", "pybullet"])
def test_demonstrations_of_the_harder_tasks_do_what_their_notes_say(backend):
    if backend == "pybullet":
        pytest.importorskip("pybullet")
    with make_backend(backend, ROLLING) as four:
        base = four.demonstrations()
    for task in (ROLLING_5D, ROLLING_6D):
        with make_backend(backend, task) as b:
            demos = b.demonstrations()
            assert [d.x0[:2] for d in demos[:5]] == [d.x0 for d in base]
            assert all(d.x0[2:] == task.x0_at(speed=1, angle=0)[2:] for d in demos[:5])  # the reference goal
            lv = np.array([b.trial(d.x0, d.h).launch_velocity for d in demos[:5]])
            assert np.abs(lv - lv[0]).max() < 0.05          # the rolling task's one launch vector
            extra = demos[5:]
            assert [d.x0 for d in extra] == task.goal_demonstration_x0()
            for d in extra:
                o = b.trial(d.x0, d.h)
                assert o.in_goal and np.abs(o.crossing - (0.0, task.goal.height / 2)).max() < 0.05, (d, o.crossing)
