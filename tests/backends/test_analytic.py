"""The analytic backend against closed forms, an independent integrator and physical invariants."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import minimize

from kickctl.backends import TrialOutcome, make_backend
from kickctl.backends.analytic import DEMO_LAUNCH_VELOCITY, AnalyticBackend, fly_to_plane
from kickctl.backends.physics import drag_per_m
from kickctl.tasks import ROLLING, STAND
from tests.support.flights import reference_flight

G = 9.81


def _x0s(rng, n):
    """Random rolling conditions over the task's declared ranges."""
    lo = np.array([c.low for c in ROLLING.x0])
    hi = np.array([c.high for c in ROLLING.x0])
    return [tuple(v) for v in rng.uniform(lo, hi, (n, 2))]


def _feasible_samples(backend, x0s, n, rng, scale=0.15):
    """Feasible outcomes of kicks drawn around the nominal (scale: std as a fraction of range)."""
    hs = backend.h_space
    nominal = np.array(hs.nominal)
    out = []
    while len(out) < n:
        x0 = x0s[len(out) % len(x0s)]
        h = hs.clip(nominal + rng.normal(0, scale, hs.dim) * (hs.high - hs.low))
        o = backend.trial(x0, h)
        if o.feasible:
            out.append((x0, h, o))
    return out


# ---------------------------------------------------------------------------
# Registry and construction
# ---------------------------------------------------------------------------

def test_registry_builds_the_backend_with_options():
    b = make_backend("analytic", "rolling", noise=0.05, coupling=0.5)
    assert isinstance(b, AnalyticBackend)
    assert b.noise == 0.05 and b.coupling == 0.5
    d = b.describe()
    assert d["backend"] == "analytic" and d["task"] == "rolling"
    assert d["constants"]["restitution"] == b.constants.restitution
    assert d["drag_constant"] == pytest.approx(1.2 * 0.25 * math.pi * 0.11 ** 2 / (2 * 0.43))
    assert len(d["demo_launch_velocity"]) == 3


@pytest.mark.parametrize("bad", [{"noise": -1.0}, {"noise": float("nan")}, {"outlier_rate": 2.0},
                                 {"drag_coefficient": -0.1}, {"flight_steps": 0}])
def test_bad_options_are_refused(bad):
    with pytest.raises(ValueError):
        AnalyticBackend(ROLLING, **bad)


# ---------------------------------------------------------------------------
# Flight: closed form without drag, independent integrator with drag
# ---------------------------------------------------------------------------

def test_drag_free_crossing_is_the_closed_form_parabola():
    b = AnalyticBackend(ROLLING, drag_coefficient=0.0)
    rng = np.random.default_rng(1)
    n_checked = 0
    for x0, h, o in _feasible_samples(b, _x0s(rng, 20), 60, rng):
        if o.info["landed"]:
            continue
        x, y, z = o.info["launch_position"]
        vx, vy, vz = o.launch_velocity
        t = (ROLLING.goal.distance - x) / vx
        assert o.crossing[0] == pytest.approx(y + vy * t, abs=1e-9)
        assert o.crossing[1] == pytest.approx(z + vz * t - 0.5 * G * t * t, abs=1e-9)
        assert o.info["flight_time"] == pytest.approx(t, rel=1e-9)
        n_checked += 1
    assert n_checked > 30


@pytest.mark.parametrize("vel", [(15.0, 0.0, 4.0), (12.0, -5.0, 7.0), (10.0, 3.0, 9.0),
                                 (7.0, 1.0, 8.0), (20.0, 6.0, 3.0)])
def test_drag_flight_matches_an_independent_integrator(vel):
    k = drag_per_m(ROLLING.ball_radius, ROLLING.ball_mass, 0.25)
    pos = (0.01, -0.02, 0.11)
    y, z, t, landed = fly_to_plane(pos, vel, 9.0, k, 0.11)
    assert not landed
    (yr, zr), tr = reference_flight(pos, vel, 9.0, k)
    assert abs(y - yr) < 1e-4 and abs(z - zr) < 1e-4
    assert t == pytest.approx(tr, abs=1e-5)


