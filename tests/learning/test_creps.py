"""Contextual REPS: the dual against finite differences and the primal; convergence on a linear-quadratic problem."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from kickctl.learning.creps import ETA_MIN, ContextualREPS, _dual, reps_weights
from kickctl.learning.features import design_matrix


def _features(S, degree):
    """The dual's context features as C-REPS builds them: the polynomial terms about the origin."""
    return design_matrix(S, np.zeros(S.shape[1]), degree)


def _batch(rng, N=60, d=2):
    S = rng.uniform(-1, 1, size=(N, d))
    R = -(S @ np.linspace(1.0, -2.0, d) - rng.normal(size=N)) ** 2 + 3 * S[:, 0]
    return S, R


def test_the_dual_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    S, R = _batch(rng)
    Phi = _features(S, 2)
    for _ in range(5):
        x = np.r_[rng.uniform(0.2, 3.0), rng.normal(size=Phi.shape[1])]
        g, grad = _dual(x, R, Phi, 0.7)
        fd = np.empty_like(x)
        for j in range(len(x)):
            e = np.zeros_like(x)
            e[j] = 1e-6 * max(1.0, abs(x[j]))
            fd[j] = (_dual(x + e, R, Phi, 0.7)[0] - _dual(x - e, R, Phi, 0.7)[0]) / (2 * e[j])
        np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-7)
    # stabilised: rewards far beyond exp's range change nothing but the offset
    x = np.r_[0.5, np.zeros(Phi.shape[1])]
    g1, grad1 = _dual(x, R, Phi, 0.7)
    g2, grad2 = _dual(x, R + 1e4, Phi, 0.7)
    assert g2 == pytest.approx(g1 + 1e4, rel=1e-12) and np.allclose(grad1, grad2, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("epsilon", [0.1, 0.5, 1.5])
def test_the_weights_meet_an_active_kl_bound_and_keep_the_context_distribution(epsilon, global_random_seed):
    rng = np.random.default_rng(global_random_seed)
    S, R = _batch(rng)
    Phi = _features(S, 2)
    p, info = reps_weights(R, Phi, epsilon)
    assert p.sum() == pytest.approx(1.0) and (p >= 0).all()
    kl = float(np.sum(p * np.log(len(p) * p)))
    assert kl == pytest.approx(info["kl"]) and abs(kl - epsilon) < 1e-5 and info["converged"]
    np.testing.assert_allclose(p @ Phi, Phi.mean(axis=0), atol=1e-5)
    assert 1.0 < info["effective_samples"] < len(p)


def test_an_inactive_kl_bound_is_not_exceeded():
    rng = np.random.default_rng(3)
    S, R = _batch(rng, N=20, d=1)
    p, info = reps_weights(R, _features(S, 1), epsilon=10.0)  # > log 20: the bound cannot bind
    assert info["kl"] <= 10.0 and info["eta"] <= 1.1 * ETA_MIN * R.std()
    # equal rewards: nothing to prefer
    p, info = reps_weights(np.full(5, 2.0), _features(S[:5], 1), 0.5)
    np.testing.assert_array_equal(p, 0.2)
    assert info["kl"] == 0.0


def test_the_weights_solve_the_primal_problem(global_random_seed):
    """Against the primal, solved directly: max sum p R s.t. KL(p || uniform) <= eps, sum p phi = mean phi."""
    rng = np.random.default_rng(global_random_seed)
    S, R = _batch(rng, N=8, d=1)
    Phi = _features(S, 1)
    eps = 0.3
    p, _ = reps_weights(R, Phi, eps)
    N = len(R)
    # over z = log q (q > 0 by construction): SLSQP on q itself, with bounds at 1e-12 where log q is
    # steep, stopped short (iteration limit, failed line search) on 3 of seeds 0-9 (0, 3, 42 among them)
    cons = [{"type": "eq", "fun": lambda z: np.exp(z) @ Phi - Phi.mean(axis=0)},
            {"type": "ineq", "fun": lambda z: eps - np.exp(z) @ (z + np.log(N))}]
    primal = minimize(lambda z: -np.exp(z) @ R, np.full(N, -np.log(N)), method="SLSQP", constraints=cons,
                      options={"ftol": 1e-15, "maxiter": 1000})
    assert primal.success, primal.message
    np.testing.assert_allclose(p, np.exp(primal.x), atol=2e-5)
    # rewards matter only through their order and spread
    np.testing.assert_allclose(reps_weights(3.0 * R + 7.0, Phi, eps)[0], p, rtol=1e-7, atol=1e-12)


def test_repeated_updates_converge_to_the_optimal_linear_policy(global_random_seed):
    A = np.array([[1.0, -0.5], [0.3, 0.8], [0.0, 1.0]])
    b = np.array([0.2, -0.1, 0.5])
    rng = np.random.default_rng(global_random_seed)
    policy = ContextualREPS(np.zeros(3), np.ones(3), context_dim=2, epsilon=0.5)
    for _ in range(25):
        S = rng.uniform(-1, 1, size=(100, 2))
        H = policy.sample(S, rng)
        policy.update(S, H, -((H - (S @ A.T + b)) ** 2).sum(axis=1))
    assert np.abs(policy.gain - A).max() < 2e-3 and np.abs(policy.mean - b).max() < 1e-3
    np.testing.assert_allclose(policy.policy_mean([0.5, -0.5]), A @ [0.5, -0.5] + b, atol=2e-3)
    # exploration has shrunk to its floor, and no further
    assert np.linalg.eigvalsh(policy.covariance).min() >= (1e-3) ** 2 * (1 - 1e-9)
    assert np.sqrt(np.diag(policy.covariance)).max() < 1e-2 and policy.updates == 25


def test_the_state_is_a_pure_function_of_the_rollouts_and_sampling_of_the_generator():
    def run(seed):
        rng = np.random.default_rng(seed)
        policy = ContextualREPS([0.0, 1.0], [0.3, 0.2], context_dim=1, epsilon=0.8)
        batches = []
        for _ in range(4):
            S = rng.uniform(-1, 1, size=(30, 1))
            H = policy.sample(S, rng)
            R = -np.abs(H[:, 0] - S[:, 0]) - H[:, 1] ** 2
            policy.update(S, H, R)
            batches.append((S, H, R))
        return policy, batches

    a, batches = run(6)
    b, _ = run(6)
    replayed = ContextualREPS([0.0, 1.0], [0.3, 0.2], context_dim=1, epsilon=0.8)
    for batch in batches:  # as the evaluation would rebuild it from a log
        replayed.update(*batch)
    for other in (b, replayed):
        for name in ("mean", "gain", "covariance"):
            assert getattr(a, name).tobytes() == getattr(other, name).tobytes()
    # one standard_normal(p) per context, in order
    rng, ref = np.random.default_rng(9), np.random.default_rng(9)
    h = a.sample([[0.3], [-0.2]], rng)
    z = ref.standard_normal((2, 2))
    np.testing.assert_allclose(h, a.policy_mean([[0.3], [-0.2]]) + z @ np.linalg.cholesky(a.covariance).T,
                               rtol=1e-12)
    assert rng.random() == ref.random()


def test_the_initial_policy_from_demonstrations_and_the_covariance_floor():
    rng = np.random.default_rng(7)
    S = rng.uniform(-1, 1, size=(6, 2))
    K = np.array([[0.5, -1.0]])
    policy = ContextualREPS.from_demonstrations(S, S @ K.T + 0.25, [0.1], ridge=1e-12)
    np.testing.assert_allclose(policy.gain, K, atol=1e-9)
    np.testing.assert_allclose(policy.mean, [0.25], atol=1e-9)
    np.testing.assert_allclose(policy.covariance, [[0.01]])
    one = ContextualREPS.from_demonstrations(S[:1], [[3.0]], [0.1])
    # one demonstration: a constant policy (to the ridge's conditioning)
    np.testing.assert_allclose(one.mean, [3.0], rtol=1e-9)
    np.testing.assert_allclose(one.gain, 0.0, atol=1e-9)
    # rollouts without spread: the covariance falls to its floor, not to zero
    policy = ContextualREPS([0.0, 0.0], [1.0, 10.0], context_dim=1, min_std=0.01)
    S = rng.uniform(-1, 1, size=(10, 1))
    policy.update(S, np.tile([0.5, -0.5], (10, 1)), -np.arange(10.0))
    np.testing.assert_allclose(policy.covariance, np.diag([1e-4, 1e-2]), rtol=1e-6, atol=1e-15)
    assert (policy.covariance == policy.covariance.T).all()


def test_bad_input_is_refused_with_one_clear_line():
    for args, kwargs, what in (
        (([0.0], [0.0], 1), {}, "std must have 1 finite positive"),
        (([0.0], [1.0], 1), {"epsilon": 0}, "epsilon must be a finite number > 0"),
        (([0.0], [1.0], 1), {"value_features": "cubic"}, "value_features"),
        (([0.0], [1.0], 1), {"gain": [[1.0, 2.0]]}, r"gain must be a finite \(1, 1\) matrix"),
        (([math.nan], [1.0], 1), {}, "mean must be finite"),
    ):
        with pytest.raises(ValueError, match=what):
            ContextualREPS(*args, **kwargs)
    policy = ContextualREPS([0.0], [1.0], 2)
    with pytest.raises(ValueError, match="contexts must be finite with 2 component"):
        policy.policy_mean([0.0])
    with pytest.raises(ValueError, match="a batch of 6 rollouts is too small for a quadratic value baseline "
                                         "over a 2-D context: it needs more than 6"):
        policy.update(np.zeros((6, 2)), np.zeros((6, 1)), np.arange(6.0))
    with pytest.raises(ValueError, match=r"a batch needs S \(N, 2\), H \(N, 1\)"):
        policy.update(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="epsilon must be a finite number > 0"):
        reps_weights([1.0, 2.0], np.ones((2, 1)), -0.5)
    with pytest.raises(ValueError, match=r"reps_weights needs finite R of shape \(N,\) and Phi of shape \(N, f\)"):
        reps_weights([1.0, 2.0], np.ones((3, 1)), 0.5)
    with pytest.raises(ValueError, match="demonstrations need"):
        ContextualREPS.from_demonstrations(np.zeros((0, 1)), np.zeros((0, 1)), [1.0])
