"""The PyBullet backend: scene physics, kick parameterisation, limits, determinism, fast path.

Truths used: closed-form rolling and ballistic motion, brute-force fine-step
integration, conservation laws of an impact, the fully stepped PyBullet reference,
and measured joint states.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pybullet as p
import pytest
from scipy.integrate import solve_ivp

from kickctl.backends.contract import Backend
from kickctl.backends.pybullet import PyBulletBackend
from kickctl.backends.pybullet.backend import ROLL_TIME
from kickctl.backends.physics import GRAVITY, fly_in_time
from kickctl.backends.pybullet.flight import Ball, roll_start, roll_state
from kickctl.backends.pybullet.impact import impact_impulse
from kickctl.backends.pybullet.robot import HIP_HEIGHT
from kickctl.backends.pybullet.trajectory import SHIN, THIGH
from kickctl.tasks import ROLLING, STAND

TIGHTEST_V = 0.05     # m/s, the paper's stage-1 tolerance
TIGHTEST_C = 0.3      # m, the paper's stage-3 tolerance


def _h(b, **kw):
    h = np.array(b.h_space.nominal, float)
    for k, v in kw.items():
        h[b.h_space.names.index(k)] = v
    return h


# -- the ball ---------------------------------------------------------------------

def test_rolled_ball_keeps_direction_and_slows_as_modelled(pybullet_rolling):
    """PyBullet's roll (stepped, drag as a force) against the closed form the fast path uses."""
    sc, ball = pybullet_rolling.scene, pybullet_rolling.ball
    c = sc.client
    for speed, angle in ((4.0, 0.6), (1.0, -0.7)):
        d = pybullet_rolling._direction(angle)
        pos, vel, om = roll_state(ball, d, speed, ROLL_TIME, 0.0)
        sc.reset(np.zeros(7), np.zeros(7), pos, vel, om)
        sc.set_step(pybullet_rolling.approach_step)
        n = int(round(ROLL_TIME / pybullet_rolling.approach_step))
        cd = ball.drag_kg_per_m
        for _ in range(n):
            v = p.getBaseVelocity(sc.ball, physicsClientId=c)[0]
            s = math.sqrt(sum(x * x for x in v))
            pos = p.getBasePositionAndOrientation(sc.ball, physicsClientId=c)[0]
            p.applyExternalForce(sc.ball, -1, [-cd * s * x for x in v], pos, p.WORLD_FRAME,
                                 physicsClientId=c)
            p.stepSimulation(physicsClientId=c)
        got_p = np.array(p.getBasePositionAndOrientation(sc.ball, physicsClientId=c)[0])
        got_v = np.array(p.getBaseVelocity(sc.ball, physicsClientId=c)[0])
        # arrives at the kick spot with the asked speed, along the same direction
        assert np.linalg.norm(got_p[:2]) < 0.005
        assert abs(np.linalg.norm(got_v) - speed) < 0.005
        assert abs(math.atan2(got_v[1], got_v[0]) - math.atan2(d[1], d[0])) < 1e-3
        # it really slowed down: by more than rolling resistance alone over 2 s
        v0, dist = roll_start(ball, speed, ROLL_TIME)
        assert v0 - speed > ball.rolling_deceleration * ROLL_TIME


def test_roll_closed_form_against_ode():
    ball = Ball("b", 0.11, 0.43, 2 / 3, 0.25, 0.0075, 0.8, 0.6)
    a0, k = ball.rolling_deceleration, ball.rolling_drag
    # a0 from PyBullet's rolling friction: mu_r g / (r (1 + xi))
    assert a0 == pytest.approx(0.0075 * GRAVITY / (0.11 * (5 / 3)))
    v0, dist = roll_start(ball, 2.0, 2.0)
    sol = solve_ivp(lambda t, y: [y[1], -a0 - k * y[1] ** 2], (0, 2.0), [0.0, v0], rtol=1e-11, atol=1e-12)
    assert sol.y[1, -1] == pytest.approx(2.0, abs=1e-6)
    assert sol.y[0, -1] == pytest.approx(dist, abs=1e-6)


