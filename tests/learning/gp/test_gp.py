"""Gaussian-process peers: against closed forms, brute force, finite differences and their own rebuilds."""

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("sklearn")

from kickctl.learning.gp import GPForward, GPInverse, last_refit_size, refit_sizes  # noqa: E402
from kickctl.learning.gp.posterior import _Posterior  # noqa: E402


def test_refit_sizes_follow_the_documented_rule():
    assert refit_sizes(120) == [8, 10, 13, 17, 22, 28, 35, 44, 55, 69, 87, 109]
    assert refit_sizes(7) == [] and last_refit_size(7) is None
    assert refit_sizes(10, start=1, growth=1.25) == [1, 2, 3, 4, 5, 7, 9]  # s + 1 while 1.25 s rounds up to it
    assert refit_sizes(100, start=25, growth=2.0) == [25, 50, 100]
    assert last_refit_size(43) == 35 and last_refit_size(44) == 44
    for bad in (dict(start=0), dict(growth=1.0), dict(start=2.5)):
        with pytest.raises(ValueError, match="refit_"):
            refit_sizes(10, **bad)


def test_hyper_parameters_are_optimised_exactly_at_the_refit_sizes():
    rng = np.random.default_rng(3)
    U = rng.random((50, 2))
    H = np.column_stack([np.sin(3 * U[:, 0]), U[:, 1] ** 2])
    model = GPInverse(n_restarts_optimizer=0, refit_start=5, refit_growth=1.5, seed=1)
    optimised_at, fitted_at = [], []
    for n in range(1, len(U) + 1):
        before = model.optimisations
        model.fit(U[:n], H[:n])
        if model.optimisations > before:
            optimised_at.append(n)
        fitted_at.append(model.predict(U[0])[1]["fitted_at"])
    assert optimised_at == refit_sizes(50, start=5, growth=1.5) == [5, 8, 12, 18, 27, 41]
    assert fitted_at == [last_refit_size(n, start=5, growth=1.5) for n in range(1, 51)]
    assert fitted_at[:4] == [None] * 4  # the initial kernel, unoptimised
    # data that is not an extension of the optimised prefix is optimised afresh: the whole warm-started
    # chain, one optimisation per refit size
    model.fit(U[::-1], H[::-1])
    assert model.optimisations == 2 * len(optimised_at)


def test_a_model_rebuilt_from_a_prefix_predicts_bit_identically():
    rng = np.random.default_rng(4)
    U = rng.random((24, 3))
    H = np.column_stack([U @ [1.0, -2.0, 0.5], np.cos(2 * U[:, 0]) * U[:, 2]]) + 0.01 * rng.normal(size=(24, 2))
    queries = rng.random((5, 3))
    live = GPInverse(n_restarts_optimizer=1, seed=np.random.SeedSequence(7))
    for n in range(1, len(U) + 1):
        live.fit(U[:n], H[:n])
        if n in (7, 9, 13, 24):  # before the first refit size, between two, at one, past the last
            rebuilt = GPInverse(n_restarts_optimizer=1, seed=np.random.SeedSequence(7)).fit(U[:n], H[:n])
            for q in queries:
                (h1, i1), (h2, i2) = live.predict(q), rebuilt.predict(q)
                assert h1.tobytes() == h2.tobytes() and i1["std"].tobytes() == i2["std"].tobytes()
                assert i1["predicted_error"] == i2["predicted_error"]
    # the forward model and its solver likewise
    X0, Hf = U[:, :1], U[:, 1:]
    options = dict(n_restarts_optimizer=1, refit_growth=2.0, outputs="shared", seed=3)
    live = GPForward(**options)
    for n in range(1, len(U) + 1):
        live.fit(X0[:n], Hf[:n], H[:n])
    rebuilt = GPForward(**options).fit(X0, Hf, H)
    solved = [m.solve([0.4], [0.2, 0.3], [0, 0], [1, 1], starts=4, rng=np.random.default_rng(5))
              for m in (live, rebuilt)]
    assert solved[0][0].tobytes() == solved[1][0].tobytes()
    assert solved[0][1]["objective"] == solved[1][1]["objective"]