def test_drag_makes_the_ball_fall_short_but_not_drift_sideways():
    free = AnalyticBackend(ROLLING, drag_coefficient=0.0)
    drag = AnalyticBackend(ROLLING)
    rng = np.random.default_rng(2)
    for x0, h, o in _feasible_samples(drag, _x0s(rng, 10), 40, rng):
        f = free.trial(x0, h)
        # the impact does not care about air: same launch
        np.testing.assert_array_equal(f.launch_velocity, o.launch_velocity)
        # drag acts along the velocity, so the horizontal direction is kept exactly
        assert o.crossing[0] == pytest.approx(f.crossing[0], abs=1e-9)
        if o.info["landed"]:
            assert f.crossing[1] >= o.crossing[1]
        else:
            assert o.crossing[1] < f.crossing[1] - 1e-3
            assert o.info["flight_time"] > f.info["flight_time"]


def test_landed_ball_rolls_in_along_the_ground(analytic_rolling):
    # a flat, fast kick (negative loft: the ground absorbs the downward part)
    o = analytic_rolling.trial((2.0, 0.0), (0.011, 14.0, -0.12, -0.05))
    assert o.feasible and o.info["landed"]
    assert o.launch_velocity[2] == 0.0
    assert o.crossing[1] == ROLLING.ball_radius
    # a feeble one stops before the plane: 0.7 m/s after landing rolls 0.7 m at 0.35 m/s^2
    assert fly_to_plane((0, 0, 0.11), (1.0, 0.0, 0.0), 9.0, 0.0, 0.11) is None
    # and one just fast enough gets there: v^2 = 2 a s after the 70% landing loss
    v = math.sqrt(2 * 0.35 * 9.0) / 0.7
    assert fly_to_plane((0, 0, 0.11), (v * 1.001, 0.0, 0.0), 9.0, 0.0, 0.11) is not None
    assert fly_to_plane((0, 0, 0.11), (v * 0.999, 0.0, 0.0), 9.0, 0.0, 0.11) is None


def test_ball_flying_backward_never_crosses():
    assert fly_to_plane((0, 0, 0.11), (-1.0, 0.0, 3.0), 9.0, 0.01, 0.11) is None
    assert fly_to_plane((0, 0, 0.11), (0.0, 1.0, 3.0), 9.0, 0.01, 0.11) is None


# ---------------------------------------------------------------------------
# Impact: closed form for a central hit, dissipation, geometry
# ---------------------------------------------------------------------------