def test_flight_rk4_against_fine_integration_and_parabola():
    ball = Ball("b", 0.11, 0.43, 2 / 3, 0.25, 0.0, 0.8, 0.6)
    fast = fly_in_time([0, 0, 0.11], [14.0, 1.0, 5.0], 9.0, ball.drag_per_m, ball.radius)
    fine = fly_in_time([0, 0, 0.11], [14.0, 1.0, 5.0], 9.0, ball.drag_per_m, ball.radius, dt=0.0002)
    assert fast["event"] == fine["event"] == "plane"
    assert np.abs(fast["pos"] - fine["pos"]).max() < 1e-4
    # without drag: the parabola
    nodrag = Ball("b", 0.11, 0.43, 2 / 3, 0.0, 0.0, 0.8, 0.6)
    out = fly_in_time([0, 0, 0.11], [10.0, -1.0, 4.0], 3.0, nodrag.drag_per_m, nodrag.radius)
    t = 0.3
    assert out["t"] == pytest.approx(t, abs=1e-9)
    assert out["pos"][1:] == pytest.approx([-0.3, 0.11 + 4 * t - 0.5 * GRAVITY * t * t], abs=1e-9)
    # drag makes it shorter and lower
    drag = fly_in_time([0, 0, 0.11], [10.0, -1.0, 4.0], 3.0, ball.drag_per_m, ball.radius)
    assert drag["t"] > t and drag["pos"][2] < out["pos"][2]


def test_impact_conserves_momentum_and_energy():
    rng = np.random.default_rng(3)
    m1, m2 = 0.43, 2.0
    k = (1 / m1 + 1 / m2) * np.eye(3)          # two point masses
    for _ in range(20):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        w = rng.normal(size=3)
        u = -(1.0 + abs(rng.normal())) * 5 * n + (w - (w @ n) * n)   # approaching
        e = rng.uniform(0.3, 1.0)
        imp = impact_impulse(u, n, k, e, friction=0.0)
        u_after = u + k @ imp
        assert u_after @ n == pytest.approx(-e * (u @ n))            # Newton's law
        assert np.allclose(u_after - (u_after @ n) * n, u - (u @ n) * n)  # frictionless
    # elastic, frictionless, head-on: textbook final velocities
    v1, v2 = 0.0, 10.0       # ball at rest, foot at 10 m/s along +x
    imp = impact_impulse(np.array([v1 - v2, 0, 0]), np.array([1.0, 0, 0]), k, 1.0, 0.0)
    assert v1 + imp[0] / m1 == pytest.approx(2 * m2 * v2 / (m1 + m2))
    # with high friction a glancing impact leaves no slip
    u = np.array([-3.0, 1.0, 0.0])
    imp = impact_impulse(u, np.array([1.0, 0, 0]), k, 0.5, friction=10.0)
    assert (u + k @ imp)[1] == pytest.approx(0.0, abs=1e-12)


# -- the robot --------------------------------------------------------------------

def test_foot_forward_kinematics_matches_the_planar_leg(pybullet_stand):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = np.zeros(7)
        yaw, q2, q4 = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.8), rng.uniform(0.0, 1.2)
        q[0], q[1], q[3] = -yaw, q2, q4
        u = THIGH * math.sin(q2) + SHIN * math.sin(q2 - q4)
        depth = THIGH * math.cos(q2) + SHIN * math.cos(q2 - q4)
        want = np.array([u * math.cos(yaw), u * math.sin(yaw), HIP_HEIGHT - depth])
        assert np.allclose(pybullet_stand.foot_position(q), want, atol=1e-6)


