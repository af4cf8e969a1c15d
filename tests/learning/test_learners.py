"""The learner interface: LWR unchanged, the peers in the same episodes, rebuilt from their logs bit for bit."""

import sys

import numpy as np

from kickctl.record import read_back
import pytest

from kickctl.backends.analytic import AnalyticBackend
from kickctl.evaluation import anytime_models, rebuild_model
from kickctl.learning.creps import ContextualREPS
from kickctl.learning.learners import CREPSLearner, LWRLearner, Observation, check_available
from kickctl.learning.memory import Memory
from kickctl.learning.params import LWRParams
from kickctl.regimen import CREPSSpec, load_regimen
from kickctl.tasks import ROLLING, STAND
from kickctl.training.episode import train_episode

pytest.importorskip("sklearn")

CREPS_STAGE = ("stages=[{name: goal, xf: [y, z], conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}, tolerance: 0.05, "
               "strategy: creps, creps: {batch: 10, batches: 3, std: 0.05}}]")
#: The stand task on the analytic backend with each peer (the regimen otherwise stand-kick's).
#: (A tight tolerance keeps the GP episodes learning past several refit sizes.)
PEERS = {
    "gp-inverse": ["learner={kind: gp-inverse, n_restarts_optimizer: 0}", "stages.0.tolerance=0.002", "budget=40"],
    "gp-forward": ["learner={kind: gp-forward, n_restarts_optimizer: 0, starts: 4}", "stages.0.tolerance=0.002",
                   "budget=30"],
    "creps": [CREPS_STAGE],
}


def _stand(*sets):
    return load_regimen("regimens/stand-kick.yaml", ["backend=analytic", *sets])


def _train(reg, backend, seed, **kw):
    recs = []
    res = train_episode(reg, backend, np.random.SeedSequence(seed), on_trial=recs.append, **kw)
    return res, read_back(recs)  # as read back from trials.jsonl


def _targets(n=8, seed=0):
    rng = np.random.default_rng(seed)
    return [{"y": rng.uniform(-0.9, 0.9), "z": rng.uniform(0.1, 0.9)} for _ in range(n)]


def test_the_lwr_learner_is_the_memory_regression_and_predicts_the_variance_of_its_estimate(global_random_seed):
    rng = np.random.default_rng(global_random_seed)
    mem = Memory([2.0, 1.0], 3)
    for _ in range(60):
        u = rng.uniform([0, 0], [2, 1])
        mem.add(u, [u[0] + u[1], np.sin(u[0]), u[1] ** 2] + 0.01 * rng.normal(size=3))
    params = LWRParams(min_neighbors=8)
    for q in rng.uniform([0, 0], [2, 1], size=(5, 2)):
        h, info = LWRLearner(params).predict(mem, q, None)
        h0, info0 = mem.predict(q, params)
        assert h.tobytes() == h0.tobytes() and info["k"] == info0["k"]
        assert info["predicted_error"] == np.sqrt(info0["press"] * info0["query_leverage"]) > 0
    # the estimate's error grows as the query leaves the data (extrapolation), though the neighbourhood's
    # PRESS is about the same
    inside = LWRLearner(params).predict(mem, np.array([1.0, 0.5]), None)[1]["predicted_error"]
    outside = LWRLearner(params).predict(mem, np.array([4.0, 2.5]), None)[1]["predicted_error"]
    assert outside > 3 * inside


@pytest.mark.parametrize("kind", sorted(PEERS))
def test_a_peer_episode_is_rebuilt_from_its_log_and_resumed_bit_for_bit(kind, analytic_stand):
    reg = _stand(*PEERS[kind])
    res, records = _train(reg, analytic_stand, 3)
    assert res.trials_total == len(records) > 20
    rebuilt = rebuild_model(reg, STAND, analytic_stand.h_space, records)
    for target in _targets():
        assert rebuilt.predict((), target).tobytes() == res.model.predict((), target).tobytes()
    # a resumed episode re-derives every trial from the same records: the same log
    k = len(records) // 2
    _, rest = _train(reg, analytic_stand, 3, replay=records[:k])
    assert rest == records[k:]
    # the models of anytime evaluation are those rebuilt from each prefix
    at = [2, 7, k, len(records) + 5]
    for t, model, final in anytime_models(reg, STAND, analytic_stand.h_space, records, at):
        want = rebuild_model(reg, STAND, analytic_stand.h_space, records, trials=t)
        assert final == (t >= len(records))
        for target in _targets(3, seed=t):
            assert model.predict((), target).tobytes() == want.predict((), target).tobytes(), (kind, t)


def test_every_learner_says_how_wrong_it_expects_to_be(analytic_stand):
    for kind in ("gp-inverse", "gp-forward"):
        reg = _stand(*PEERS[kind])
        res, _ = _train(reg, analytic_stand, 1)
        stack = res.model.stack
        for target in _targets(3):
            xf = res.model.full_target(target)
            _, info = stack.stage_output(0, (), xf)
            assert np.isfinite(info["predicted_error"]) and info["predicted_error"] >= 0, kind
    res, _ = _train(_stand(*PEERS["creps"]), analytic_stand, 1)
    _, info = res.model.stack.stage_output(0, (), res.model.full_target({"y": 0.0, "z": 0.5}))
    assert np.isfinite(info["predicted_error"]) and info["updates"] == 3