def test_central_hit_on_a_resting_ball_is_the_restitution_closed_form():
    b = AnalyticBackend(STAND, coupling=0.0)
    c = b.constants
    m, M = STAND.ball_mass, c.foot_mass
    for speed, yaw, loft in [(5.0, 0.0, 0.3), (6.5, 0.3, 0.1), (4.0, -0.4, 0.6)]:
        o = b.trial((), (0.0, speed, yaw, loft))
        d = np.array([math.cos(loft) * math.cos(yaw), math.cos(loft) * math.sin(yaw), math.sin(loft)])
        np.testing.assert_allclose(o.launch_velocity, (1 + c.restitution) * M / (M + m) * speed * d,
                                   rtol=1e-12, atol=1e-12)
        assert o.info["contact_offset"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("zeta", [-0.08, -0.05, -0.02, 0.03])
def test_off_centre_hit_on_a_resting_ball_is_the_oblique_impact_closed_form(zeta):
    # a level, straight swing (yaw 0, loft 0) a height zeta above the ball's centre:
    # contact normal n = (sqrt(rho^2 - zeta^2), 0, -zeta) / rho, rho = r + R_f
    b = AnalyticBackend(STAND, coupling=0.0)
    c = b.constants
    speed, r, m = 5.0, STAND.ball_radius, STAND.ball_mass
    rho = r + c.foot_radius
    n = np.array([math.sqrt(rho ** 2 - zeta ** 2), 0.0, -zeta]) / rho
    delta = c.foot_radius * abs(zeta) / rho                    # contact point to sweet spot
    m_eff = c.foot_mass / (1 + (delta / c.foot_gyration) ** 2)  # the foot twists
    mu = m_eff / (m_eff + m)
    u = np.array([speed, 0.0, 0.0])
    vn = u @ n
    tangential = -u + vn * n                                   # ball relative to foot, tangential part
    want = (1 + c.restitution) * mu * vn * n - c.grip * tangential
    want[2] = max(want[2], 0.0)
    o = b.trial((), (zeta, speed, 0.0, 0.0))
    np.testing.assert_allclose(o.launch_velocity, want, rtol=1e-12, atol=1e-12)
    assert o.info["contact_offset"] == pytest.approx(delta, rel=1e-12)


def test_impact_never_creates_energy_in_the_foot_frame(analytic_rolling):
    # relative speed of ball and foot after <= before (restitution < 1, grip dissipates)
    rng = np.random.default_rng(3)
    for x0, h, o in _feasible_samples(analytic_rolling, _x0s(rng, 20), 80, rng, scale=0.25):
        s, a = x0
        _, speed, yaw, loft = h
        u = speed * np.array([math.cos(loft) * math.cos(yaw), math.cos(loft) * math.sin(yaw), math.sin(loft)])
        vb = np.array([-s * math.sin(a), s * math.cos(a), 0.0])
        v = o.launch_velocity
        if v[2] == 0.0:
            continue  # ground reaction clipped the launch
        assert np.linalg.norm(v - u) <= np.linalg.norm(vb - u) + 1e-12


def test_off_centre_hits_lose_energy(analytic_stand):
    # impact height away from the ball's centre: monotonically less launch speed
    zs = np.linspace(0.0, 0.08, 9)
    for sign in (1, -1):
        speeds = [np.linalg.norm(analytic_stand.trial((), (sign * z, 5.5, 0.0, 0.3)).launch_velocity) for z in zs]
        assert all(np.diff(speeds) < 0), speeds


def test_hitting_below_centre_lofts_the_ball(analytic_stand):
    zs = np.linspace(-0.08, 0.08, 9)
    elev = [math.atan2(o.launch_velocity[2], o.launch_velocity[0])
            for o in (analytic_stand.trial((), (z, 5.5, 0.0, 0.3)) for z in zs)]
    assert all(np.diff(elev) < 0)


def test_incoming_ball_changes_the_launch(analytic_rolling):
    # same h, different incoming speed/angle: different launch (what stages 1-2 compensate)
    h = analytic_rolling.h_space.nominal
    v1 = analytic_rolling.trial((1.0, 0.0), h).launch_velocity
    v4 = analytic_rolling.trial((4.0, 0.0), h).launch_velocity
    va = analytic_rolling.trial((2.5, 0.7), h).launch_velocity
    vb = analytic_rolling.trial((2.5, -0.7), h).launch_velocity
    assert v4[1] - v1[1] > 1.0        # a faster ball across the face carries more of its sideways speed
    assert np.linalg.norm(va - vb) > 0.5


# ---------------------------------------------------------------------------
# Monotone sweeps over the documented ranges
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("x0", [(1.0, 0.0), (2.5, -0.7), (4.0, 0.7), (4.0, 0.0)])
def test_yaw_sweep_moves_the_crossing_monotonically_left(analytic_rolling, x0):
    hs = analytic_rolling.h_space
    tau, speed, _, loft = hs.nominal
    yaws = np.linspace(hs.components[2].low, hs.components[2].high, 25)
    ys = []
    for yaw in yaws:
        o = analytic_rolling.trial(x0, (tau, speed, yaw, loft))
        if o.feasible:
            ys.append(o.crossing[0])
    assert len(ys) >= 20
    assert all(np.diff(ys) > 0)
    assert ys[0] < ROLLING.goal.y_range[0] < ROLLING.goal.y_range[1] < ys[-1]


def test_stand_yaw_sweep_and_mirror_symmetry():
    b = AnalyticBackend(STAND, coupling=0.0)
    hs = b.h_space
    yaws = np.linspace(hs.components[2].low, hs.components[2].high, 21)
    out = [b.trial((), (0.0, 5.5, yaw, 0.33)) for yaw in yaws]
    ys = [o.crossing[0] for o in out]
    assert all(np.diff(ys) > 0) and ys[0] < -1.0 and ys[-1] > 1.0
    # without the yaw->height coupling the stand is mirror-symmetric in y
    for o, m in zip(out, out[::-1]):
        assert o.crossing[0] == pytest.approx(-m.crossing[0], abs=1e-12)
        assert o.crossing[1] == pytest.approx(m.crossing[1], abs=1e-12)


@pytest.mark.parametrize("task,x0", [(ROLLING, (1.0, 0.0)), (ROLLING, (4.0, 0.7)),
                                     (ROLLING, (2.5, -0.7)), (STAND, ())])
def test_loft_sweep_moves_the_crossing_monotonically_up(task, x0):
    b = AnalyticBackend(task)
    hs = b.h_space
    h = list(hs.nominal)
    lofts = np.linspace(hs.components[3].low, hs.components[3].high, 29)
    zs = []
    for loft in lofts:
        h[3] = loft
        o = b.trial(x0, h)
        assert o.feasible, (loft, o.reason)
        zs.append(o.crossing[1])
    dz = np.diff(zs)
    assert np.all(dz >= 0)                  # plateau at z = r for flat kicks, then rising
    flying = np.array(zs[1:]) > task.ball_radius + 1e-9
    assert np.all(dz[flying] > 0)
    assert zs[0] == task.ball_radius and zs[-1] > task.goal.height


# ---------------------------------------------------------------------------
# The infeasible region
# ---------------------------------------------------------------------------

def test_kick_timed_too_far_off_misses(analytic_rolling):
    hs = analytic_rolling.h_space
    tau, speed, yaw, loft = hs.nominal
    for t in (hs.components[0].low, hs.components[0].high):
        o = analytic_rolling.trial((4.0, 0.0), (t, speed, yaw, loft))
        assert not o.feasible and o.reason == "missed" and not o.contact
        assert np.all(np.isnan(o.xf))
    assert analytic_rolling.trial((4.0, 0.0), hs.nominal).feasible
    # a slow ball is hit over the whole timing range
    for t in np.linspace(hs.components[0].low, hs.components[0].high, 7):
        assert analytic_rolling.trial((1.0, 0.0), (t, speed, yaw, loft)).feasible


def test_miss_boundary_is_the_foot_half_width(analytic_rolling):
    # bisect the timing at which the ball leaves the face: the last contact sits at the edge
    hs = analytic_rolling.h_space
    _, speed, yaw, loft = hs.nominal
    lo, hi = hs.nominal[0], hs.components[0].high
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if analytic_rolling.trial((4.0, 0.0), (mid, speed, yaw, loft)).feasible:
            lo = mid
        else:
            hi = mid
    o = analytic_rolling.trial((4.0, 0.0), (lo, speed, yaw, loft))
    assert o.info["contact_offset"] == pytest.approx(analytic_rolling.constants.foot_half_width, abs=1e-9)


def test_stand_impact_height_beyond_the_face_misses(analytic_stand):
    assert analytic_stand.trial((), (0.1, 5.5, 0.0, 0.33)).reason == "missed"
    assert analytic_stand.trial((), (-0.1, 5.5, 0.0, 0.33)).reason == "missed"


def test_h_outside_the_space_is_infeasible_not_an_error(analytic_rolling):
    hs = analytic_rolling.h_space
    for i in range(hs.dim):
        h = np.array(hs.nominal)
        h[i] = hs.high[i] + 1e-9
        o = analytic_rolling.trial((2.0, 0.0), h)
        assert not o.feasible and o.reason == "out_of_range"
    h = np.array(hs.nominal)
    h[1] = np.nan
    assert analytic_rolling.trial((2.0, 0.0), h).reason == "out_of_range"


def test_wrong_lengths_raise(analytic_rolling, analytic_stand):
    with pytest.raises(ValueError):
        analytic_rolling.trial((2.0,), analytic_rolling.h_space.nominal)
    with pytest.raises(ValueError):
        analytic_stand.trial((2.0, 0.0), analytic_stand.h_space.nominal)
    with pytest.raises(ValueError):
        analytic_rolling.trial((2.0, 0.0), analytic_rolling.h_space.nominal[:3])


def test_most_of_the_box_is_feasible_and_near_a_working_kick_almost_all(analytic_rolling, analytic_stand,
                                                                       global_random_seed):
    rng = np.random.default_rng(global_random_seed)
    for b, x0s in ((analytic_rolling, _x0s(rng, 50)), (analytic_stand, [()])):
        hs = b.h_space
        h = rng.uniform(hs.low, hs.high, (1000, hs.dim))
        feas = np.mean([b.trial(x0s[i % len(x0s)], hh).feasible for i, hh in enumerate(h)])
        assert feas > 0.75, (b.task.name, feas)
        for d in b.demonstrations():
            ok = [b.trial(d.x0, hs.clip(np.array(d.h) + rng.normal(0, 0.03, hs.dim) * (hs.high - hs.low))).feasible
                  for _ in range(50)]
            assert np.mean(ok) >= 0.9


def test_reasonable_kicks_land_inside_the_declared_xf_ranges(analytic_rolling, analytic_stand, global_random_seed):
    rng = np.random.default_rng(global_random_seed)
    for b, x0s in ((analytic_rolling, _x0s(rng, 20)), (analytic_stand, [()])):
        lo = np.array([c.low for c in b.task.xf])
        hi = np.array([c.high for c in b.task.xf])
        for x0, h, o in _feasible_samples(b, x0s, 100, rng, scale=0.1):
            assert np.all(o.xf[:3] >= lo[:3]) and np.all(o.xf[:3] <= hi[:3]), (h, o.xf)


# ---------------------------------------------------------------------------
# Determinism and noise
# ---------------------------------------------------------------------------

def test_same_inputs_give_identical_floats():
    a, b = AnalyticBackend(ROLLING), AnalyticBackend(ROLLING)
    rng = np.random.default_rng(6)
    for x0, h, o in _feasible_samples(a, _x0s(rng, 10), 20, rng):
        a.trial((3.0, 0.5), (0.0, 12.0, 0.2, 0.2))  # unrelated trials in between change nothing
        for again in (a.trial(x0, h), b.trial(x0, h)):
            assert again.launch_velocity.tobytes() == o.launch_velocity.tobytes()
            assert again.crossing.tobytes() == o.crossing.tobytes()


def test_a_fresh_process_gives_the_same_floats(analytic_rolling):
    code = ("import numpy as np; from kickctl.backends.analytic import AnalyticBackend; "
            "from kickctl.tasks import ROLLING; b = AnalyticBackend(ROLLING, noise=0.05); "
            "o = b.trial((3.1, -0.4), (0.012, 12.5, 0.1, 0.2), np.random.default_rng(42)); "
            "print(*[float(v).hex() for v in o.xf])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    here = AnalyticBackend(ROLLING, noise=0.05).trial((3.1, -0.4), (0.012, 12.5, 0.1, 0.2),
                                                       np.random.default_rng(42))
    assert out.split() == [float(v).hex() for v in here.xf]


def test_noise_only_with_an_rng_and_reproducible_with_the_same_seed():
    clean = AnalyticBackend(ROLLING)
    noisy = AnalyticBackend(ROLLING, noise=0.1)
    x0, h = (2.5, 0.0), clean.h_space.nominal
    truth = clean.trial(x0, h)
    no_rng = noisy.trial(x0, h)
    assert no_rng.crossing.tobytes() == truth.crossing.tobytes()
    # an rng but no noise configured: noise-free too, and the rng is not consumed
    g = np.random.default_rng(7)
    assert clean.trial(x0, h, g).crossing.tobytes() == truth.crossing.tobytes()
    assert g.random() == np.random.default_rng(7).random()
    a = noisy.trial(x0, h, np.random.default_rng([1, 2, 3]))
    b = noisy.trial(x0, h, np.random.default_rng([1, 2, 3]))
    assert a.crossing.tobytes() == b.crossing.tobytes()
    assert a.launch_velocity.tobytes() == b.launch_velocity.tobytes()
    assert not np.array_equal(a.crossing, truth.crossing)


def test_noise_statistics_match_the_option(global_random_seed):
    noise = 0.1
    b = AnalyticBackend(ROLLING, noise=noise)
    x0, h = (2.5, 0.0), b.h_space.nominal
    truth = b.trial(x0, h)
    rng = np.random.default_rng(global_random_seed)
    outs = [b.trial(x0, h, rng) for _ in range(4000)]
    err = np.array([o.crossing - truth.crossing for o in outs])
    np.testing.assert_allclose(err.std(axis=0), noise, rtol=0.06)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=4 * noise / math.sqrt(4000))
    dv = np.array([o.launch_velocity - truth.launch_velocity for o in outs])
    sv = noise / ROLLING.goal.distance * np.linalg.norm(truth.launch_velocity)
    np.testing.assert_allclose(dv.std(axis=0), sv, rtol=0.06)