def test_interface_and_limits(pybullet_stand):
    assert isinstance(pybullet_stand, Backend)
    jl = pybullet_stand.joint_limits()
    assert len(jl["names"]) == 7 and len(jl["velocity"]) == 7 and len(jl["torque"]) == 7
    d = pybullet_stand.describe()
    assert d["time_step"] > 0 and d["limits"]["velocity"] == jl["velocity"]
    assert pybullet_stand.trial((), pybullet_stand.h_space.high + 0.1).reason == "out_of_range"
    assert pybullet_stand.trial((), [np.nan, 0.5, 7.0, 0.56]).reason == "out_of_range"
    with pytest.raises(ValueError):
        pybullet_stand.trial((1.0,), pybullet_stand.h_space.nominal)


def test_joint_limits_hold_during_kicks(pybullet_stand, pybullet_rolling):
    """Measured joint speeds, torques and positions stay inside the limits."""
    for b, x0, hs in (
        (pybullet_stand, (), [pybullet_stand.h_space.nominal, _h(pybullet_stand, speed=8.0, duration=0.55),
                              _h(pybullet_stand, yaw=0.4, loft=0.65, speed=8.0, duration=0.52)]),
        (pybullet_rolling, (4.0, -0.7), [pybullet_rolling.h_space.nominal,
                                         _h(pybullet_rolling, speed=13.5, duration=0.6)]),
    ):
        jl = b.joint_limits()
        for h in hs:
            out = b.trial(x0, h, record=True)
            assert out.feasible, out.reason
            q = np.asarray(out.info["joint_q"])
            assert np.all(q >= np.array(jl["lower"])) and np.all(q <= np.array(jl["upper"]))
            assert np.all(np.array(out.peak_joint_speed) <= np.array(jl["velocity"]))
            assert np.all(np.array(out.peak_joint_torque) <= np.array(jl["torque"]) * (1 + 1e-9))
            # and the joints did move fast: the hip reached most of its planned speed
            assert out.peak_joint_speed[1] > 0.9 * out.info["planned_peak_speed"][1]


def test_plans_beyond_the_limits_are_refused(pybullet_stand, monkeypatch):
    monkeypatch.setattr(pybullet_stand, "_vlim", np.full(7, 2.0))
    out = pybullet_stand.trial((), pybullet_stand.h_space.nominal)
    assert not out.feasible and out.reason == "limits" and not out.contact


def test_most_of_the_box_is_feasible(pybullet_stand, pybullet_rolling):
    rng = np.random.default_rng(7)
    for b in (pybullet_stand, pybullet_rolling):
        hs = b.h_space
        ok = 0
        for _ in range(15):
            h = hs.low + rng.random(hs.dim) * (hs.high - hs.low)
            x0 = () if b is pybullet_stand else (rng.uniform(1, 4), rng.uniform(-math.pi / 4, math.pi / 4))
            ok += b.trial(x0, h).feasible
        assert ok >= 12


# -- the kick -----------------------------------------------------------------------

def test_nominal_stand_kick_crosses_near_the_centre(pybullet_stand):
    out = pybullet_stand.trial((), pybullet_stand.h_space.nominal)
    assert out.feasible and out.contact and out.reached_plane and out.in_goal
    assert np.hypot(out.crossing[0], out.crossing[1] - 0.5) < 0.03
    assert out.launch_velocity[0] > 0 and out.launch_velocity[2] > 0


def _sweep(b, x0, name, n=6):
    c = b.h_space.components[b.h_space.names.index(name)]
    vals = np.linspace(c.low, c.high, n)
    outs = [b.trial(x0, _h(b, **{name: v})) for v in vals]
    assert all(o.feasible for o in outs), [o.reason for o in outs]
    return np.array([o.crossing for o in outs])


@pytest.mark.parametrize("task", ["stand", "rolling"])
def test_yaw_moves_the_crossing_sideways_and_loft_moves_it_up(task, pybullet_stand, pybullet_rolling):
    b, x0 = (pybullet_stand, ()) if task == "stand" else (pybullet_rolling, (2.5, 0.0))
    cy = _sweep(b, x0, "yaw")
    assert np.all(np.diff(cy[:, 0]) > 0.05)
    cz = _sweep(b, x0, "loft")
    assert np.all(np.diff(cz[:, 1]) > 0.0)
    assert cz[-1, 1] - cz[0, 1] > 0.3
    cs = _sweep(b, x0, "speed", n=4)
    assert np.all(np.diff(cs[:, 1]) > 0.0)


