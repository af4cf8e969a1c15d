"""The shared tracker model and the plain fit (kickctl.backends.tracking).

Truths used: the documented order of the random draws, replayed from an identically seeded
generator; closed-form constant-acceleration and ballistic flights, which a least-squares
fit of the right model recovers exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from kickctl.backends.physics import GRAVITY
from kickctl.backends.tracking import TrackerModel, plain_fit, simulate_frames

PLANE = 3.0


def path(v=(6.0, 0.5, 3.0), acc=(0.0, 0.0, -GRAVITY), t_launch=0.2, t_end=1.0, dt=1e-3):
    """A ball at rest at (0, 0, 0.2) launched at t_launch with velocity v under constant acc."""
    t = np.arange(0.0, t_end, dt)
    tau = np.clip(t - t_launch, 0.0, None)
    p = np.array([0.0, 0.0, 0.2]) + np.outer(tau, v) + 0.5 * np.outer(tau ** 2, acc)
    return t, p


def test_draws_follow_the_documented_order():
    t, p = path()
    for model in (TrackerModel(jitter=0.003, dropout=0.0, misid=0.1, misid_jump=0.22, misid_frames=1,
                               random_phase=False),
                  TrackerModel(misid=0.1)):
        drawn = np.random.default_rng(4)
        ft, fp, mis = simulate_frames(t, p, model, drawn, window=(0.3, 0.8))
        rng = np.random.default_rng(4)
        dt = 1.0 / model.rate_hz
        phase = rng.uniform(0, dt) if model.random_phase else 0.0
        grid = np.arange(t[0] + phase, t[-1] + 1e-12, dt)
        grid = grid[(grid >= 0.3) & (grid <= 0.8)]
        want = np.column_stack([np.interp(grid, t, p[:, k]) for k in range(3)])
        want = want + rng.normal(0.0, model.jitter, want.shape)
        starts = np.nonzero(rng.random(len(grid)) < model.misid)[0]
        assert len(starts) > 0
        lengths = rng.integers(1, model.misid_frames + 1, len(starts)) if model.misid_frames > 1 else [1] * len(starts)
        dirs = rng.normal(size=(len(starts), 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        want_mis = np.zeros(len(grid), bool)
        for i, n, d in zip(starts, lengths, dirs):
            want[i:i + n] += model.misid_jump * d
            want_mis[i:i + n] = True
        if model.dropout > 0:
            want[rng.random(len(grid)) < model.dropout] = np.nan
        np.testing.assert_array_equal(ft, grid)
        np.testing.assert_array_equal(fp, want)
        np.testing.assert_array_equal(mis, want_mis)
        assert drawn.random() == rng.random()          # and nothing more was drawn


def test_window_and_phase():
    t, p = path()
    full, fp_full, _ = simulate_frames(t, p, TrackerModel(random_phase=False), None)
    win, fp_win, _ = simulate_frames(t, p, TrackerModel(random_phase=False), None, window=(0.25, 0.5))
    inside = (full >= 0.25) & (full <= 0.5)
    np.testing.assert_array_equal(win, full[inside])
    np.testing.assert_array_equal(fp_win, fp_full[inside])
    assert full[0] == t[0] and np.allclose(np.diff(full), 1 / 120.0)
    # without an rng nothing is random, with one the phase is (if the model has one)
    shifted, _, _ = simulate_frames(t, p, TrackerModel(jitter=0.0, dropout=0.0, misid=0.0), np.random.default_rng(1))
    assert 0.0 < shifted[0] - t[0] < 1 / 120.0
    fixed, _, _ = simulate_frames(t, p, TrackerModel(random_phase=False), np.random.default_rng(1))
    np.testing.assert_array_equal(fixed, full)


def test_quadratic_fit_from_the_launch_recovers_a_constant_acceleration_flight_exactly():
    v, acc = np.array([6.0, 0.5, 3.0]), np.array([-0.8, 0.1, -GRAVITY + 0.3])   # drag-like, not g
    t, p = path(v, acc, dt=1 / 120.0)        # sampled at the frames: no interpolation error
    ft, fp, _ = simulate_frames(t, p, TrackerModel(random_phase=False), None, window=(0.2, 0.9))
    fit = plain_fit(ft, fp, plane_x=PLANE, launch_time=0.2, model="quadratic")
    assert fit.feasible and fit.model == "quadratic" and fit.launch_time == 0.2
    np.testing.assert_allclose(fit.launch_velocity, v, atol=1e-9)
    tc = (-v[0] + np.sqrt(v[0] ** 2 + 2 * acc[0] * PLANE)) / acc[0]       # x(tc) = PLANE
    want = np.array([0.0, 0.2]) + v[1:] * tc + 0.5 * acc[1:] * tc ** 2
    np.testing.assert_allclose(fit.crossing, want, atol=1e-9)
    assert fit.crossing_time == pytest.approx(0.2 + tc, abs=1e-9) and fit.residual_rms < 1e-9
    # the ballistic model (known gravity, no drag) cannot follow it; on a ballistic flight it is exact
    assert plain_fit(ft, fp, plane_x=PLANE, launch_time=0.2).residual_rms > 1000 * fit.residual_rms
    t, p = path(v, dt=1 / 120.0)
    ft, fp, _ = simulate_frames(t, p, TrackerModel(random_phase=False), None, window=(0.2, 0.9))
    fit = plain_fit(ft, fp, plane_x=PLANE, launch_time=0.2)
    tc = PLANE / v[0]
    np.testing.assert_allclose(fit.crossing, [0.5 * tc, 0.2 + 3.0 * tc - 0.5 * GRAVITY * tc ** 2], atol=1e-9)


def test_plain_fit_refusals():
    t, p = path()
    ft, fp, _ = simulate_frames(t, p, TrackerModel(random_phase=False), None)
    # too few frames: one more than the model's parameters per axis is needed
    sel = ft >= 0.3
    assert plain_fit(ft[sel][:3], fp[sel][:3], plane_x=PLANE, launch_time=0.2, model="quadratic").reason == "tracking"
    assert plain_fit(ft[sel][:4], fp[sel][:4], plane_x=PLANE, launch_time=0.2, model="quadratic").feasible
    assert plain_fit(ft[sel][:2], fp[sel][:2], plane_x=PLANE, launch_time=0.2).reason == "tracking"
    assert plain_fit(ft[sel][:3], fp[sel][:3], plane_x=PLANE, launch_time=0.2).feasible
    # a ball going the other way never crosses; its launch velocity is still measured
    t, p = path(v=(-3.0, 0.0, 3.0))
    ft, fp, _ = simulate_frames(t, p, TrackerModel(random_phase=False), None, window=(0.2, 0.8))
    for model in ("quadratic", "ballistic"):
        fit = plain_fit(ft, fp, plane_x=PLANE, launch_time=0.2, model=model)
        assert not fit.feasible and fit.reason == "no_crossing"
        assert fit.launch_velocity == pytest.approx([-3.0, 0.0, 3.0], abs=1e-6)
    # frames from the rest position on, without a launch time: the flight is found in them
    t, p = path()
    ft, fp, _ = simulate_frames(t, p, TrackerModel(random_phase=False), None)
    assert plain_fit(ft, fp, plane_x=PLANE).feasible
    still = np.tile([0.0, 0.0, 0.2], (len(ft), 1))
    assert plain_fit(ft, still, plane_x=PLANE).reason == "missed"
    with pytest.raises(ValueError, match="'ballistic' or 'quadratic'"):
        plain_fit(ft, fp, plane_x=PLANE, model="cubic")