def test_outliers_jump_one_ball_diameter(global_random_seed):
    b = AnalyticBackend(STAND, outlier_rate=0.5)
    truth = b.trial((), b.h_space.nominal)
    rng = np.random.default_rng(global_random_seed)
    jumps = [np.linalg.norm(b.trial((), b.h_space.nominal, rng).crossing - truth.crossing) for _ in range(400)]
    jumps = np.array(jumps)
    assert np.all((jumps == 0) | np.isclose(jumps, 2 * STAND.ball_radius, rtol=1e-12))
    assert 0.4 < np.mean(jumps > 0) < 0.6


# ---------------------------------------------------------------------------
# Coupling
# ---------------------------------------------------------------------------

def test_coupling_option_scales_only_the_yaw_timing_term():
    plain = AnalyticBackend(ROLLING, coupling=0.0)
    coupled = AnalyticBackend(ROLLING, coupling=1.0)
    tau, speed, yaw, loft = plain.h_space.nominal
    x0 = (3.0, 0.2)
    # yaw 0: nothing to couple
    assert plain.trial(x0, (tau, speed, 0.0, loft)).crossing.tobytes() ==\
        coupled.trial(x0, (tau, speed, 0.0, loft)).crossing.tobytes()
    # yaw != 0: the coupled kick is the uncoupled kick with the timing shifted
    shift = coupled.constants.yaw_timing * 0.3
    a = coupled.trial(x0, (tau, speed, 0.3, loft))
    b = plain.trial(x0, (tau + shift, speed, 0.3, loft))
    np.testing.assert_allclose(a.crossing, b.crossing, atol=1e-12)
    assert np.linalg.norm(a.crossing - plain.trial(x0, (tau, speed, 0.3, loft)).crossing) > 0.01