def test_a_trial_that_misses_the_ball_is_flagged(pybullet_stand):
    t, q = pybullet_stand.joint_trajectory((), pybullet_stand.h_space.nominal)
    q = q.copy()
    q[:, 1] -= 1.2                   # the hip swings 1.2 rad short: the foot stops behind the ball
    out = pybullet_stand.execute_joint_trajectory((), t, q)
    assert not out.feasible and out.reason == "missed" and not out.contact
    assert np.all(np.isnan(out.crossing)) and np.all(np.isnan(out.launch_velocity))


def test_execute_joint_trajectory_reproduces_the_trial(pybullet_stand):
    h = pybullet_stand.h_space.nominal
    ref = pybullet_stand.trial((), h)
    out = pybullet_stand.execute_joint_trajectory((), *pybullet_stand.joint_trajectory((), h))
    assert out.feasible
    assert np.abs(out.crossing - ref.crossing).max() < 0.01
    for key in ("ball_t", "ball_pos", "joint_t", "joint_q"):
        assert len(out.info[key]) > 10
    assert np.allclose(np.diff(out.info["ball_t"]), 1 / 120.0)


# -- determinism, fidelity, time step ---------------------------------------------------

_SNIPPET = """
import numpy as np
from kickctl.tasks import STAND, ROLLING
from kickctl.backends.pybullet import PyBulletBackend
for task, x0 in ((STAND, ()), (ROLLING, (3.0, 0.4))):
    b = PyBulletBackend(task)
    o = b.trial(x0, b.h_space.nominal)
    print(" ".join(float(v).hex() for v in o.xf))
"""


def _hex(o):
    return " ".join(float(v).hex() for v in o.xf)


def test_trials_repeat_bit_for_bit_in_process_and_in_a_fresh_one(pybullet_stand, pybullet_rolling):
    a = pybullet_stand.trial((), pybullet_stand.h_space.nominal)
    pybullet_stand.trial((), _h(pybullet_stand, yaw=0.3, speed=7.9))      # something else in between
    pybullet_rolling.trial((1.0, -0.5), pybullet_rolling.h_space.nominal)
    b = pybullet_stand.trial((), pybullet_stand.h_space.nominal)
    assert _hex(a) == _hex(b)
    r = pybullet_rolling.trial((3.0, 0.4), pybullet_rolling.h_space.nominal)
    lines = subprocess.run([sys.executable, "-c", _SNIPPET], capture_output=True, text=True,
                           check=True).stdout.strip().splitlines()
    assert lines == [_hex(a), _hex(r)]


def test_fast_path_agrees_with_the_fully_stepped_reference():
    """Closed-form roll-in + RK4 flight against PyBullet stepping the whole way (roll-in
    from 2 s out, the whole stroke, the flight with drag as a force)."""
    cases = ((STAND, [((), None)]),
             (ROLLING, [((2.5, 0.0), None), ((4.0, -0.7), {"yaw": -0.3, "loft": 0.6}),
                        ((1.0, 0.7), {"loft": 0.6})]))
    for task, kicks in cases:
        fast, ref = PyBulletBackend(task), PyBulletBackend(task, fast=False)
        for x0, kw in kicks:
            h = _h(fast, **(kw or {}))
            a, b = fast.trial(x0, h), ref.trial(x0, h)
            assert a.feasible and b.feasible and a.info["flight"] == "plane"
            assert np.abs(a.launch_velocity - b.launch_velocity).max() < 0.01
            assert np.abs(a.crossing - b.crossing).max() < 0.01
        fast.close()
        ref.close()


