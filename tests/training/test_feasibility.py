"""Feasibility before the kick (issue 36): the backend's free check, the solves that keep to it, the goals
out of reach that it reveals, and how they are logged, replayed and evaluated."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from kickctl.backends.analytic import AnalyticBackend
from kickctl.backends.contract import Feasibility, TrialOutcome
from kickctl.learning.memory import Memory
from kickctl.learning.stages import StageStack
from kickctl.record import TrialRecord, UnreachableGoal, as_log, as_records
from kickctl.tasks import ROLLING
from tests.support.paths import ROOT


#: the fenced world refuses every kick at an incoming ball faster than this (m/s): those goals are out of reach
FENCE = 3.0


class _RefusesByItsCheck(AnalyticBackend):
    """An analytic world whose trial refuses, before moving, exactly what its ``_feasibility`` refuses (as the
    PyBullet backend's trial refuses by its plan's limits): the subclasses say what that is."""

    def _trial(self, x0, h, rng, record):
        verdict = self._feasibility(x0, h)
        if not verdict.ok:
            return TrialOutcome(feasible=False, reason=verdict.reason, info=verdict.info)
        return super()._trial(x0, h, rng, record)


class Fenced(_RefusesByItsCheck):
    """The analytic world with a known infeasible region: every kick at a ball faster than FENCE is refused
    before moving, by the one check its trial refuses by (as the PyBullet backend's limits are)."""

    def _feasibility(self, x0, h):
        if x0[0] > FENCE:
            return Feasibility(False, "limits", {"limit": "fenced"})
        return Feasibility(True)


# -- the contract ------------------------------------------------------------------------------------
def test_default_feasibility_is_h_inside_its_space():
    be = AnalyticBackend(ROLLING)
    sp = be.h_space
    inside = np.array(sp.nominal, float)
    outside = inside.copy()
    outside[0] = sp.high[0] + 1.0
    assert be.feasibility((2.0, 0.0), inside) == Feasibility(True)
    f = be.feasibility((2.0, 0.0), outside)
    assert not f.ok and f.reason == "out_of_range"
    assert be.trial((2.0, 0.0), outside).reason == f.reason
    assert be.feasible_many((2.0, 0.0), [inside, outside, inside]).tolist() == [True, False, True]
    with pytest.raises(ValueError, match="x0"):
        be.feasibility((9.0, 0.0), inside)


@pytest.mark.slow
def test_pybullet_feasibility_agrees_with_its_trials_brute_force():
    pytest.importorskip("pybullet")
    from kickctl.backends.pybullet import PyBulletBackend

    rng = np.random.default_rng(36)
    with PyBulletBackend(ROLLING) as be:
        sp = be.h_space
        verdicts = []
        for _ in range(40):
            x0 = np.array([rng.uniform(c.low, c.high) for c in ROLLING.x0])
            h = rng.uniform(sp.low, sp.high)
            h[3] = rng.uniform(14.0, sp.high[3])   # fast swings: where the limits refuse
            f = be.feasibility(x0, h)
            out = be.trial(x0, h)
            assert f.ok == (out.reason != "limits"), (x0.tolist(), h.tolist(), f, out.reason)
            if not f.ok:
                assert out.info == f.info
            verdicts.append(f.ok)
            assert be.feasible_many(x0, [h])[0] == f.ok
    assert 0 < sum(verdicts) < len(verdicts)   # both kinds were met


def test_hardware_feasibility_is_the_envelope_verdict_and_sends_nothing():
    from kickctl.backends.hardware import HardwareBackend
    from kickctl.backends.hardware.emulator import QUIET_TRACKER, EmulatedCell
    from kickctl.tasks import STAND
    from tests.support.toy_cell import ToyGenerator, ToyWorld

    class Reckless(ToyGenerator):
        def joint_trajectory(self, x0, h, rate_hz=1000.0):
            t, q = super().joint_trajectory(x0, h, rate_hz)
            if h[0] > 0.25:                     # the same move in a tenth of the time: over the velocity limit
                q = q[::10]
                t = np.arange(len(q)) / rate_hz
            return t, q

    cell = EmulatedCell(ToyWorld, tracker=QUIET_TRACKER).start()
    try:
        with HardwareBackend(STAND, bridge=cell.address, timeout=2.0, give_up_after=10.0,
                             generator=Reckless()) as be:
            bad = be.feasibility((), (0.3, 0.0))
            good = be.feasibility((), (0.1, 0.0))
            assert be.feasible_many((), [(0.3, 0.0), (0.1, 0.0), (0.26, 0.1)]).tolist() == [False, True, False]
            assert len(cell.world.executed) == 0          # asking moved nothing
            assert good.ok and not bad.ok and bad.reason == "refused"
            assert bad.info["refusal"]["reason"].startswith("joint j0 velocity")
            out = be.trial((), (0.3, 0.0))                 # the trial refuses by the same verdict
            assert out.reason == "refused" and out.info["refusal"]["reason"] == bad.info["refusal"]["reason"]
            assert be.trial((), (0.1, 0.0)).feasible
        assert len(cell.world.executed) == 1
        assert all(r["type"] != "execute" or r["action"] == "executed" for r in cell.received)
    finally:
        cell.stop()


# -- the solves keep to it ----------------------------------------------------------------------------
def _identity_model():
    from kickctl.learning.gp import GPForward

    rng = np.random.default_rng(0)
    H = rng.random((40, 2))
    return GPForward(seed=1).fit(np.empty((40, 0)), H, H)   # outcome = h: the best feasible h is a projection


def test_gp_solve_answers_the_constrained_optimum_of_a_half_plane():
    model = _identity_model()
    fence = lambda H: np.asarray(H)[:, 0] <= 0.5          # noqa: E731
    free, info = model.solve([], [0.3, 0.6], [0, 0], [1, 1], rng=np.random.default_rng(2), feasible=fence)
    assert info["feasible"] and not info["constrained"] and info["checks"] == 1
    assert np.allclose(free, [0.3, 0.6], atol=2e-2)
    for target in ([0.8, 0.3], [0.9, 0.7], [0.7, 0.5]):
        h, info = model.solve([], target, [0, 0], [1, 1], rng=np.random.default_rng(2), feasible=fence)
        assert info["feasible"] and info["constrained"] and fence(h[None])[0]
        # closed form: the target's projection onto h0 <= 0.5 (the model's mean is the identity to ~1e-2)
        assert np.linalg.norm(h - [0.5, target[1]]) < 0.06, (target, h)


def test_gp_solve_never_answers_an_infeasible_h_when_a_feasible_one_exists():
    model = _identity_model()
    stored = np.random.default_rng(0).random((40, 2))   # the model's experiences
    rng = np.random.default_rng(5)
    far = []
    for _ in range(20):
        # a disc that holds at least one stored h (so a feasible h exists), anywhere, of any size
        r = rng.uniform(0.05, 0.4)
        c = stored[rng.integers(40)] + rng.uniform(-r, r, 2) / 2
        disc = lambda H, c=c, r=r: np.linalg.norm(np.asarray(H) - c, axis=1) <= r   # noqa: E731
        target = rng.random(2)
        h, info = model.solve([], target, [0, 0], [1, 1], rng=np.random.default_rng(1), feasible=disc)
        assert info["feasible"] and disc(h[None])[0]
        # closed form (the mean is the identity to ~1e-2): the target's projection onto the disc, in the box
        d = np.linalg.norm(target - c)
        best = np.clip(target if d <= r else c + r * (target - c) / d, 0, 1)
        far.append(np.linalg.norm(h - best))
    assert np.median(far) < 0.03 and max(far) < 0.1, far
    h, info = model.solve([], [0.5, 0.5], [0, 0], [1, 1], rng=np.random.default_rng(1),
                          feasible=lambda H: np.zeros(len(H), bool))
    assert info["feasible"] is False


def test_projection_bisects_from_the_nearest_feasible_experience_to_the_boundary():
    mem = Memory(np.ones(1), 2)
    for u, h in ((0.0, (0.1, 0.1)), (1.0, (0.9, 0.2)), (0.2, (0.3, 0.4))):
        mem.add([u], h)
    stack = SimpleNamespace(memories=[mem], PROJECTION_ANCHORS=16, PROJECTION_BISECTIONS=10)
    fence = lambda Y: np.asarray(Y)[:, 0] <= 0.5          # noqa: E731
    y, info = StageStack.project(stack, 0, [0.25], np.array([0.3, 0.9]), fence)
    assert info == {"feasible": True, "constrained": False, "checks": 1} and y.tolist() == [0.3, 0.9]
    y, info = StageStack.project(stack, 0, [0.9], np.array([1.0, 0.0]), fence)
    # the nearest experience (u = 1.0) is infeasible; the next (u = 0.2, h = (0.3, 0.4)) anchors the segment
    a, target = np.array([0.3, 0.4]), np.array([1.0, 0.0])
    s = (0.5 - 0.3) / (1.0 - 0.3)
    assert info["feasible"] and fence(y[None])[0]
    assert np.linalg.norm(y - (a + s * (target - a))) <= np.linalg.norm(target - a) / 2**10
    y, info = StageStack.project(stack, 0, [0.9], np.array([1.0, 0.0]), lambda Y: np.zeros(len(Y), bool))
    assert info["feasible"] is False


# -- unreachable goals ---------------------------------------------------------------------------------
def _fenced_episode(**kw):
    from kickctl.regimen import load_regimen
    from kickctl.training.episode import train_episode

    reg = load_regimen(ROOT / "regimens" / "one-stage-improved.yaml", ["budget=40"])
    lines = []
    res = train_episode(reg, Fenced(ROLLING), np.random.SeedSequence(11), on_trial=lines.append, **kw)
    return reg, res, lines


def test_an_unreachable_goal_is_logged_not_tried_and_the_episode_moves_on():
    reg, res, log = _fenced_episode()
    trials = [r for r in log if isinstance(r, TrialRecord)]
    events = [r for r in log if isinstance(r, UnreachableGoal)]
    assert res.trials_total == len(trials) == 40
    # closed form: a goal is out of reach exactly when its ball is faster than the fence
    assert events and all(e.x0[0] > FENCE for e in events)
    assert all(e.why in ("no_feasible_kick", "refused") for e in events)
    assert all(t.x0[0] <= FENCE for t in trials)      # nothing refused was sent
    assert all(t.reason != "limits" for t in trials)
    assert sum(s.get("unreachable", 0) for s in res.stages) == len(events)
    # each event stands before the trial it names, and its goal was not attempted
    for e in events:
        assert all(t.goal != e.goal for t in trials if t.kind == "goal" and e.kind == "goal")
        assert e.trial == sum(1 for t in trials if log.index(t) < log.index(e))
    # the log reads back: readers of trials pass over the events
    parsed = [json.loads(r.line()) for r in log]
    assert as_records(parsed) == trials and len(as_log(parsed)) == len(log)


def test_resume_replays_a_log_with_unreachable_goals():
    reg, full, log = _fenced_episode()
    parsed = [json.loads(r.line()) for r in log]
    cut = next(i for i, r in enumerate(log) if isinstance(r, UnreachableGoal) and i > 3) + 1
    _, res, more = _fenced_episode(replay=parsed[:cut])
    assert [r.line() for r in more] == [r.line() for r in log[cut:]]   # the rest, and nothing logged twice
    assert res.summary()["trials_by_stage"] == full.summary()["trials_by_stage"]
    from kickctl.record import ReplayMismatch

    wrong = [dict(d) for d in parsed[:cut]]
    k = cut - 1
    wrong[k]["goal"] += 1                     # a logged event that is not the one re-derived
    with pytest.raises(ReplayMismatch, match="unreachable goal"):
        _fenced_episode(replay=wrong)


def test_evaluation_reports_conditions_without_an_executable_kick():
    from kickctl.evaluation import evaluation_conditions, evaluate_model
    from kickctl.learning.model import TrainedModel

    reg, _, log = _fenced_episode()
    be = Fenced(ROLLING)
    model = TrainedModel.from_records(reg, ROLLING, be.h_space, as_records(log))
    ev = evaluate_model(model, be, conditions=30, mode="random", seed=4)
    conds = evaluation_conditions(ROLLING, 30, "random", 4, reg.evaluation.margin, reg.evaluation.points)
    fast = [i for i, (x0, _) in enumerate(conds) if x0[0] > FENCE]
    assert fast and ev["unreachable"] == fast and ev["n_unreachable"] == len(fast)
    for k in ev["conditions"]:
        assert k["executed"] == (k["condition"] not in fast)
        if not k["executed"]:
            assert k["reason"] == "no_feasible_kick" and not k["success"]
    executed = [k["error"] for k in ev["conditions"] if k["executed"]]
    assert ev["worst_error_executed"] == max(executed) <= ev["worst_error"]
    assert ev["n_infeasible"] == sum(k["executed"] and not k["feasible"] for k in ev["conditions"])


class SpeedLimited(_RefusesByItsCheck):
    """The analytic world with a swing-speed limit the learner does not know: a kick faster than SPEED is
    refused before moving (by the check its trial refuses by)."""

    SPEED = 12.0

    def _feasibility(self, x0, h):
        return Feasibility(True) if h[1] <= self.SPEED else Feasibility(False, "limits", {"limit": "swing speed"})


def test_the_gp_forward_episode_proposes_only_executable_kicks():
    from kickctl.regimen import load_regimen
    from kickctl.training.episode import train_episode

    reg = load_regimen(ROOT / "regimens" / "one-stage-gp.yaml", ["budget=30", "backend=analytic"])
    log = []
    res = train_episode(reg, SpeedLimited(ROLLING), np.random.SeedSequence(36), on_trial=log.append)
    trials = [r for r in log if isinstance(r, TrialRecord)]
    assert res.trials_total == len(trials) > 0
    assert all(t.h[1] <= SpeedLimited.SPEED for t in trials)          # nothing refused was sent
    # the solve itself kept to the limit: the check before the kick never had to stop one
    assert not [e for e in log if isinstance(e, UnreachableGoal) and e.why == "refused"]
    # and the limit bound: without it the same episode asks for faster swings
    free = []
    train_episode(reg, AnalyticBackend(ROLLING), np.random.SeedSequence(36), on_trial=free.append)
    assert max(r.h[1] for r in free if isinstance(r, TrialRecord)) > SpeedLimited.SPEED


def test_an_unreachable_verdict_needs_no_kick_or_a_sure_miss_of_a_constrained_one():
    from kickctl.training.reach import SURE, unreachable

    assert unreachable({"feasible": False}, 0.3) == "no_feasible_kick"
    sure = {"feasible": True, "constrained": True, "std": [0.03, 0.04], "noise_std": [0.0, 0.0]}
    edge = 0.3 + SURE * 0.05                               # the predictive std is 0.05
    assert unreachable({**sure, "residual": edge + 1e-9}, 0.3) == "feasible_kicks_miss"
    assert unreachable({**sure, "residual": edge - 1e-9}, 0.3) is None
    assert unreachable({**sure, "constrained": False, "residual": 5.0}, 0.3) is None   # unconstrained: tried
    assert unreachable({"feasible": True, "constrained": True}, 0.3) is None          # no outcome model


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(5)
