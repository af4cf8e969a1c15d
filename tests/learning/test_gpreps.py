"""strategy: gpreps: contextual REPS on artificial rollouts of a learned GP forward model (Kupcsik et al. 2017):
its updates keep the KL bound, it improves a policy on a problem whose answer is known, and an episode is
rebuilt from its log bit for bit."""

import numpy as np
import pytest

from kickctl.evaluation import anytime_models, rebuild_model
from kickctl.learning.features import design_matrix
from kickctl.learning.learners import GPREPSLearner, Observation
from kickctl.record import read_back
from kickctl.regimen import GPREPSSpec, RegimenError, load_regimen
from kickctl.tasks import STAND
from kickctl.training.episode import train_episode

pytest.importorskip("sklearn")

STAGE = ("stages=[{name: goal, xf: [y, z], conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}, tolerance: 0.05, "
         "strategy: gpreps, gpreps: {rollouts: 8, samples: 60, updates: 2, refit_every: 2, n_restarts_optimizer: 0}}]")


def _stand(*sets):
    return load_regimen("regimens/stand-kick.yaml", ["backend=analytic", *sets])


def _train(reg, backend, seed, **kw):
    recs = []
    res = train_episode(reg, backend, np.random.SeedSequence(seed), on_trial=recs.append, **kw)
    return res, read_back(recs)


def _toy(spec):
    """A 1-D toy: the stage input is the wanted outcome t in [0, 1], h in [0, 1], outcome 2 h - 0.5; the
    best policy is h = (t + 0.5) / 2."""
    return GPREPSLearner(spec, centre=[0.5], extent=[1.0], span=[1.0], initial=[0.2], miss=1.0, stage=0, n_x0=0,
                         scale=[1.0], offset=[0.0], box=([0.0], [1.0]), draw=lambda rng: rng.uniform(0, 1, 1))


def _outcome(h):
    return 2.0 * np.asarray(h, float) - 0.5


def test_an_update_on_artificial_rollouts_keeps_the_kl_bound_and_the_context_features():
    spec = GPREPSSpec(samples=200, updates=1, epsilon=0.5, std=0.2, value_features="quadratic")
    learner = _toy(spec)
    rng = np.random.default_rng(0)
    for h in (0.1, 0.4, 0.8):
        learner.observe(Observation("demo", np.array([0.5]), _outcome([h]), np.array([h]), None))
    t = rng.uniform(0, 1, 1)
    h = learner.sample(t, rng)
    learner.observe(Observation("rollout", t, _outcome(h), h, float(abs(_outcome(h)[0] - t[0]))))
    last = learner.last_update
    S, R, info = last["S"], last["R"], last["info"]
    assert len(R) == 200 and learner.updates == 1 and learner.refits == 1
    # the rewards are those of the artificial outcomes, R = -||xf - t||^2
    np.testing.assert_allclose(R, -((last["XF"] - last["T"]) ** 2).sum(axis=1))
    # closed form: the weights are exp((R - theta^T phi(s)) / eta), normalised; their KL divergence from the
    # uniform sample weights is the bound (active), and the weighted feature mean is the sample mean
    Phi = design_matrix(S, np.zeros(S.shape[1]), 2)
    a = (R - Phi @ info["theta"]) / info["eta"]
    p = np.exp(a - a.max())
    p /= p.sum()
    kl = float(np.sum(p * np.log(len(p) * p)))
    assert kl <= spec.epsilon + 1e-6 and kl == pytest.approx(spec.epsilon, abs=1e-4) and info["kl"] == pytest.approx(kl)
    np.testing.assert_allclose(p @ Phi, Phi.mean(axis=0), atol=1e-5)