def test_fast_path_residual_is_the_references_own_step_error():
    """On random airborne kicks the 1 ms reference differs from the fast path by up to a few
    hundredths of a m/s (PyBullet's semi-implicit Euler roll-in lags the exact roll by about
    a v dt / 2, half a millimetre); with a 4x finer reference step the two agree far inside
    the tightest tolerances."""
    rng = np.random.default_rng(5)
    for task, n in ((STAND, 2), (ROLLING, 3)):
        fast = PyBulletBackend(task, time_step=2.5e-4, approach_step=2.5e-4)
        ref = PyBulletBackend(task, time_step=2.5e-4, approach_step=2.5e-4, fast=False)
        hs, done = fast.h_space, 0
        while done < n:
            h = hs.low + rng.random(hs.dim) * (hs.high - hs.low)
            x0 = () if task is STAND else (rng.uniform(1, 4), rng.uniform(-0.78, 0.78))
            a = fast.trial(x0, h)
            if not (a.feasible and a.info["flight"] == "plane"):
                continue
            b = ref.trial(x0, h)
            done += 1
            assert np.abs(a.launch_velocity - b.launch_velocity).max() < TIGHTEST_V / 5
            assert np.abs(a.crossing - b.crossing).max() < 0.005
        fast.close()
        ref.close()


def test_halving_the_contact_step_changes_outcomes_well_under_the_tolerances():
    """Rolling: launch velocity well inside stage 1's 0.05 m/s, crossing inside stage 3's 0.3 m;
    stand (judged on the crossing only): well inside the 0.05 m of regimens/stand-kick.yaml."""
    for task, x0 in ((STAND, ()), (ROLLING, (2.5, 0.0)), (ROLLING, (4.0, -0.7))):
        a = PyBulletBackend(task)
        b = PyBulletBackend(task, time_step=a.time_step / 2)
        oa, ob = a.trial(x0, a.h_space.nominal), b.trial(x0, b.h_space.nominal)
        if task is ROLLING:
            assert np.abs(oa.launch_velocity - ob.launch_velocity).max() < TIGHTEST_V / 2
            assert np.abs(oa.crossing - ob.crossing).max() < TIGHTEST_C / 10
        else:
            assert np.abs(oa.crossing - ob.crossing).max() < 0.01
        a.close()
        b.close()


# -- demonstrations, noise, pictures ---------------------------------------------------------

def test_demonstrations_work(pybullet_stand, pybullet_rolling):
    sd = pybullet_stand.demonstrations()
    assert 3 <= len(sd) <= 5 and tuple(sd[0].h) == tuple(pybullet_stand.h_space.nominal)
    for d in sd:
        o = pybullet_stand.trial(d.x0, d.h)
        assert o.feasible and o.in_goal
    rd = pybullet_rolling.demonstrations()
    assert 4 <= len(rd) <= 6 and tuple(rd[0].h) == tuple(pybullet_rolling.h_space.nominal)
    speeds = sorted(d.x0[0] for d in rd)
    assert speeds[0] <= 1.0 and speeds[-1] >= 4.0 and all(d.x0[1] == 0.0 for d in rd)
    lv = np.array([pybullet_rolling.trial(d.x0, d.h).launch_velocity for d in rd])
    assert np.abs(lv - lv[0]).max() < TIGHTEST_V        # one outbound velocity vector
    o = pybullet_rolling.trial(rd[0].x0, rd[0].h)
    assert o.in_goal and abs(o.crossing[0]) < 0.05 and abs(o.crossing[1] - 1.22) < 0.05


def test_tracker_noise_is_seeded_and_off_by_default():
    b = PyBulletBackend(STAND, tracker_noise=True)
    h = b.h_space.nominal
    clean = b.trial((), h)
    assert np.array_equal(clean.crossing, PyBulletBackend(STAND).trial((), h).crossing)
    errs = []
    for seed in range(8):
        n1 = b.trial((), h, np.random.default_rng(seed))
        n2 = b.trial((), h, np.random.default_rng(seed))
        assert np.array_equal(n1.crossing, n2.crossing)
        assert n1.info["true_crossing"] == pytest.approx(clean.crossing.tolist())
        errs.append(np.abs(n1.crossing - clean.crossing).max())
    assert 0.0 < np.median(errs) < 0.2 and max(errs) > 0.002
    b.close()