# ---------------------------------------------------------------------------
# Demonstrations, nominal, reachability
# ---------------------------------------------------------------------------

def test_rolling_demonstrations_share_one_launch_velocity(analytic_rolling):
    demos = analytic_rolling.demonstrations()
    assert 4 <= len(demos) <= 6
    speeds = sorted(d.x0[0] for d in demos)
    assert speeds[0] == 1.0 and speeds[-1] == 4.0
    assert all(d.x0[1] == 0.0 for d in demos)
    outs = [analytic_rolling.trial(d.x0, d.h) for d in demos]
    assert all(o.feasible and o.in_goal for o in outs)
    v = np.array([o.launch_velocity for o in outs])
    spread = np.linalg.norm(v - v.mean(axis=0), axis=1).max()
    assert spread < 0.02 * np.linalg.norm(v.mean(axis=0))
    # ... and it is the documented one, which a regimen's stage 1 can target exactly
    np.testing.assert_allclose(v, np.tile(DEMO_LAUNCH_VELOCITY, (len(demos), 1)), atol=1e-6)
    assert analytic_rolling.describe()["demo_launch_velocity"] == list(DEMO_LAUNCH_VELOCITY)
    # toward the goal centre
    centre = np.array([0.0, ROLLING.goal.height / 2])
    assert all(np.linalg.norm(o.crossing - centre) < 0.3 for o in outs)
    # the demonstrations really differ: the learner has something to learn
    hs = np.array([d.h for d in demos])
    assert np.ptp(hs[:, 2]) > 0.05


