"""Whole episodes: the staged 4-stage task, reproducibility, replay, the rebuilt model."""


import numpy as np

from kickctl.record import read_back
import pytest

from kickctl.backends.analytic import AnalyticBackend
from kickctl.backends.contract import TrialOutcome
from kickctl.evaluation import evaluate_model
from kickctl.learning.model import TrainedModel
from kickctl.regimen import load_regimen
from kickctl.tasks import ROLLING
from kickctl.training.demonstrations import plan_demonstrations
from kickctl.training.episode import ResumeMismatch, train_episode


# The paper's four stages with the two choices docs/algorithm.md explains: the goal-plane
# stages correct only loft (height) or yaw (width), and also see the incoming ball.
STAGED = ["backend=analytic", "stages.2.h=[loft]", "stages.3.h=[yaw]",
          "stages.2.x0=[speed,angle]", "stages.3.x0=[speed,angle]"]


def _paper():
    return load_regimen("regimens/paper-4stage.yaml", STAGED)


def _run(reg, backend, seed, **kw):
    recs = []
    res = train_episode(reg, backend, np.random.SeedSequence(seed), on_trial=recs.append, **kw)
    return res, recs


def _dump(recs):
    return [r.line() for r in recs]


def test_the_staged_stack_learns_the_four_stage_rolling_task(analytic_rolling):
    # Measured over 11 root seeds x 8 episodes: 87 of 88 converged (at least 7 of each 8); over
    # each 8 episodes the mean of the per-episode mean evaluation errors was 0.23-0.51 m and their
    # median 0.17-0.44 m, single episodes 0.13-1.49 m. The untrained nominal kick is about 2 m
    # off (tests/test_evaluation.py). Asked of 8 episodes: 6 converge, mean under 0.8 m, median
    # under 0.6 m.
    reg = _paper()
    results = [train_episode(reg, analytic_rolling, ss) for ss in np.random.SeedSequence(1).spawn(8)]
    for r in results:  # any seed: every trial counted once, within the budget, stages in order
        assert sum(r.trials_by_stage.values()) == r.trials_total <= reg.budget
        assert list(r.trials_by_stage) == ["speed", "angle", "height", "width"][: len(r.trials_by_stage)]
    assert sum(r.converged for r in results) >= 6, [r.stages for r in results]
    evs = [evaluate_model(r.model, analytic_rolling, conditions=40) for r in results]
    assert all(ev["n"] == 40 for ev in evs)
    errors = [ev["mean_error"] for ev in evs]
    assert np.mean(errors) < 0.8 and np.median(errors) < 0.6, errors


def test_same_seed_same_trials_bit_for_bit_and_another_seed_differs(analytic_rolling):
    reg = _paper()
    _, a = _run(reg, analytic_rolling, 7)
    _, b = _run(reg, analytic_rolling, 7)
    _, c = _run(reg, analytic_rolling, 8)
    assert _dump(a) == _dump(b)
    assert _dump(a) != _dump(c)
    assert [r.trial for r in a] == list(range(len(a)))


def test_a_replayed_prefix_continues_into_the_identical_log(analytic_rolling):
    reg = _paper()
    _, full = _run(reg, analytic_rolling, 11)
    prefix = read_back(full[:57])  # as read back from trials.jsonl

    class Counting(AnalyticBackend):
        calls = 0

        def trial(self, *a, **k):
            Counting.calls += 1
            return super().trial(*a, **k)

    _, rest = _run(reg, Counting(ROLLING), 11, replay=prefix)
    assert _dump(full[:57] + rest) == _dump(full)
    assert Counting.calls == len(full) - 57  # replayed trials are not executed again


def test_a_log_from_another_seed_is_refused(analytic_rolling):
    reg = _paper()
    _, other = _run(reg, analytic_rolling, 12)
    tampered = read_back(other[:30])
    tampered[20].h[0] += 1e-3
    with pytest.raises(ResumeMismatch, match="trial 20"):
        _run(reg, analytic_rolling, 12, replay=tampered)


def test_should_stop_interrupts_between_trials(analytic_rolling):
    reg = _paper()
    n = {"seen": 0}

    def on_trial(rec):
        n["seen"] += 1

    res = train_episode(reg, analytic_rolling, np.random.SeedSequence(3), on_trial=on_trial,
                        should_stop=lambda: n["seen"] >= 25)
    assert res.status == "interrupted" and not res.converged
    assert res.trials_total == 25 == n["seen"]


def test_the_model_rebuilt_from_the_log_predicts_what_the_live_model_does(analytic_rolling):
    reg = _paper()
    res, recs = _run(reg, analytic_rolling, 5)
    rebuilt = TrainedModel.from_records(reg, ROLLING, analytic_rolling.h_space, read_back(recs))
    rng = np.random.default_rng(0)
    for _ in range(20):
        x0 = np.array([rng.uniform(1, 4), rng.uniform(-0.7, 0.7)])
        target = {"y": rng.uniform(-3, 3), "z": rng.uniform(0.2, 2.2)}
        np.testing.assert_array_equal(rebuilt.predict(x0, target), res.model.predict(x0, target))


def test_demonstration_plan_lists_exactly_what_the_episode_sends_first(analytic_rolling):
    reg = _paper()
    plan = plan_demonstrations(reg, analytic_rolling, np.random.SeedSequence(4))
    _, recs = _run(reg, analytic_rolling, 4)
    demos = [r for r in recs if r.kind == "demo" and r.stage == 0]
    assert [p[0] for p in plan] == [0] * len(demos) and len(demos) == len(analytic_rolling.demonstrations())
    assert [(x0.tolist(), h.tolist()) for _, x0, h in plan] == [(r.x0.tolist(), r.h.tolist()) for r in demos]
    assert recs[: len(demos)] == demos  # and they are the first trials


def test_a_stage_the_budget_stops_before_its_first_demonstration_says_so():
    # the budget spent exactly as the last stage begins: it runs no trial, and its reason is the budget, not
    # "no feasible demonstration" (which its memory, empty because nothing ran, used to claim)
    reg = load_regimen("regimens/paper-4stage.yaml", [
        "backend=analytic", "learner={kind: lwr}", "stages.0.stage_budget=8", "stages.1.stage_budget=8",
        "stages.2={name: height, xf: [z], conditions: {z: [0.1, 2.3], y: 0.0}, tolerance: 0.3, strategy: creps, "
        "creps: {batch: 5, batches: 2, std: 0.05}, demonstrations: {perturb: 6, scale: 0.03}}", "budget=30"])
    res, recs = _run(reg, AnalyticBackend(ROLLING), 3)
    assert len(recs) == 30 and {r.stage for r in recs} == {0, 1, 2}
    last = res.stages[-1]
    assert last["name"] == "width" and last["trials"] == 0 and last["status"] == "not_converged"
    assert last["reason"] == "episode budget of 30 trials spent"


def test_an_episode_without_a_feasible_first_demonstration_ends_cleanly():
    class Misses(AnalyticBackend):
        def trial(self, x0, h, rng=None, *, record=False):
            return TrialOutcome(feasible=False, reason="missed")

    reg = _paper()
    res, recs = _run(reg, Misses(ROLLING), 0)
    assert res.status == "not_converged" and not res.converged
    assert [s["name"] for s in res.stages] == ["speed"]
    assert "no feasible demonstration" in res.stages[0]["reason"]
    assert all(r.kind == "demo" for r in recs) and not res.model.usable


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(9)