@pytest.mark.slow
def test_the_policy_improves_on_a_known_problem():
    learner = _toy(GPREPSSpec(samples=100, updates=2, epsilon=1.0, std=0.2, value_features="linear"))
    rng = np.random.default_rng(1)
    grid = np.linspace(0.05, 0.95, 10)[:, None]

    def miss():
        return float(np.mean([abs(_outcome(learner.predict(None, t)[0])[0] - t[0]) for t in grid]))

    for h in (0.1, 0.8):  # two demonstrations: their mean h, no gain yet (a linear policy has 2 terms)
        learner.observe(Observation("demo", np.array([0.5]), _outcome([h]), np.array([h]), None))
    before = miss()
    for _ in range(10):
        t = rng.uniform(0, 1, 1)
        h = np.clip(learner.sample(t, rng), 0, 1)
        learner.observe(Observation("rollout", t, _outcome(h), h, float(abs(_outcome(h)[0] - t[0]))))
    after = miss()
    assert learner.updates == 20 and after < 0.05 < before / 3, (before, after)
    # the gain learned is the known one, dh/dt = 1/2 (context t normalised by its extent, 1)
    assert learner.policy.gain[0, 0] == pytest.approx(0.5, abs=0.1)


@pytest.mark.slow
def test_a_gpreps_episode_is_rebuilt_from_its_log_and_resumed_bit_for_bit(analytic_stand):
    reg = _stand(STAGE)
    res, records = _train(reg, analytic_stand, 2)
    demos = [r for r in records if r.kind == "demo"]
    rollouts = [r for r in records if r.kind == "rollout"]
    assert len(rollouts) == 8 and records[len(demos):] == rollouts and res.converged
    assert [r.walk for r in rollouts] == [{"phase": "gpreps", "rollout": j} for j in range(8)]
    learner = res.model.stack.learners[0]
    assert learner.refits == 4 and learner.updates == 8 and res.stages[0]["updates"] == 8
    rebuilt = rebuild_model(reg, STAND, analytic_stand.h_space, records)
    np.testing.assert_array_equal(rebuilt.stack.learners[0].policy.mean, learner.policy.mean)
    np.testing.assert_array_equal(rebuilt.stack.learners[0].policy.covariance, learner.policy.covariance)
    target = {"y": 0.3, "z": 0.4}
    assert rebuilt.predict((), target).tobytes() == res.model.predict((), target).tobytes()
    # the same seed, the same trials; a resumed episode continues the log exactly
    _, again = _train(reg, analytic_stand, 2)
    assert [r.line() for r in again] == [r.line() for r in records]
    k = len(records) - 3
    _, rest = _train(reg, analytic_stand, 2, replay=records[:k])
    assert rest == records[k:]
    # anytime evaluation's models are those rebuilt from each prefix (policy mean, after that many rollouts)
    for t, model, _ in anytime_models(reg, STAND, analytic_stand.h_space, records, [len(demos) + 2, k]):
        want = rebuild_model(reg, STAND, analytic_stand.h_space, records, trials=t)
        assert model.predict((), target).tobytes() == want.predict((), target).tobytes()
        assert model.stack.learners[0].updates == 2 * ((t - len(demos)) // 2)


def test_the_schema_checks_gpreps_options():
    assert GPREPSSpec().samples == 500

    def stage(extra):
        return ("stages=[{name: goal, xf: [y, z], conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}, tolerance: 0.05, "
                + extra + "}]")

    for extra, says in [
        ("gpreps: {samples: 10}", "stages[0].gpreps: its options are for strategy 'gpreps' (this stage's strategy is "
                                  "'directed-random')"),
        ("strategy: gpreps, prowess: 3", "stages[0].prowess: does not apply to strategy 'gpreps'"),
        ("strategy: gpreps, gpreps: {samples: 5}",
         "stages[0].gpreps.samples: 5 artificial samples per update are "
         "too small for a quadratic value baseline over the stage's 2-D input"),
        ("strategy: gpreps, gpreps: {samples: 1000000}", "stages[0].gpreps.samples: must be <= 100000"),
        ("strategy: gpreps, gpreps: {updates: 1000}", "stages[0].gpreps.updates: must be <= 100"),
        ("strategy: gpreps, gpreps: {refit_every: 0}", "stages[0].gpreps.refit_every: must be >= 1"),
        ("strategy: gpreps, gpreps: {epsilon: 0}", "stages[0].gpreps.epsilon: must be > 0"),
        ("strategy: gpreps, gpreps: {batch: 10}", "stages[0].gpreps.batch"),
    ]:
        with pytest.raises(RegimenError) as exc:
            _stand(stage(extra))
        assert says in str(exc.value), (extra, str(exc.value))
    assert _stand(stage("strategy: gpreps, gpreps: {samples: 7}")).stages[0].gpreps.samples == 7
