"""One contract for every backend: the same outcome for each kind of bad x0 or h, and the
optional capabilities declared as Protocols.

The table of kinds and outcomes is kickctl/backends/contract.py's module docstring. Every backend
is run against it: the analytic backend (both tasks), PyBullet (both tasks) and the hardware
backend against the closed-form toy cell. A bad value must never reach the backend's own step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kickctl.backends.analytic import AnalyticBackend
from kickctl.backends.contract import (RECORDED, ForwardKinematics, JointLimited, Renderer, TrajectoryChecker,
                                      TrajectoryExecutor, TrajectoryGenerator)
from kickctl.backends.hardware import HardwareBackend
from kickctl.backends.hardware.emulator import QUIET_TRACKER, EmulatedCell
from kickctl.tasks import ROLLING, STAND
from tests.support.toy_cell import ToyGenerator, ToyWorld

#: kind of bad value -> what every backend does with it
EXPECTED = {
    "x0 too long": "ValueError",
    "x0 too short": "ValueError",
    "x0 NaN": "ValueError",
    "x0 infinite": "ValueError",
    "x0 below its range": "ValueError",
    "x0 above its range": "ValueError",
    "h too long": "ValueError",
    "h too short": "ValueError",
    "h NaN": "out_of_range",
    "h infinite": "out_of_range",
    "h below its range": "out_of_range",
    "h above its range": "out_of_range",
}


def bad_values(task, space):
    """kind -> (x0, h): one bad value of that kind, everything else valid."""
    x0 = np.array([0.5 * (c.low + c.high) for c in task.x0], float)
    h = np.array(space.nominal, float)
    out = {"x0 too long": (np.append(x0, 1.0), h), "h too long": (x0, np.append(h, 0.0)),
           "h too short": (x0, h[:-1])}
    if len(x0):
        out["x0 too short"] = (x0[:-1], h)
        for kind, value in (("x0 NaN", math.nan), ("x0 infinite", math.inf)):
            bad = x0.copy()
            bad[-1] = value
            out[kind] = (bad, h)
        c = task.x0[0]
        for kind, value in (("x0 below its range", c.low - 0.01 * c.span),
                            ("x0 above its range", c.high + 0.01 * c.span)):
            bad = x0.copy()
            bad[0] = value
            out[kind] = (bad, h)
    for kind, i, value in (("h NaN", 0, math.nan), ("h infinite", -1, -math.inf),
                           ("h below its range", 1, space.low[1] - 1e-9),
                           ("h above its range", -1, space.high[-1] + 1e-9)):
        bad = h.copy()
        bad[i] = value
        out[kind] = (x0, bad)
    return out


def outcome(backend, x0, h):
    try:
        o = backend.trial(x0, h)
    except ValueError:
        return "ValueError"
    assert not o.feasible and not o.contact and not o.reached_plane
    assert np.all(np.isnan(o.launch_velocity)) and np.all(np.isnan(o.crossing))
    return o.reason


@pytest.fixture(scope="module")
def toy_cell():
    c = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER).start()
    yield c
    c.stop()


def make(name, toy_cell):
    if name.startswith("analytic"):
        return AnalyticBackend(ROLLING if name.endswith("rolling") else STAND)
    if name.startswith("pybullet"):
        pytest.importorskip("pybullet")
        from kickctl.backends.pybullet import PyBulletBackend

        return PyBulletBackend(ROLLING if name.endswith("rolling") else STAND)
    return HardwareBackend(STAND, bridge=toy_cell.address, generator=ToyGenerator(), timeout=2.0,
                           give_up_after=10.0)


BACKENDS = ["analytic-rolling", "analytic-stand", "pybullet-rolling", "pybullet-stand", "hardware-toy"]


@pytest.mark.parametrize("name", BACKENDS)
def test_every_kind_of_bad_value_has_the_same_outcome_on_every_backend(name, toy_cell, monkeypatch):
    be = make(name, toy_cell)
    sent = len(toy_cell.world.executed)
    try:
        cases = bad_values(be.task, be.h_space)
        if be.task.x0:
            assert set(cases) == set(EXPECTED)

        def never(*a, **k):
            raise AssertionError("a bad value reached the backend's own step")

        monkeypatch.setattr(be, "_trial", never)
        got = {kind: outcome(be, x0, h) for kind, (x0, h) in cases.items()}
        assert got == {kind: EXPECTED[kind] for kind in cases}
        monkeypatch.undo()
        # and the valid values the bad ones were made from do reach it and kick
        x0, h = cases["h too long"][0], be.h_space.nominal
        assert be.trial(x0, h).reason != "out_of_range"
    finally:
        be.close()
    if name == "hardware-toy":
        assert len(toy_cell.world.executed) == sent + 1       # only the valid kick was sent


@pytest.mark.parametrize("name", ["analytic-rolling", "pybullet-rolling"])
def test_the_errors_name_the_components_and_the_value(name, toy_cell):
    be = make(name, toy_cell)
    try:
        h = be.h_space.nominal
        with pytest.raises(ValueError, match=r"x0 of task 'rolling' must be 2 finite numbers \(speed, angle\); "
                                             r"got \[2\.0\]"):
            be.trial((2.0,), h)
        with pytest.raises(ValueError, match=r"x0 speed = 4\.5 m/s lies outside task 'rolling'.s range "
                                             r"\[1\.0, 4\.0\] m/s"):
            be.trial((4.5, 0.0), h)
        with pytest.raises(ValueError, match=rf"h of the {be.name} backend must have {be.h_space.dim} "
                                             r"components \(.*\); got 3"):
            be.trial((2.0, 0.0), h[:3])
    finally:
        be.close()


def test_the_edges_of_the_ranges_are_inside():
    be = AnalyticBackend(ROLLING)
    for x0 in ((1.0, -math.pi / 4), (4.0, math.pi / 4)):
        assert be.trial(x0, be.h_space.low).reason != "out_of_range"
        assert be.trial(x0, be.h_space.high).reason != "out_of_range"


def test_every_public_entry_taking_x0_validates_it_the_same_way(toy_cell, tmp_path):
    pytest.importorskip("pybullet")
    from kickctl.backends.pybullet import PyBulletBackend

    message = r"x0 of task 'stand' must be 0 finite numbers \(none\); got \[1\.0\]"
    with PyBulletBackend(STAND) as pb:
        h = pb.h_space.nominal
        t, q = pb.joint_trajectory((), h)
        for call in (lambda: pb.joint_trajectory((1.0,), h),
                     lambda: pb.execute_joint_trajectory((1.0,), t, q),
                     lambda: pb.render((1.0,), h, str(tmp_path / "k.gif"))):
            with pytest.raises(ValueError, match=message):
                call()
        with pytest.raises(ValueError, match="h of the pybullet backend must have 4"):
            pb.joint_trajectory((), h[:3])
    with PyBulletBackend(ROLLING) as pb:
        with pytest.raises(ValueError, match="angle = 0.9 rad lies outside"):
            pb.joint_trajectory((2.0, 0.9), pb.h_space.nominal)
    with make("hardware-toy", toy_cell) as hw:
        with pytest.raises(ValueError, match=message):
            hw.check_trajectory((1.0,), (0.0, 0.0))
        with pytest.raises(ValueError, match=message):
            hw.command((1.0,), (0.0, 0.0), hw.envelope())
        with pytest.raises(ValueError, match="h of the hardware backend must have 2"):
            hw.check_trajectory((), (0.0, 0.0, 0.0))


def test_optional_capabilities_are_protocols(toy_cell):
    pytest.importorskip("pybullet")
    from kickctl.backends.pybullet import PyBulletBackend

    protocols = (Renderer, TrajectoryChecker, TrajectoryGenerator, TrajectoryExecutor, ForwardKinematics,
                 JointLimited)

    def has(obj):
        return {p.__name__ for p in protocols if isinstance(obj, p)}

    with PyBulletBackend(STAND) as pb:
        assert has(pb) == {"Renderer", "TrajectoryGenerator", "TrajectoryExecutor", "ForwardKinematics",
                           "JointLimited"}
    assert has(AnalyticBackend(STAND)) == set()
    with make("hardware-toy", toy_cell) as hw:
        assert has(hw) == {"TrajectoryChecker"}
    assert has(ToyGenerator()) == {"TrajectoryGenerator", "ForwardKinematics"}


@pytest.mark.parametrize("name", ["analytic-rolling", "pybullet-stand", "hardware-toy"])
def test_a_recorded_trial_carries_the_recorded_paths_the_contract_names(name, toy_cell):
    with make(name, toy_cell) as backend:
        out = backend.trial(backend.demonstrations()[0].x0, backend.demonstrations()[0].h, record=True)
        plain = backend.trial(backend.demonstrations()[0].x0, backend.demonstrations()[0].h)
    assert out.feasible and out.contact
    robot = not name.startswith("analytic")
    assert {k for k in RECORDED if k in out.info} == ({"ball_t", "ball_pos", "joint_t", "joint_q"} if robot
                                                     else {"ball_t", "ball_pos"})
    assert not any(k in plain.info for k in RECORDED)      # record=False adds none of them
    bt, bp = np.asarray(out.info["ball_t"], float), np.asarray(out.info["ball_pos"], float)
    assert bt.ndim == 1 and len(bt) > 2 and bp.shape == (len(bt), 3) and np.all(np.diff(bt) > 0)
    if robot:
        jt, jq = np.asarray(out.info["joint_t"], float), np.asarray(out.info["joint_q"], float)
        assert jt.ndim == 1 and jq.shape[0] == len(jt) and jq.ndim == 2 and np.all(np.diff(jt) > 0)


def test_the_emulated_cells_world_asks_the_scene_for_the_contract_only(monkeypatch):
    """PyBulletWorld gets its scene from the registry by name and needs JointLimited, TrajectoryGenerator
    and TrajectoryExecutor of it: a backend without them is refused when the world is built (and closed)."""
    import kickctl.backends
    from kickctl.backends.hardware.emulator import PyBulletWorld

    closed = []

    class Closing(AnalyticBackend):
        def close(self):
            closed.append(self.name)

    monkeypatch.setattr(kickctl.backends, "make_backend", lambda name, task: Closing(task))
    with pytest.raises(TypeError, match="must be JointLimited, TrajectoryGenerator, TrajectoryExecutor"):
        PyBulletWorld()
    assert closed == ["analytic"]


def test_the_hardware_backend_refuses_a_generator_that_is_not_one(toy_cell):
    class Half:
        h_space = ToyGenerator.h_space

        def joint_trajectory(self, x0, h, rate_hz=1000.0):
            return ToyGenerator().joint_trajectory(x0, h, rate_hz)

    with pytest.raises(TypeError, match="is not a TrajectoryGenerator"):
        HardwareBackend(STAND, bridge=toy_cell.address, generator=Half())


def test_the_envelope_checks_the_workspace_only_with_forward_kinematics(toy_cell):
    class NoKinematics:
        h_space = ToyGenerator.h_space
        demonstrations = ToyGenerator.demonstrations
        joint_trajectory = ToyGenerator.joint_trajectory
        close = ToyGenerator.close

    with make("hardware-toy", toy_cell) as hw:
        assert hw.envelope().foot_position is not None
    with HardwareBackend(STAND, bridge=toy_cell.address, generator=NoKinematics(), timeout=2.0) as hw:
        env = hw.envelope()
        assert env.foot_position is None
        assert "workspace not checked" in " ".join(hw.check_trajectory((), (0.1, 0.1)).notes)