def test_stand_demonstrations_land_near_the_goal_centre(analytic_stand):
    demos = analytic_stand.demonstrations()
    assert 3 <= len(demos) <= 5
    centre = np.array([0.0, STAND.goal.height / 2])
    for d in demos:
        o = analytic_stand.trial(d.x0, d.h)
        assert o.feasible and o.in_goal
        assert np.linalg.norm(o.crossing - centre) < 0.45


def test_solve_inverts_the_model(analytic_rolling, analytic_stand):
    rng = np.random.default_rng(11)
    for x0 in _x0s(rng, 4):
        target = rng.uniform([-3.0, 0.4], [3.0, 2.2])
        h = analytic_rolling.solve(x0, crossing=target)
        assert analytic_rolling.h_space.contains(h)
        np.testing.assert_allclose(analytic_rolling.trial(x0, h).crossing, target, atol=1e-8)
    h = analytic_stand.solve((), launch=(7.0, 1.0, 3.0), free=(1, 2, 3))
    np.testing.assert_allclose(analytic_stand.trial((), h).launch_velocity, (7.0, 1.0, 3.0), atol=1e-8)
    with pytest.raises(ValueError):
        analytic_stand.solve(())
    with pytest.raises(ValueError):
        analytic_stand.solve((), launch=(7.0, 0, 3), crossing=(0, 0.5))
    with pytest.raises(RuntimeError):
        analytic_stand.solve((), crossing=(0.0, 5.0))  # out of reach inside the h box


