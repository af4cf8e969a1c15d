"""The fast forward model's numerics against independent truth: finite differences, a fresh Cholesky
factorisation, brute-force screening, one condition at a time, and its own rebuild from a prefix."""

import pickle

import numpy as np
import pytest

pytest.importorskip("sklearn")

from tests.support.gp_data import gp_data  # noqa: E402

from kickctl.learning.gp import GPForward, GPInverse, refit_sizes  # noqa: E402
from kickctl.learning.gp.likelihood import REFITS, RefitCache  # noqa: E402
from kickctl.learning.gp.optim import box_newton  # noqa: E402
from kickctl.learning.gp.posterior import _Factor, _Posterior  # noqa: E402


def test_hessians_of_mean_and_variance_agree_with_finite_differences_of_the_gradients():
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    rng = np.random.default_rng(1)
    X = rng.random((30, 4))
    Y = np.column_stack([np.sin(3 * X[:, 0]) + X[:, 1] * X[:, 3], X[:, 2] ** 2])
    gpr = GaussianProcessRegressor(ConstantKernel(1.3) * RBF([0.5, 0.8, 0.6, 0.9]) + WhiteKernel(1e-3),
                                   normalize_y=True, optimizer=None).fit(X, Y)
    post = _Posterior.of(gpr)
    Z = rng.random((5, 4))
    lo = 1  # derivatives with respect to z[1:] only, as the solve takes them with respect to h
    mean, var, dmean, dvar, d2mean, d2var = post.evaluate(Z, grad=True, hess=True, lo=lo)
    step = 1e-6
    for j in range(3):
        e = np.zeros(4)
        e[lo + j] = step
        p, m = post.evaluate(Z + e, grad=True, lo=lo), post.evaluate(Z - e, grad=True, lo=lo)
        np.testing.assert_allclose(dmean[:, :, j], (p[0] - m[0]) / (2 * step), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(dvar[:, :, j], (p[1] - m[1]) / (2 * step), rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(d2mean[:, :, :, j], (p[2] - m[2]) / (2 * step), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(d2var[:, :, :, j], (p[3] - m[3]) / (2 * step), rtol=1e-5, atol=1e-8)
    # symmetric, and the mean and variance are those of the plain evaluation
    np.testing.assert_allclose(d2var, np.swapaxes(d2var, 2, 3), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(mean, post.evaluate(Z)[0])


def test_the_grown_factor_is_the_fresh_factor_of_the_kernel_matrix():
    rng = np.random.default_rng(2)
    X = rng.random((60, 3))
    length, constant, noise = np.array([0.3, 0.7, 1.1]), 1.7, 1e-4
    f = _Factor(constant, length, noise)
    f.start(X[:20])
    for x in X[20:]:
        f.append(x)
    diff = (X[:, None, :] - X[None, :, :]) / length
    K = constant * np.exp(-0.5 * (diff**2).sum(axis=2)) + (noise + 1e-10) * np.eye(60)
    np.testing.assert_allclose(f.L, np.linalg.cholesky(K), rtol=1e-9, atol=1e-11)
    np.testing.assert_array_equal(np.triu(f.L, 1), 0.0)
    np.testing.assert_array_equal(f.X, X)


def test_a_growing_model_appends_rows_between_refits_and_matches_scikit_learn():
    from sklearn.gaussian_process import GaussianProcessRegressor

    X0, H, XF = gp_data(40, seed=3)
    model = GPForward(n_restarts_optimizer=0, seed=2)
    for n in range(5, 41):
        model.fit(X0[:n], H[:n], XF[:n])
    assert model._gp.appended > 0 and model._gp.fitted_at == 35
    Z = np.concatenate([X0, H], axis=1)
    for kernel, post, j in zip(model.kernels, model._gp.posteriors, range(2)):
        ref = GaussianProcessRegressor(kernel, normalize_y=True, optimizer=None).fit(Z, XF[:, j])
        q = np.random.default_rng(4).random((7, 6))
        np.testing.assert_allclose(post.evaluate(q)[0][:, 0], ref.predict(q), rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("outputs", ["separate", "shared"])
def test_a_model_rebuilt_from_the_first_t_experiences_is_the_live_model_bit_for_bit(outputs):
    X0, H, XF = gp_data(60, seed=5)
    options = dict(n_restarts_optimizer=1, outputs=outputs, seed=np.random.SeedSequence(9))
    live = GPForward(**options)
    for n in range(1, 61):
        live.fit(X0[:n], H[:n], XF[:n])
        if n in (6, 12, 30, 60):
            # a cache of its own: the rebuilt model runs its own chain of warm-started refits, not the live one's
            rebuilt = GPForward(**options, cache=RefitCache()).fit(X0[:n], H[:n], XF[:n])
            assert n < 8 or rebuilt.optimisations == len(refit_sizes(n))
            for post_a, post_b in zip(live._gp.posteriors, rebuilt._gp.posteriors):
                assert post_a.L.tobytes() == post_b.L.tobytes() and post_a.alpha.tobytes() == post_b.alpha.tobytes()
            a, b = (m.solve(X0[1], XF[2], np.zeros(4), np.ones(4), starts=4, variance_weight=1.0,
                            rng=np.random.default_rng(n)) for m in (live, rebuilt))
            assert a[0].tobytes() == b[0].tobytes() and a[1]["objective"] == b[1]["objective"]
    inverse = [GPInverse(seed=1), GPInverse(seed=1)]
    U = np.concatenate([X0, H], axis=1)
    for n in range(1, 31):
        inverse[0].fit(U[:n], XF[:n])
    inverse[1].fit(U[:30], XF[:30])
    assert inverse[0].predict(U[3])[0].tobytes() == inverse[1].predict(U[3])[0].tobytes()


@pytest.mark.parametrize("weight", [0.0, 1.0])
def test_screened_data_starts_are_the_brute_force_choice(weight):
    X0, H, XF = gp_data(120, seed=6)
    model = GPForward(n_restarts_optimizer=0, seed=3).fit(X0, H, XF)
    unit = float(sum((p.y_std**2).sum() for p in model._gp.posteriors))
    rng = np.random.default_rng(7)
    for _ in range(5):
        x0, target = rng.random(2), XF[rng.integers(120)] + 0.05 * rng.normal(size=2)
        for n_data in (1, 2, 5):
            chosen = model._screen.data_starts(x0, target, n_data, weight, np.zeros(4), np.ones(4), unit)
            mean, var = model._gp.evaluate(model._inputs(x0, model._screen.stored))
            J = ((mean - target) ** 2).sum(axis=1) + weight * var.sum(axis=1)
            brute = model._screen.stored[np.argsort(J, kind="stable")[:n_data]]
            np.testing.assert_array_equal(chosen, brute)


def test_a_batch_of_conditions_solves_as_one_condition_at_a_time_and_inside_the_box():
    X0, H, XF = gp_data(80, seed=8)
    model = GPForward(n_restarts_optimizer=0, seed=4).fit(X0, H, XF)
    rng = np.random.default_rng(9)
    k = 12
    x0s, targets = rng.random((k, 2)), XF[rng.integers(80, size=k)] + 0.1 * rng.normal(size=(k, 2))
    lows = rng.uniform(0.0, 0.3, size=(k, 4))
    highs = lows + rng.uniform(0.2, 0.7, size=(k, 4))
    targets[0] = [50.0, 50.0]  # unreachable: the solution sits on the box
    batch = model.solve_many(x0s, targets, lows, highs, starts=4, variance_weight=1.0,
                             rngs=[np.random.default_rng([1, i]) for i in range(k)])
    for i, (h, info) in enumerate(batch):
        one, one_info = model.solve(x0s[i], targets[i], lows[i], highs[i], starts=4, variance_weight=1.0,
                                    rng=np.random.default_rng([1, i]))
        # equal to rounding, not bit for bit: BLAS on k rows instead of one may differ in the last bits; the
        # solve's regulariser makes each start's minimiser unique, so where the minimum of J is a valley (4 h
        # for 2 outcomes) rounding no longer moves the end point along it (it moved up to 5e-6 without)
        np.testing.assert_allclose(h, one, rtol=0, atol=1e-8)
        assert info["objective"] == pytest.approx(one_info["objective"], rel=1e-8, abs=1e-12)
        np.testing.assert_allclose(info["predicted"], one_info["predicted"], rtol=0, atol=1e-9)
        assert ((h >= lows[i]) & (h <= highs[i])).all()
    assert np.isclose(batch[0][0], highs[0]).any() or np.isclose(batch[0][0], lows[0]).any()


def test_box_newton_finds_the_minimum_of_quadratics_inside_and_on_the_box():
    A = np.array([[[2.0, 0.5], [0.5, 1.0]], [[1.0, 0.0], [0.0, 3.0]]])
    c = np.array([[0.3, 0.6], [1.5, 0.2]])  # the second minimum lies outside the box in x[0]

    def fun(idx, X, order):
        r = X - c[idx]
        g = 2 * np.einsum("mij,mj->mi", A[idx], r)
        return np.einsum("mi,mi->m", r, g) / 2, g, 2 * A[idx]

    X, f, it = box_newton(fun, np.full((2, 2), 0.5), np.zeros((2, 2)), np.ones((2, 2)), maxiter=50,
                           xtol=1e-12, halvings=20, max_step=0.25, floor=1e-6, near=1e-4)
    np.testing.assert_allclose(X[0], c[0], atol=1e-10)
    assert X[1, 0] == 1.0 and X[1, 1] == pytest.approx(0.2, abs=1e-10)


def test_the_hand_written_likelihood_and_its_gradient_are_scikit_learns():
    from sklearn.gaussian_process import GaussianProcessRegressor

    from kickctl.learning.gp.kernel import initial_kernel
    from kickctl.learning.gp.likelihood import _neg_lml

    X0, H, XF = gp_data(50, seed=11)
    Z = np.concatenate([X0, H], axis=1)
    gpr = GaussianProcessRegressor(initial_kernel(6), normalize_y=True, optimizer=None).fit(Z, XF[:, 0])
    y = (XF[:, :1] - XF[:, :1].mean()) / XF[:, :1].std()
    D = (Z.T[:, :, None] - Z.T[:, None, :]) ** 2
    for theta in (np.log([2.0] + [0.3] * 6 + [0.05]), np.log([0.5, 0.1, 1.0, 3.0, 0.2, 0.7, 10.0, 1e-5])):
        value, grad = gpr.log_marginal_likelihood(theta, eval_gradient=True)
        mine, mine_grad = _neg_lml(theta, D, y)
        assert -mine == pytest.approx(value, rel=1e-10)
        np.testing.assert_allclose(-mine_grad, grad, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("case", ["one point", "one h repeated", "constant outcomes", "two points"])
def test_degenerate_memories_give_finite_predictions_and_h_in_the_box(case):
    X0, H, XF = gp_data(12, seed=12)
    if case == "one point":
        X0, H, XF = X0[:1], H[:1], XF[:1]
    elif case == "one h repeated":
        H = np.tile(H[:1], (12, 1))
    elif case == "constant outcomes":
        XF = np.tile(XF[:1], (12, 1))
    else:
        X0, H, XF = X0[:2], H[:2], XF[:2]
    model = GPForward(seed=1).fit(X0, H, XF)
    low, high = np.full(4, 0.1), np.full(4, 0.8)
    for k, target in enumerate((XF[0], XF[0] + 1.0, np.array([1e3, -1e3]))):
        h, info = model.solve(X0[0], target, low, high, rng=np.random.default_rng(k))
        assert np.isfinite(h).all() and ((h >= low) & (h <= high)).all()
        assert np.isfinite(info["predicted"]).all() and np.isfinite(info["predicted_error"])
        xf, pinfo = model.predict(X0[0], h)
        assert np.isfinite(xf).all() and np.isfinite(pinfo["std"]).all()


def test_the_solves_minimiser_is_unique_to_rounding_on_a_flat_valley():
    # 4 h for 2 outcomes: the minimum of J is a valley; the same solve by two arithmetic orders (one
    # condition, and the same condition inside a batch of others) ends at the same h to 1e-8 (measured:
    # 4e-10 with SkylakeX BLAS kernels, 1.9e-9 with Haswell's; without the proximal term the end point
    # slid along the valley by 5e-6; the replay tolerance is 1e-6)
    X0, H, XF = gp_data(150, seed=13)
    model = GPForward(seed=5).fit(X0, H, XF)
    rng = np.random.default_rng(14)
    k = 8
    x0s, targets = rng.random((k, 2)), XF[rng.integers(150, size=k)] + 0.02 * rng.normal(size=(k, 2))
    batch = model.solve_many(x0s, targets, np.zeros((k, 4)), np.ones((k, 4)),
                             rngs=[np.random.default_rng([2, i]) for i in range(k)])
    for i, (h, info) in enumerate(batch):
        one, _ = model.solve(x0s[i], targets[i], np.zeros(4), np.ones(4), rng=np.random.default_rng([2, i]))
        np.testing.assert_allclose(h, one, rtol=0, atol=1e-8)


@pytest.mark.parametrize("outputs", ["separate", "shared"])
@pytest.mark.parametrize("w", [0.0, 1.0])
def test_the_stacked_objective_is_the_sum_over_posteriors_of_their_own_evaluation(outputs, w):
    """The solve's vectorised objective (all GPs, all rows, matrix products) against J, its gradient and
    Hessian composed from each posterior's own evaluation (triangular solves, one GP at a time)."""
    X0, H, XF = gp_data(40, seed=4)
    model = GPForward(outputs=outputs, seed=3).fit(X0, H, XF)
    rng = np.random.default_rng(5)
    Z = np.concatenate([rng.random((7, 2)), rng.random((7, 4))], axis=1)
    T = rng.normal(size=(7, 2))
    J, g, Hs = model._gp.stack.objective(Z, T, w, 2, 2)
    J0, g0, H0 = np.zeros(7), np.zeros((7, 4)), np.zeros((7, 4, 4))
    col = 0
    for post in model._gp.posteriors:
        mean, var, dmean, dvar, d2mean, d2var = post.evaluate(Z, grad=True, hess=True, lo=2)
        q = mean.shape[1]
        r = mean - T[:, col:col + q]
        col += q
        J0 += (r**2).sum(axis=1) + w * var.sum(axis=1)
        g0 += 2 * np.einsum("mq,mqe->me", r, dmean) + w * dvar.sum(axis=1)
        H0 += 2 * (np.einsum("mqe,mqf->mef", dmean, dmean) + np.einsum("mq,mqef->mef", r, d2mean)) \
            + w * d2var.sum(axis=1)
    np.testing.assert_allclose(J, J0, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(g, g0, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Hs, H0, rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(Hs, np.swapaxes(Hs, 1, 2))


def test_predict_many_is_predict_row_by_row():
    X0, H, XF = gp_data(30, seed=6)
    model = GPForward(seed=2).fit(X0, H, XF)
    rng = np.random.default_rng(7)
    A, B = rng.random((9, 2)), rng.random((9, 4))
    mean, std = model.predict_many(A, B)
    # the mean is y_mean + y_std k.alpha: a batched product and a row's may round apart by n eps sum |k_i alpha_i|
    # (alpha is large where the fitted noise is small), which is the bound, not a fixed fraction of the mean
    Z = np.concatenate([A, B], axis=1)
    bound = np.zeros((9, 2))
    col = 0
    for post in model._gp.posteriors:
        diff = (post.X[None, :, :] - Z[:, None, :]) / post.length
        Kz = post.constant * np.exp(-0.5 * (diff**2).sum(axis=2))
        q = post.alpha.shape[1]
        bound[:, col:col + q] = len(post.X) * np.finfo(float).eps * post.y_std * (np.abs(Kz) @ np.abs(post.alpha))
        col += q
    for i in range(9):
        m, info = model.predict(A[i], B[i])
        assert np.all(np.abs(mean[i] - m) <= bound[i]), (mean[i] - m, bound[i])
        np.testing.assert_allclose(std[i], info["std"], rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="columns"):
        model.predict_many(A[:, :1], B)


def test_a_shared_refit_cache_saves_the_refits_and_changes_nothing():
    X0, H, XF = gp_data(40, seed=15)
    cache = RefitCache()
    first = GPForward(seed=2, cache=cache).fit(X0, H, XF)
    again = GPForward(seed=2, cache=cache).fit(X0, H, XF)
    alone = GPForward(seed=2, cache=RefitCache()).fit(X0, H, XF)
    other_seed = GPForward(seed=3, cache=cache).fit(X0, H, XF)
    assert first.optimisations == alone.optimisations == other_seed.optimisations == len(refit_sizes(40))
    assert again.optimisations == 0 and len(cache) == 2 * len(refit_sizes(40))
    for model in (again, alone):
        for a, b in zip(first._gp.posteriors, model._gp.posteriors):
            assert a.L.tobytes() == b.L.tobytes() and a.alpha.tobytes() == b.alpha.tobytes()
    small = RefitCache(kept=3)
    GPForward(seed=2, cache=small).fit(X0, H, XF)
    assert len(small) == 3  # the oldest dropped
    # a pickled model refers to the process's cache; one with its own carries a copy of it
    shared, own = (pickle.loads(pickle.dumps(GPForward(seed=2, cache=c).fit(X0[:9], H[:9], XF[:9])))
                   for c in (None, small))
    assert shared._gp.cache is REFITS and own._gp.cache is not small and len(own._gp.cache) == 3


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(4)