def test_tracker_noise_uses_the_shared_tracker_model():
    from kickctl.backends.tracking import TrackerModel

    b = PyBulletBackend(STAND, tracker_noise=True)
    assert isinstance(b.tracker, TrackerModel)
    assert (b.tracker.rate_hz, b.tracker.jitter, b.tracker.misid, b.tracker.misid_frames) == (120.0, 0.003, 0.04, 1)
    assert b.tracker.misid_jump == 2 * b.ball.radius and b.tracker.dropout == 0 and not b.tracker.random_phase
    assert b.describe()["tracker"] == b.tracker.to_dict()
    b.close()


def test_render_writes_gif_and_frames(pybullet_stand, tmp_path):
    from PIL import Image

    paths = pybullet_stand.render((), pybullet_stand.h_space.nominal, str(tmp_path / "k.gif"),
                         frames_dir=str(tmp_path / "f"), width=64, height=48, fps=8)
    gif = Image.open(paths[0])
    assert len(paths) - 1 >= 5 and gif.n_frames >= 5   # (identical frames may be merged)
    frame = np.asarray(Image.open(paths[1]))
    assert frame.shape == (48, 64, 3) and frame.std() > 5      # not a blank picture


def test_render_setup_draws_the_scene(pybullet_stand, pybullet_rolling, tmp_path):
    from PIL import Image

    from kickctl.backends.pybullet.render import render_setup

    for b in (pybullet_stand, pybullet_rolling):
        img = np.asarray(Image.open(render_setup(b, str(tmp_path / f"{b.task.name}.png"), width=64, height=48)))
        assert img.shape == (48, 64, 3) and img.std() > 5


def test_approach_step_is_an_argument_recorded_in_the_description():
    b = PyBulletBackend(STAND, time_step=1 / 4000, approach_step=1 / 2000)
    assert b.describe()["approach_step"] == 1 / 2000 == b.approach_step
    assert PyBulletBackend(STAND).describe()["approach_step"] == 1 / 1000
    b.close()
    with pytest.raises(ValueError, match="approach step"):
        PyBulletBackend(STAND, time_step=1 / 1000, approach_step=1 / 2000)


def test_inverse_dynamics_holds_the_hanging_arm_still(pybullet_stand):
    """The scene's gravity torques come out right for the upside-down base (PyBullet applies
    gravity in the base frame): torque = ID(q, 0, 0) keeps a bent leg where it is."""
    sc = pybullet_stand.scene
    c = sc.client
    q0 = np.array([0.2, 0.6, 0.1, 1.0, -0.2, 0.3, 0.1])
    sc.reset(q0, np.zeros(7), [3.0, 3.0, 0.11], np.zeros(3), np.zeros(3))
    sc.set_step(pybullet_stand.approach_step)
    for _ in range(300):
        q = [j[0] for j in p.getJointStates(sc.robot, list(range(7)), physicsClientId=c)]
        tau = pybullet_stand.kin.inverse_dynamics(q, [0.0] * 7, [0.0] * 7)
        p.setJointMotorControlArray(sc.robot, list(range(7)), p.TORQUE_CONTROL, forces=tau,
                                    physicsClientId=c)
        p.stepSimulation(physicsClientId=c)
    q = np.array([j[0] for j in p.getJointStates(sc.robot, list(range(7)), physicsClientId=c)])
    assert np.abs(q - q0).max() < 1e-4
    assert abs(tau[1]) > 5.0          # and gravity does pull on the hip


def test_outcomes_and_description_are_json_ready(pybullet_stand, monkeypatch):
    import json

    out = pybullet_stand.trial((), pybullet_stand.h_space.nominal, record=True)
    rec = json.loads(json.dumps(out.to_record()))
    assert rec["feasible"] and len(rec["info"]["ball_pos"]) == len(rec["info"]["ball_t"])
    json.dumps(pybullet_stand.describe())
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="display"):
        PyBulletBackend(STAND, gui=True)


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(5)