def test_nominal_kicks_near_the_middle_of_the_goal(analytic_rolling, analytic_stand):
    for b, x0 in ((analytic_rolling, (2.5, 0.0)), (analytic_stand, ())):
        o = b.trial(x0, b.h_space.nominal)
        centre = np.array([0.0, b.task.goal.height / 2])
        assert o.in_goal and np.linalg.norm(o.crossing - centre) < 0.1 * b.task.goal.width


def test_staged_decomposition_leaves_a_small_residual(analytic_rolling):
    # Perfect stages 1-2 (every ball launched along the demonstrations' velocity, solved
    # per condition), then one yaw correction for a wide target, the same for every
    # condition (the width stage sees no x0): the best such correction cannot serve
    # every incoming ball (weak coupling), but it misses by well under a metre.
    lo, hi = analytic_rolling.h_space.low, analytic_rolling.h_space.high
    conds = [(s, a) for s in (1.0, 2.5, 4.0) for a in (-math.pi / 4, 0.0, math.pi / 4)]
    base = {x0: np.array(analytic_rolling.solve(x0, launch=DEMO_LAUNCH_VELOCITY)) for x0 in conds}
    for x0, h in base.items():
        np.testing.assert_allclose(analytic_rolling.trial(x0, h).launch_velocity, DEMO_LAUNCH_VELOCITY, atol=1e-6)
    target = 3.0

    def errors(dyaw):
        return np.array([analytic_rolling.trial(x0, np.clip(h + [0, 0, dyaw, 0], lo, hi)).crossing[0] - target
                         for x0, h in base.items()])

    best = min(np.linspace(0.2, 0.45, 51), key=lambda d: np.sum(errors(d) ** 2))
    worst = np.max(np.abs(errors(best)))
    assert 0.1 < worst < 0.6