def test_the_inverse_recovers_a_linear_map_to_the_noise_level(global_random_seed):
    rng = np.random.default_rng(global_random_seed)
    A = np.array([[1.0, -0.5, 0.2], [0.3, 2.0, -1.0]])
    c = np.array([0.5, -1.0, 2.0])
    noise = 0.01
    U = rng.random((80, 2))
    H = U @ A + c + noise * rng.normal(size=(80, 3))
    model = GPInverse(n_restarts_optimizer=1, seed=2).fit(U, H)
    test = 0.1 + 0.8 * rng.random((200, 2))
    errors = np.array([model.predict(u)[0] - (u @ A + c) for u in test])
    rmse = np.sqrt((errors**2).mean(axis=0))
    assert (rmse < noise).all() and np.abs(errors).max() < 4 * noise, rmse
    # the fitted noise is the noise put in (per output GP, standardised units scaled back)
    fitted = [np.sqrt(k.k2.noise_level) * H[:, j].std() for j, k in enumerate(model.kernels)]
    np.testing.assert_allclose(fitted, noise, rtol=0.5)


def test_posterior_std_shrinks_near_the_data_and_grows_away_from_it(global_random_seed):
    rng = np.random.default_rng(global_random_seed)
    U = rng.uniform(0.0, 0.5, size=(30, 1))
    H = np.column_stack([np.sin(4 * U[:, 0]), U[:, 0]])
    model = GPInverse(n_restarts_optimizer=1, seed=0).fit(U, H)
    at = [model.predict([x])[1] for x in (0.25, 0.6, 0.8, 1.2, 5.0, 1e3)]
    std = np.array([i["std"] for i in at])
    assert (np.diff(std[:-1], axis=0) > 0).all()  # each output, ever less certain away from the data
    assert (std[0] < 0.05 * std[-1]).all()
    pe = [i["predicted_error"] for i in at]
    assert pe[0] < 0.01 and (np.diff(pe) > 0).all()
    assert pe[-1] == pytest.approx(np.sqrt(2), rel=1e-9)  # far away: the prior of both outputs


