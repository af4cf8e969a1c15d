"""The safety envelope: each kind of violation is caught, with the right joint; smooth moves pass."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kickctl.backends.hardware.envelope import LBR4_LIMITS, SafetyEnvelope, Workspace
from kickctl.backends.limits import JointLimits

RATE = 1000.0


def min_jerk(amplitude, duration, rate=RATE, start=None):
    """A minimum-jerk (quintic) move from `start` by `amplitude` (per joint), rest to rest."""
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    s = t / duration
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    start = np.zeros(7) if start is None else np.asarray(start, float)
    return t, start + np.outer(shape, amplitude)


def peaks(amplitude, duration):
    """Closed-form peaks of a minimum-jerk move: velocity 15/8 A/T, acceleration 10/sqrt(3) A/T^2,
    jerk 60 A/T^3."""
    a = np.abs(amplitude)
    return 1.875 * a / duration, 10 / math.sqrt(3) * a / duration**2, 60 * a / duration**3


def kinds(res):
    return {(v["kind"], v.get("joint")) for v in res.violations}


def test_smooth_move_inside_the_limits_passes():
    amp = np.array([0.5, -0.4, 0.3, 0.2, -0.2, 0.1, 0.3])
    t, q = min_jerk(amp, 2.0)
    v, a, j = peaks(amp, 2.0)
    assert np.all(v < LBR4_LIMITS.velocity) and np.all(a < LBR4_LIMITS.acceleration)
    assert np.all(j < LBR4_LIMITS.jerk)
    res = SafetyEnvelope().check(t, q, current_q=np.zeros(7))
    assert res.ok, res.reason
    assert res.samples == len(t) and res.duration == pytest.approx(2.0)


def test_velocity_limit_is_found_at_the_right_joint_and_matches_closed_form():
    amp = np.zeros(7)
    amp[2] = 1.0
    duration = 0.8                              # peak speed 2.34 rad/s > 128 deg/s = 2.23 rad/s
    t, q = min_jerk(amp, duration)
    res = SafetyEnvelope(workspace=None).check(t, q, np.zeros(7))
    assert not res.ok
    vel = [v for v in res.violations if v["kind"] == "velocity"]
    assert [v["joint"] for v in vel] == ["a3"]
    assert vel[0]["value"] == pytest.approx(peaks(amp, duration)[0][2], rel=1e-3)
    assert vel[0]["time"] == pytest.approx(duration / 2, abs=0.01)
    assert "a3" in res.reason and "velocity" in res.reason


def test_acceleration_and_jerk_limits():
    lim = JointLimits(LBR4_LIMITS.names, LBR4_LIMITS.lower, LBR4_LIMITS.upper,
                      velocity=np.full(7, 100.0), acceleration=np.full(7, 5.0), jerk=np.full(7, 1e6))
    amp = np.zeros(7)
    amp[4] = 0.5
    t, q = min_jerk(amp, 0.7)                   # peak acceleration 5.9 rad/s^2
    res = SafetyEnvelope(lim, workspace=None).check(t, q, np.zeros(7))
    assert kinds(res) == {("acceleration", "a5")}
    lim_j = JointLimits(lim.names, lim.lower, lim.upper, np.full(7, 100.0), np.full(7, 100.0), np.full(7, 50.0))
    res = SafetyEnvelope(lim_j, workspace=None).check(t, q, np.zeros(7))
    assert kinds(res) == {("jerk", "a5")}     # 60 * 0.5 / 0.343 = 87 rad/s^3
    assert res.violations[0]["value"] == pytest.approx(peaks(amp, 0.7)[2][4], rel=0.02)


def test_abrupt_start_or_stop_is_caught():
    # a constant-velocity sweep: fine in speed, but it starts and ends moving
    t = np.arange(501) / RATE
    q = np.zeros((501, 7))
    q[:, 0] = 1.0 * t
    res = SafetyEnvelope(workspace=None).check(t, q, np.zeros(7))
    assert ("acceleration", "a1") in kinds(res) and ("jerk", "a1") in kinds(res)
    assert ("velocity", "a1") not in kinds(res)


def test_position_limit():
    amp = np.zeros(7)
    amp[1] = math.radians(125)                  # a2 is limited to +-120 deg
    t, q = min_jerk(amp, 3.0)
    res = SafetyEnvelope(workspace=None).check(t, q, np.zeros(7))
    assert ("position", "a2") in kinds(res)
    assert res.violations[0]["value"] == pytest.approx(math.radians(125))


def test_continuity_with_the_current_pose():
    t, q = min_jerk(np.full(7, 0.1), 2.0, start=np.full(7, 0.2))
    env = SafetyEnvelope(workspace=None)
    assert env.check(t, q, np.full(7, 0.2)).ok
    assert env.check(t, q, np.full(7, 0.2 + math.radians(0.4))).ok
    res = env.check(t, q, np.full(7, 0.2) + np.array([0, 0, 0, math.radians(2), 0, 0, 0]))
    assert kinds(res) == {("continuity", "a4")}
    no_pose = env.check(t, q, None)
    assert no_pose.ok and any("continuity" in n for n in no_pose.notes)


def test_workspace_box_for_the_foot():
    def foot(q):                                # a 1 m link turning about y from straight down
        return np.array([math.sin(q[1]), 0.0, 1.2 - math.cos(q[1])])

    ws = Workspace(low=(-1.5, -1.0, 0.05), high=(0.8, 1.0, 2.0))
    env = SafetyEnvelope(workspace=ws, foot_position=foot)
    amp = np.zeros(7)
    amp[1] = 0.5                                # foot x up to 0.48 m: inside
    t, q = min_jerk(amp, 2.0)
    assert env.check(t, q, np.zeros(7)).ok
    amp[1] = 1.2                                # foot x up to 0.93 m: outside
    t, q = min_jerk(amp, 3.0)
    res = env.check(t, q, np.zeros(7))
    assert kinds(res) == {("workspace", None)}
    x = res.violations[0]["value"][0]
    assert 0.8 < x < 0.8 + 0.02                 # found within a stride of where it leaves


def test_malformed_trajectories():
    env = SafetyEnvelope(workspace=None)
    t, q = min_jerk(np.full(7, 0.1), 1.0)
    assert kinds(env.check(t, q[:, :6], None)) == {("format", None)}
    bad = q.copy()
    bad[10, 3] = np.nan
    assert kinds(env.check(t, bad, None)) == {("format", None)}
    assert kinds(env.check(t * 2, q, None)) == {("timing", None)}          # 500 Hz, not 1 kHz
    assert kinds(env.check(t[:3], q[:3], None)) == {("format", None)}


def test_cell_limits_replace_defaults_and_fill_gaps():
    d = {"names": [f"j{i}" for i in range(7)], "lower": [-3] * 7, "upper": [3] * 7, "velocity": [4] * 7}
    lim = JointLimits.from_dict(d, fallback=LBR4_LIMITS)
    assert np.all(lim.velocity == 4) and np.array_equal(lim.acceleration, LBR4_LIMITS.acceleration)
    with pytest.raises(ValueError, match="missing"):
        JointLimits.from_dict({**d, "names": ["a", "b"], "lower": [-1, -1], "upper": [1, 1],
                               "velocity": [1, 1]}, fallback=LBR4_LIMITS)
    with pytest.raises(ValueError, match="lower must be < upper"):
        JointLimits.from_dict({**d, "lower": [3] * 7}, fallback=LBR4_LIMITS)


def test_lbr4_defaults_are_the_datasheet_figures():
    assert np.allclose(np.degrees(LBR4_LIMITS.upper), [170, 120, 170, 120, 170, 120, 170])
    assert np.allclose(np.degrees(LBR4_LIMITS.velocity), [110, 110, 128, 128, 204, 184, 184])
    # full speed in 0.2 s, full acceleration in 0.05 s
    assert np.allclose(LBR4_LIMITS.acceleration * 0.2, LBR4_LIMITS.velocity)
    assert np.allclose(LBR4_LIMITS.jerk * 0.05, LBR4_LIMITS.acceleration)


def test_approach_move_is_within_half_the_limits_and_ends_exactly():
    from kickctl.backends.hardware.envelope import approach

    start = np.zeros(7)
    goal = np.array([0.4, -0.2, 0.0, 0.9, 0.0, -0.1, 0.0])
    t, q = approach(start, goal, LBR4_LIMITS, RATE)
    assert np.array_equal(q[0], start) and np.array_equal(q[-1], goal)
    assert np.allclose(np.diff(t), 1 / RATE)
    assert np.all(q[-int(0.05 * RATE):] == goal)                 # the 50 ms hold
    dt = 1 / RATE
    qp = np.vstack([q[:1]] * 3 + [q] + [q[-1:]] * 3)
    for k, lim in ((1, LBR4_LIMITS.velocity), (2, LBR4_LIMITS.acceleration), (3, LBR4_LIMITS.jerk)):
        peak = np.max(np.abs(np.diff(qp, k, axis=0)), axis=0) / dt**k
        assert np.all(peak <= 0.5 * lim * 1.02), (k, peak / lim)
    # and it passes the envelope from the pose it starts at
    assert SafetyEnvelope(workspace=None).check(t, q, start).ok
    # no slower than needed: one of the three limits is reached at the half mark
    ratios = [np.max(np.max(np.abs(np.diff(qp, k, axis=0)), axis=0) / dt**k / (0.5 * lim))
              for k, lim in ((1, LBR4_LIMITS.velocity), (2, LBR4_LIMITS.acceleration), (3, LBR4_LIMITS.jerk))]
    assert max(ratios) > 0.95


def test_one_joint_limits_record_for_the_scene_and_the_cell():
    pytest.importorskip("pybullet")
    from kickctl.backends.pybullet.robot import LIMITS

    scene = LIMITS["stand"]
    assert scene.acceleration is None and scene.jerk is None and np.all(scene.torque == 300.0)
    d = scene.to_dict()
    assert "acceleration" not in d and "jerk" not in d and d["torque"] == [300.0] * 7
    assert d["source"] == "kuka_iiwa URDF" and "URDF" in d["doc"]
    with pytest.raises(ValueError, match="needs acceleration and jerk limits, which kuka_iiwa URDF does not"):
        SafetyEnvelope(scene)
    # a cell adds what the envelope needs; what it states survives the wire format
    cell = JointLimits.from_dict({**d, "acceleration": [80.0] * 7, "jerk": [3000.0] * 7})
    assert np.array_equal(cell.torque, scene.torque) and np.array_equal(cell.upper, scene.upper)
    SafetyEnvelope(cell)
    back = JointLimits.from_dict(LBR4_LIMITS.to_dict())
    for key in ("lower", "upper", "velocity", "acceleration", "jerk"):
        assert np.array_equal(getattr(back, key), getattr(LBR4_LIMITS, key))
    assert back.torque is None and back.source == LBR4_LIMITS.source
    with pytest.raises(ValueError, match="read-only"):
        LBR4_LIMITS.velocity[0] = 10.0