def _reach(b, x0, target):
    """Least goal-plane distance to ``target`` found by a coarse grid over h and a local polish."""
    hs = b.h_space
    lo, hi = hs.low, hs.high

    def dist(h):
        o = b.trial(x0, h)
        return math.hypot(*(o.crossing - target)) if o.feasible else 1e3

    grid = [np.linspace(c.low, c.high, 6) for c in hs.components]
    h0 = min(itertools.product(*grid), key=dist)
    res = minimize(lambda u: dist(lo + np.clip(u, 0, 1) * (hi - lo)), (np.array(h0) - lo) / (hi - lo),
                   method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-4, "maxfev": 400})
    return min(dist(h0), res.fun)


def test_every_goal_corner_is_reachable_for_random_conditions(analytic_rolling, analytic_stand, global_random_seed):
    rng = np.random.default_rng(global_random_seed)
    corners = [(s, a) for s in (1.0, 4.0) for a in (-math.pi / 4, math.pi / 4)]
    cases = [(analytic_rolling, x0) for x0 in _x0s(rng, 2) + corners]
    cases.append((analytic_stand, ()))
    for b, x0 in cases:
        g = b.task.goal
        for y, z in itertools.product(g.y_range, g.z_range):
            # the ball's centre cannot cross below one radius: the bottom corners are a radius away
            best = _reach(b, x0, np.array([y, z]))
            assert best < (b.task.ball_radius if z == 0 else 0.0) + 0.05, (b.task.name, x0, y, z, best)


# ---------------------------------------------------------------------------
# Record
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("task,x0,h", [(ROLLING, (3.0, 0.5), None), (STAND, (), None),
                                       (ROLLING, (2.0, 0.0), (0.011, 14.0, -0.12, -0.05))])
def test_record_holds_the_ball_trajectory_to_the_crossing(task, x0, h):
    b = AnalyticBackend(task)
    h = b.h_space.nominal if h is None else h
    plain = b.trial(x0, h)
    o = b.trial(x0, h, record=True)
    assert o.crossing.tobytes() == plain.crossing.tobytes()  # recording changes nothing
    t, pos = o.info["ball_t"], o.info["ball_pos"]
    assert pos.shape == (len(t), 3) and np.all(np.diff(t) > 0)
    assert pos[-1, 0] == pytest.approx(task.goal.distance)
    np.testing.assert_allclose(pos[-1, 1:], o.crossing, atol=1e-12)
    assert t[-1] - o.info["contact_time"] == pytest.approx(o.info["flight_time"])
    assert np.all(pos[:, 2] >= task.ball_radius - 1e-12)
    if task is ROLLING:
        s, a = x0
        before = t < o.info["contact_time"]
        step = np.diff(pos[before], axis=0)
        direction = step / np.linalg.norm(step, axis=1, keepdims=True)
        np.testing.assert_allclose(direction, np.tile([-math.sin(a), math.cos(a), 0.0], (len(step), 1)),
                                   atol=1e-12)
        speed = np.linalg.norm(step, axis=1) / np.diff(t[before])
        assert np.all(np.diff(speed) < 0) and speed[-1] > s  # decelerating toward the spot
    # the record is JSON-ready and reads back
    rec = json.loads(json.dumps(o.to_record(), allow_nan=False))
    assert len(rec["info"]["ball_pos"]) == len(t)
    back = TrialOutcome.from_record(rec)
    assert back.crossing.tobytes() == o.crossing.tobytes() and back.in_goal == o.in_goal


def test_infeasible_outcomes_serialise_without_nan(analytic_rolling):
    for h in ((0.04, 11.0, -0.12, 0.3), (1.0, 11.0, -0.12, 0.3)):
        o = analytic_rolling.trial((4.0, 0.0), h)
        assert not o.feasible
        rec = json.loads(json.dumps(o.to_record(), allow_nan=False))
        assert rec["crossing"] == [None, None] and rec["reason"] in ("missed", "out_of_range")