def test_closed_form_posterior_agrees_with_scikit_learn_and_finite_differences():
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    rng = np.random.default_rng(7)
    X = rng.random((25, 3))
    Y = np.column_stack([np.sin(3 * X[:, 0]) + X[:, 1], X[:, 2] ** 2]) * [2.0, 0.1] + [5.0, -1.0]
    kernel = ConstantKernel(1.7) * RBF([0.4, 0.9, 0.6]) + WhiteKernel(0.003)
    gpr = GaussianProcessRegressor(kernel, normalize_y=True, optimizer=None).fit(X, Y)
    post = _Posterior.of(gpr)
    Z = rng.random((6, 3))
    mean, var, dmean, dvar = post.evaluate(Z, grad=True)
    ref_mean, ref_std = gpr.predict(Z, return_std=True)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-12)
    np.testing.assert_allclose(var + post.noise * post.y_std**2, ref_std**2, rtol=1e-9)
    step = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = step
        (mp, vp), (mm, vm) = post.evaluate(Z + e), post.evaluate(Z - e)
        np.testing.assert_allclose(dmean[:, :, j], (mp - mm) / (2 * step), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(dvar[:, :, j], (vp - vm) / (2 * step), rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("outputs", ["separate", "shared"])
def test_forward_solve_inverts_an_affine_map_from_the_box(outputs):
    rng = np.random.default_rng(8)
    A = np.array([[1.5, 0.4, -0.3], [-0.2, 1.0, 0.8]])
    c = np.array([0.1, -0.4])
    # xf = A [x0, h] + c with one context component and two parameters
    X0, H = rng.random((60, 1)), rng.random((60, 2))
    XF = np.concatenate([X0, H], axis=1) @ A.T + c
    model = GPForward(n_restarts_optimizer=1, outputs=outputs, seed=4).fit(X0, H, XF)
    for h_true, x0 in zip(0.15 + 0.7 * rng.random((5, 2)), rng.random((5, 1))):
        target = A @ np.r_[x0, h_true] + c
        h, info = model.solve(x0, target, [0, 0], [1, 1], starts=6, rng=rng)
        np.testing.assert_allclose(h, h_true, atol=2e-3)
        assert info["residual"] < 1e-6 and info["predicted_error"] < 1e-2


def test_forward_solve_inverts_a_nonlinear_map_and_stays_in_the_box():
    def f(h):
        return np.column_stack([h[:, 0] + 0.3 * np.sin(3 * h[:, 1]), h[:, 1] + 0.3 * h[:, 0] ** 2])

    rng = np.random.default_rng(9)
    H = rng.random((90, 2))
    model = GPForward(n_restarts_optimizer=1, seed=5).fit(np.empty((90, 0)), H, f(H))
    for h_true in 0.1 + 0.8 * rng.random((6, 2)):
        target = f(h_true[None, :])[0]
        h, info = model.solve([], target, [0, 0], [1, 1], starts=6, rng=rng)
        assert np.linalg.norm(f(h[None, :])[0] - target) < 5e-3  # the true outcome of the solution
    # an unreachable target: the best point of the box, on its boundary
    h, info = model.solve([], [3.0, 3.0], [0, 0], [1, 1], starts=6, rng=rng)
    assert ((h >= 0) & (h <= 1)).all() and np.isclose(h, 1.0).any() and info["residual"] > 1.0


def test_solve_is_deterministic_for_a_generator_state_and_draws_a_fixed_number():
    rng = np.random.default_rng(10)
    H = rng.random((30, 2))
    model = GPForward(n_restarts_optimizer=0, seed=6).fit(np.empty((30, 0)), H, np.sin(2 * H))
    a = model.solve([], [0.5, 0.6], [0, 0], [1, 1], starts=5, data_starts=2, rng=np.random.default_rng(1))
    b_rng = np.random.default_rng(1)
    b = model.solve([], [0.5, 0.6], [0, 0], [1, 1], starts=5, data_starts=2, rng=b_rng)
    assert a[0].tobytes() == b[0].tobytes() and a[1]["data_starts"] == 2
    check = np.random.default_rng(1)
    check.uniform(size=(3, 2))
    assert b_rng.random() == check.random()  # it drew starts - data_starts points, nothing else
    # a memory with fewer distinct h than data_starts: fewer starts, the same draws
    few = GPForward(n_restarts_optimizer=0).fit(np.empty((3, 0)), H[[0, 1, 0]], np.sin(2 * H[[0, 1, 0]]))
    c_rng, check = np.random.default_rng(2), np.random.default_rng(2)
    _, info = few.solve([], [0.5, 0.6], [0, 0], [1, 1], starts=6, rng=c_rng)
    check.uniform(size=(3, 2))
    assert (info["starts"], info["data_starts"]) == (5, 2) and c_rng.random() == check.random()
    # the variance weight keeps the solution where the data are
    v, info = model.solve([], [0.5, 0.6], [0, 0], [1, 1], starts=5, rng=np.random.default_rng(1),
                          variance_weight=1.0)
    assert info["objective"] >= a[1]["objective"] and ((v >= 0) & (v <= 1)).all()


def test_bad_input_is_refused_with_one_clear_line():
    model = GPInverse()
    with pytest.raises(RuntimeError, match="not fitted"):
        model.predict([0.0])
    with pytest.raises(ValueError, match=r"H must have shape \(3, d\)"):
        model.fit(np.zeros((3, 2)), np.zeros((4, 1)))
    with pytest.raises(ValueError, match="U must be finite"):
        model.fit([[np.nan]], [[0.0]])
    with pytest.raises(ValueError, match="at least one experience"):
        model.fit(np.empty((0, 2)), np.empty((0, 1)))
    model.fit(np.zeros((2, 2)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="u must have 2 component"):
        model.predict([0.0])
    for kwargs, what in ((dict(outputs="joint"), "outputs"), (dict(seed=-1), "seed"),
                         (dict(n_restarts_optimizer=-1), "n_restarts"), (dict(refit_growth=0.9), "refit_growth")):
        with pytest.raises(ValueError, match=what):
            GPInverse(**kwargs)
    fwd = GPForward().fit(np.zeros((3, 0)), np.eye(3)[:, :2], np.eye(3)[:, :1])
    with pytest.raises(ValueError, match="h_low must not exceed h_high"):
        fwd.solve([], [0.0], [1, 1], [0, 0], rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="target must have 1 component"):
        fwd.solve([], [0.0, 1.0], [0, 0], [1, 1], rng=np.random.default_rng(0))


def test_importing_the_learning_package_does_not_import_scikit_learn():
    code = ("import sys, kickctl.learning.gp, kickctl.learning.creps, kickctl.learning.memory; "
            "sys.exit('sklearn' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
