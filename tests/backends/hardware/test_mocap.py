"""The robust flight fit against independently simulated flights (quadratic drag, bounces)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kickctl.backends.hardware.mocap import fit_flight
from kickctl.backends.tracking import TrackerModel, plain_fit, simulate_frames

PLANE = 3.0
R = 0.11


def true_flight(v, *, k=0.035, rest=(0.0, 0.0, 0.2), t_kick=0.3, t_end=1.6, dt=5e-4, e=0.5):
    """Ball at rest, then launched with velocity v: quadratic drag a = g - k|v|v (RK4),
    bouncing off the ground with restitution e. Returns (t, pos, crossing (y, z) or None)."""
    g = np.array([0.0, 0.0, -9.81])

    def acc(vel):
        return g - k * np.linalg.norm(vel) * vel

    n = int(round(t_end / dt)) + 1
    ts = np.arange(n) * dt
    ps = np.empty((n, 3))
    p = np.array(rest, float)
    vel = np.zeros(3)
    launched = False
    crossing = None
    for i, t in enumerate(ts):
        ps[i] = p
        if not launched and t >= t_kick:
            vel, launched = np.array(v, float), True
        if launched:
            k1v, k1p = acc(vel), vel
            k2v, k2p = acc(vel + dt / 2 * k1v), vel + dt / 2 * k1v
            k3v, k3p = acc(vel + dt / 2 * k2v), vel + dt / 2 * k2v
            k4v, k4p = acc(vel + dt * k3v), vel + dt * k3v
            p_new = p + dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
            vel = vel + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            if crossing is None and p[0] < PLANE <= p_new[0]:
                w = (PLANE - p[0]) / (p_new[0] - p[0])
                crossing = (p + w * (p_new - p))[1:]
            p = p_new
            if p[2] < R and vel[2] < 0:
                p[2] = R + (R - p[2])
                vel[2] = -e * vel[2]
    return ts, ps, crossing


def flight_set(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        v = [rng.uniform(5.0, 8.0), rng.uniform(-1.5, 1.5), rng.uniform(1.5, 3.5)]
        ts, ps, c = true_flight(v)
        if c is not None:
            out.append((ts, ps, c, np.array(v)))
    return out


@pytest.fixture(scope="module")
def noisy_results():
    """40 seeded flights seen by the paper-like tracker: robust and plain errors (m)."""
    rng = np.random.default_rng(2024)
    rows = []
    for ts, ps, c, v in flight_set(40, seed=7):
        ft, fp, mis = simulate_frames(ts, ps, TrackerModel(), rng)
        f = fit_flight(ft, fp, plane_x=PLANE, ball_radius=R)
        g = plain_fit(ft, fp, plane_x=PLANE)
        rows.append((f, g, c, v, mis))
    return rows


def test_robust_crossing_within_2cm_where_plain_fit_is_not(noisy_results):
    robust = np.array([np.hypot(*(f.crossing - c)) for f, _, c, _, _ in noisy_results])
    plain = np.array([np.hypot(*(g.crossing - c)) if g.feasible else np.inf for _, g, c, _, _ in noisy_results])
    assert all(f.feasible for f, *_ in noisy_results)
    assert robust.max() < 0.02, robust.max()
    assert np.median(robust) < 0.005
    # the plain fit is much worse: typically off by several cm, most flights by more than 2 cm
    assert np.median(plain) > 0.05
    assert np.mean(plain > 0.02) > 0.5
    assert np.mean(robust < plain) > 0.9


def test_misidentified_frames_are_rejected(noisy_results):
    for f, _, _, _, mis in noisy_results:
        # a misidentified frame is ~0.22 m off the arc at its time: never an inlier
        assert not np.any(f.inliers & mis), "a misidentified frame was kept"
        assert f.n_inliers >= 0.7 * f.n_frames
        assert f.residual_rms < 0.008           # about the jitter (2 mm per axis), not the 22 cm jumps


def test_launch_velocity_is_measured(noisy_results):
    errs = [np.linalg.norm(f.launch_velocity - v) for f, _, _, v, _ in noisy_results]
    assert np.median(errs) < 0.1 and max(errs) < 0.4


def test_exact_frames_give_exact_crossing_and_drag_is_detected():
    ts, ps, c, v = flight_set(1, seed=3)[0]
    ft, fp, _ = simulate_frames(ts, ps, TrackerModel(), None)
    f = fit_flight(ft, fp, plane_x=PLANE, ball_radius=R)
    assert f.feasible and np.hypot(*(f.crossing - c)) < 0.003
    assert f.model == "drag" and f.drag > 0
    # without drag in the world, the ballistic model is kept
    ts2, ps2, c2 = true_flight(v, k=0.0)
    ft2, fp2, _ = simulate_frames(ts2, ps2, TrackerModel(), None)
    f2 = fit_flight(ft2, fp2, plane_x=PLANE, ball_radius=R)
    assert f2.feasible and np.hypot(*(f2.crossing - c2)) < 1e-3
    assert f2.model == "ballistic"


def test_dropped_frames_are_tolerated():
    rng = np.random.default_rng(11)
    ts, ps, c, _ = flight_set(1, seed=5)[0]
    heavy = TrackerModel(dropout=0.3, misid=0.0)
    ft, fp, _ = simulate_frames(ts, ps, heavy, rng)
    f = fit_flight(ft, fp, plane_x=PLANE, ball_radius=R)
    assert f.n_dropped > 0.2 * len(ft)
    assert f.feasible and np.hypot(*(f.crossing - c)) < 0.01


def test_bounce_before_the_plane_is_followed():
    # low, fast kick that lands before x = 3 m and bounces through the plane
    ts, ps, c = true_flight([7.0, 0.3, 1.2])
    first_land = np.nonzero((ps[1:, 2] < R + 1e-3) & (ts[1:] > 0.35))[0]
    assert len(first_land) and ps[first_land[0], 0] < PLANE - 0.3     # it really bounces first
    ft, fp, _ = simulate_frames(ts, ps, TrackerModel(), np.random.default_rng(1))
    f = fit_flight(ft, fp, plane_x=PLANE, ball_radius=R)
    assert f.feasible and f.arcs >= 2
    assert np.hypot(*(f.crossing - c)) < 0.03


def test_a_ball_that_never_moves_is_a_miss():
    t = np.arange(0, 1.5, 1 / 120)
    p = np.tile([0.0, 0.0, 0.2], (len(t), 1)) + np.random.default_rng(0).normal(0, 0.002, (len(t), 3))
    f = fit_flight(t, p, plane_x=PLANE)
    assert not f.feasible and f.reason == "missed"


def test_a_short_kick_does_not_cross():
    ts, ps, c = true_flight([1.5, 0.0, 0.5])
    assert c is None
    ft, fp, _ = simulate_frames(ts, ps, TrackerModel(), None)
    f = fit_flight(ft, fp, plane_x=PLANE, ball_radius=R)
    assert not f.feasible and f.reason in ("no_crossing", "tracking")


def test_garbage_frames_are_infeasible_tracking():
    rng = np.random.default_rng(4)
    t = np.arange(0, 1.5, 1 / 120)
    p = np.column_stack([np.linspace(0, 4, len(t)), np.zeros(len(t)), np.full(len(t), 0.5)])
    p[5:] += rng.uniform(-0.5, 0.5, (len(t) - 5, 3))      # no arc anywhere
    p[:5] = [0.0, 0.0, 0.2]
    f = fit_flight(t, p, plane_x=PLANE)
    assert not f.feasible and f.reason == "tracking"


def test_fit_is_deterministic():
    ts, ps, _, _ = flight_set(1, seed=9)[0]
    ft, fp, _ = simulate_frames(ts, ps, TrackerModel(), np.random.default_rng(3))
    a = fit_flight(ft, fp, plane_x=PLANE)
    b = fit_flight(ft, fp, plane_x=PLANE)
    assert np.array_equal(a.crossing, b.crossing) and a.n_inliers == b.n_inliers


def test_tracker_model_statistics(global_random_seed):
    t = np.arange(0, 20, 1e-3)
    p = np.zeros((len(t), 3))
    m = TrackerModel(jitter=0.002, dropout=0.05, misid=0.02, misid_jump=0.22, misid_frames=1)
    ft, fp, mis = simulate_frames(t, p, m, np.random.default_rng(global_random_seed))
    assert abs(1 / np.median(np.diff(ft)) - 120) < 1e-6
    drop = np.isnan(fp[:, 0])
    # rates within four standard errors of a binomial proportion over the n frames (the bounds 0.01 and 0.006
    # this test had were 2.2 and 2.1 standard errors: each fails for about one seed in thirty)
    n = len(ft)

    def se(p):
        return math.sqrt(p * (1 - p) / n)

    assert abs(drop.mean() - 0.05) < 4 * se(0.05)
    good = ~drop & ~mis
    assert abs(fp[good].std() - 0.002) < 2e-4
    jumps = np.linalg.norm(fp[~drop & mis], axis=1)
    assert abs(mis.mean() - 0.02) < 4 * se(0.02) and np.allclose(jumps, 0.22, atol=0.01)


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(4)