def test_a_creps_stage_is_its_batches_and_its_policy_the_hand_made_one(analytic_stand):
    # independent truth: a ContextualREPS fed, by hand, the logged batches with the documented
    # context normalisation, initial policy and rewards R = -error^2 ends in the learner's state
    reg = _stand(CREPS_STAGE)
    res, records = _train(reg, analytic_stand, 2)
    demos = [r for r in records if r.kind == "demo"]
    rollouts = [r for r in records if r.kind == "rollout"]
    assert len(rollouts) == 30 and records[len(demos):] == rollouts
    assert [r.walk["batch"] for r in rollouts] == [j // 10 for j in range(30)]
    assert res.converged and res.stages[0]["updates"] == 3
    low, high = (np.array([getattr(STAND.component(n), end) for n in ("y", "z")]) for end in ("low", "high"))
    span = analytic_stand.h_space.high - analytic_stand.h_space.low

    def context(xf):
        return (np.array(xf, float)[[3, 4]] - 0.5 * (low + high)) / (high - low)

    S0 = np.array([context(r.xf) for r in demos if r.feasible])
    H0 = np.array([r.h_stage for r in demos if r.feasible])
    policy = ContextualREPS.from_demonstrations(S0, H0, 0.05 * span)  # 4 demonstrations > 2 + 1 terms
    miss = np.hypot(*[STAND.component(n).span for n in ("y", "z")])
    for b in range(3):
        batch = rollouts[10 * b: 10 * b + 10]
        errors = [r.error if r.feasible else miss for r in batch]
        policy.update([context(r.xf_target) for r in batch], [r.h_stage for r in batch],
                      [-e * e for e in errors])
    learner = res.model.stack.learners[0]
    np.testing.assert_array_equal(learner.policy.mean, policy.mean)
    np.testing.assert_array_equal(learner.policy.gain, policy.gain)
    np.testing.assert_array_equal(learner.policy.covariance, policy.covariance)
    # its model kicks with the policy mean
    target = {"y": 0.3, "z": 0.4}
    mean = policy.policy_mean(context(res.model.full_target(target)))
    np.testing.assert_array_equal(res.model.predict((), target), analytic_stand.h_space.clip(mean))


def test_an_infeasible_rollout_scores_the_miss_error():
    def learner():
        return CREPSLearner(CREPSSpec(batch=8, value_features="linear"), [0.0], [2.0], [1.0], [0.5], miss=3.0)

    rng = np.random.default_rng(0)
    a, b = learner(), learner()
    for j in range(8):
        u, h = rng.uniform(-1, 1, 1), rng.uniform(0, 1, 1)
        err = None if j == 3 else float(abs(h[0] - 0.5 * u[0]))
        a.observe(Observation("rollout", u, None if err is None else u, h, err))
        b.observe(Observation("rollout", u, u, h, 3.0 if err is None else err))
    assert a.updates == b.updates == 1
    np.testing.assert_array_equal(a.policy.mean, b.policy.mean)


def test_the_forward_model_solves_inside_the_box_each_stage_may_take():
    # a later stage's output is a correction: its box is the h box less the frozen stages' sum
    backend = AnalyticBackend(ROLLING)
    # stage budgets, not the luck of one machine's rounding, take the episode into stage 2: each
    # stage ends at its budget (learned or not) and the next one starts
    reg = load_regimen("regimens/paper-4stage.yaml", [
        "backend=analytic", "budget=90", "learner={kind: gp-forward, n_restarts_optimizer: 0, starts: 3}",
        "stages.0.stage_budget=30", "stages.1.stage_budget=20", "stages.2.stage_budget=30", "stages.2.h=[loft]"])
    res, records = _train(reg, backend, 4)
    assert {r.stage for r in records} >= {0, 1, 2}
    stack = res.model.stack
    low, high = backend.h_space.low, backend.h_space.high
    rng = np.random.default_rng(2)
    for _ in range(4):
        x0 = np.array([rng.uniform(1, 4), rng.uniform(-0.6, 0.6)])
        xf = res.model.full_target({"y": rng.uniform(-3, 3), "z": rng.uniform(0.2, 2.2)})
        for i in (1, 2):
            base = stack.base(i, x0, xf)
            lo, hi = stack.box(i, x0, xf)
            idx = stack.h_idx[i]
            np.testing.assert_array_equal(lo, (low - base)[idx])
            np.testing.assert_array_equal(hi, (high - base)[idx])
            out, _ = stack.stage_output(i, x0, xf)
            total = base + out
            assert np.all(total >= low - 1e-12) and np.all(total <= high + 1e-12)


def test_a_gp_learner_without_scikit_learn_is_refused_naming_the_package(monkeypatch, tmp_path):
    from typer.testing import CliRunner

    from kickctl.cli import app

    monkeypatch.setitem(sys.modules, "sklearn", None)  # not found, as if not installed
    with pytest.raises(ImportError, match=r"pip install scikit-learn"):
        check_available(_stand("learner={kind: gp-inverse}"))
    check_available(_stand())  # LWR needs nothing more
    res = CliRunner().invoke(app, ["train", "regimens/stand-kick.yaml", "--backend", "analytic", "--set",
                                   "learner={kind: gp-forward}", "--out", str(tmp_path), "--no-figures"])
    assert res.exit_code == 2 and not list(tmp_path.iterdir())
    assert res.stderr.strip().splitlines()[-1] == ("error: learner 'gp-forward' needs scikit-learn, a dependency of "
                                                   "kickctl that is not installed here: pip install scikit-learn "
                                                   "(or reinstall kickctl)")
