"""Locally weighted regression: the closed-form PRESS against brute-force leave-one-out refits.

The references here are deliberately naive and independent of kickctl.learning.lwr:
weights from the documented kernel formulas, uncentred polynomial features built
with itertools, and one np.linalg.lstsq refit per left-out point.
"""

import itertools
import math

import numpy as np
import pytest
import scipy.sparse
from sklearn.utils.estimator_checks import parametrize_with_checks

from kickctl import LocallyWeightedRegression
from kickctl.learning.lwr import local_fit
from kickctl.learning.params import LWRParams

KERNELS = ("tricube", "gaussian", "uniform")


def predict_one(model, xq):
    """The estimate and the diagnostics at one query point (the estimator takes a batch of rows)."""
    y, infos = model.predict(np.atleast_2d(xq), return_info=True)
    return y[0], infos[0]


# ----------------------------------------------------------------- references
def ref_weights(dist, k, kernel):
    """The documented kernel: bandwidth h = d_k (1 + 1e-6) + 1e-12, zero beyond k."""
    dist = np.asarray(dist, dtype=float)
    w = np.zeros(len(dist))
    h = dist[k - 1] * (1 + 1e-6) + 1e-12
    for i in range(k):
        if kernel == "uniform":
            w[i] = 1.0
        elif kernel == "tricube":
            w[i] = (1 - (dist[i] / h) ** 3) ** 3
        else:
            w[i] = math.exp(-((dist[i] / h) ** 2) / 2)
    return w


def ref_features(X, degree):
    """Uncentred polynomial terms: 1, x_j, x_j x_l (j <= l)."""
    X = np.atleast_2d(X)
    d = X.shape[1]
    cols = [np.ones(len(X))]
    if degree >= 1:
        cols += [X[:, j] for j in range(d)]
    if degree >= 2:
        cols += [X[:, j] * X[:, l] for j, l in itertools.combinations_with_replacement(range(d), 2)]
    return np.stack(cols, axis=1)


def ref_wls(F, Y, w, penalty=None):
    """Weighted least squares by lstsq on sqrt(w)-scaled rows, ridge as extra rows."""
    sw = np.sqrt(w)
    A, b = F * sw[:, None], Y * sw[:, None]
    if penalty is not None:
        P = np.diag(np.sqrt(penalty))
        A = np.vstack([A, P])
        b = np.vstack([b, np.zeros((len(P), Y.shape[1]))])
    return np.linalg.lstsq(A, b, rcond=None)[0]


def ref_loo(X, Y, dist, k, kernel, degree, penalty=None):
    """Weighted mean squared leave-one-out residual by refitting without each point."""
    w = ref_weights(dist, k, kernel)[:k]
    F = ref_features(X[:k], degree)
    total = 0.0
    for i in range(k):
        keep = np.arange(k) != i
        beta = ref_wls(F[keep], Y[:k][keep], w[keep], penalty)
        r = Y[i] - F[i] @ beta
        total += w[i] * np.sum(r**2)
    return total / w.sum()


def sorted_candidates(X, xq, m):
    d = np.sqrt(((X - xq) ** 2).sum(axis=1))
    order = np.argsort(d, kind="stable")[:m]
    return X[order], d[order], order


def smooth(X, p, rng):
    """A smooth nonlinear test function with p outputs, plus a little noise."""
    A = rng.normal(size=(X.shape[1], p))
    return np.sin(2.0 * X @ A) + 0.3 * (X**2) @ A + 0.01 * rng.normal(size=(len(X), p))


# ------------------------------------------------------------------ PRESS = LOO
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_press_equals_brute_force_leave_one_out(kernel, d):
    rng = np.random.default_rng(100 * d + KERNELS.index(kernel))
    q = 1 + d
    for p in range(1, 6):
        X = rng.random((60, d))
        Y = smooth(X, p, rng)
        xq = rng.random(d)
        Xc, dist, rows = sorted_candidates(X, xq, 30)
        Yc = Y[rows]
        y, info = local_fit(Xc, Yc, dist, xq, LWRParams(kernel=kernel, degree=1, ridge=0.0))
        assert info["fallback"] is None and info["degree"] == 1
        curve = info["press_curve"]
        assert sorted(curve) == list(range(q + 1, 31))
        brute = {}
        for k, value in curve.items():
            if math.isinf(value):
                continue
            brute[k] = ref_loo(Xc, Yc, dist, k, kernel, 1)
            assert value == pytest.approx(brute[k], rel=1e-9, abs=0), (k, p)
        # Which k are excluded is known independently: only a neighbourhood whose
        # points of non-negligible weight number exactly q interpolates them
        # (H_ii = 1). With the tricube the k-th point's weight is ~2.7e-17, so that
        # is k = q + 1; with the other kernels no k is excluded.
        excluded = sorted(k for k, v in curve.items() if math.isinf(v))
        assert excluded == ([q + 1] if kernel == "tricube" else [])
        # The chosen k is the argmin of the brute-force curve.
        k_best = min(brute, key=brute.get)
        assert info["k"] == k_best
        assert info["press"] == pytest.approx(brute[k_best], rel=1e-9)
        # And the estimate is the weighted fit on those k points, evaluated at xq.
        w = ref_weights(dist, k_best, kernel)[:k_best]
        beta = ref_wls(ref_features(Xc[:k_best], 1), Yc[:k_best], w)
        np.testing.assert_allclose(y, ref_features(xq, 1)[0] @ beta, rtol=1e-9, atol=1e-12)
        # (the k-th tricube weight, ~2.7e-17, is itself a difference: 1e-9 relative)
        np.testing.assert_allclose(info["weights"], w, rtol=1e-9, atol=0)
        np.testing.assert_array_equal(info["indices"], np.arange(k_best))


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("degree", [1, 2])
def test_selection_at_the_query_minimises_press_times_one_plus_the_query_leverage(kernel, degree):
    # independent truth: brute-force leave-one-out refits for PRESS, and the query's leverage sum_i l_i^2,
    # l = W F (F^T W F)^-1 a_q the smoother weights of the estimate, from uncentred features (the same for
    # any centring of the design)
    rng = np.random.default_rng(11 + degree + 3 * KERNELS.index(kernel))
    chose_other = 0
    for trial in range(6):
        X = rng.random((40, 2))
        Y = smooth(X, 2, rng) + 0.2 * rng.standard_normal((40, 2))  # noisy outcomes
        xq = rng.uniform(-0.2, 1.2, 2)  # inside and outside the data
        Xc, dist, rows = sorted_candidates(X, xq, 25)
        Yc = Y[rows]
        params = LWRParams(kernel=kernel, degree=degree, ridge=0.0, selection="query")
        y, info = local_fit(Xc, Yc, dist, xq, params)
        if info["fallback"] is not None:
            continue
        score = {}
        for k, value in info["press_curve"].items():
            if math.isinf(value):
                continue
            w = ref_weights(dist, k, kernel)[:k]
            F = ref_features(Xc[:k], degree)
            aq = ref_features(xq, degree)[0]
            ell = w * (F @ np.linalg.solve(F.T @ (F * w[:, None]), aq))
            lev = ell @ ell
            score[k] = ref_loo(Xc, Yc, dist, k, kernel, degree) * (1 + lev)
        k_best = min(score, key=score.get)
        assert info["k"] == k_best, trial
        assert info["criterion"] == pytest.approx(score[k_best], rel=1e-7)
        assert info["press"] == pytest.approx(info["press_curve"][k_best], rel=1e-12)
        w = ref_weights(dist, k_best, kernel)[:k_best]
        beta = ref_wls(ref_features(Xc[:k_best], degree), Yc[:k_best], w)
        np.testing.assert_allclose(y, ref_features(xq, degree)[0] @ beta, rtol=1e-8, atol=1e-10)
        press_k = min((k for k, v in info["press_curve"].items() if math.isfinite(v)), key=info["press_curve"].get)
        chose_other += press_k != k_best
    assert chose_other >= 1  # the rule is not PRESS's under noise
    # the default minimises PRESS itself, and says so
    y0, info0 = local_fit(Xc, Yc, dist, xq, LWRParams(kernel=kernel, degree=degree, ridge=0.0))
    assert info0["criterion"] == info0["press"]


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("d", [1, 2, 3])
def test_press_equals_brute_force_for_quadratic_fits(kernel, d):
    rng = np.random.default_rng(7 * d + KERNELS.index(kernel))
    X = rng.random((80, d))
    Y = smooth(X, 3, rng)
    xq = rng.random(d)
    Xc, dist, rows = sorted_candidates(X, xq, 45)
    y, info = local_fit(Xc, Y[rows], dist, xq, LWRParams(kernel=kernel, degree=2, max_neighbors=45, ridge=0.0))
    assert info["fallback"] is None
    finite = {k: v for k, v in info["press_curve"].items() if math.isfinite(v)}
    assert len(finite) >= len(info["press_curve"]) - 1
    for k in list(finite)[::3] + [info["k"]]:
        assert finite[k] == pytest.approx(ref_loo(Xc, Y[rows], dist, k, kernel, 2), rel=1e-9)


def test_press_with_a_ridge_equals_brute_force_with_the_same_penalty():
    rng = np.random.default_rng(5)
    X = rng.random((50, 3))
    Y = smooth(X, 2, rng)
    xq = rng.random(3)
    Xc, dist, rows = sorted_candidates(X, xq, 25)
    ridge = 0.05
    y, info = local_fit(Xc, Y[rows], dist, xq, LWRParams(kernel="gaussian", degree=1, ridge=ridge))
    np.testing.assert_array_equal(info["penalty"], [0.0, ridge, ridge, ridge])
    penalty = np.array([0.0, ridge, ridge, ridge])
    for k in (5, 12, 25):
        ref = ref_loo(Xc, Y[rows], dist, k, "gaussian", 1, penalty)
        assert info["press_curve"][k] == pytest.approx(ref, rel=1e-9)
    # the estimate is the penalised fit at xq (centred on xq: the ridge leaves
    # the intercept alone, and for an affine fit that is centring-invariant)
    k = info["k"]
    w = ref_weights(dist, k, "gaussian")[:k]
    beta = ref_wls(ref_features(Xc[:k] - xq, 1), Y[rows][:k], w, penalty)
    np.testing.assert_allclose(y, beta[0], rtol=1e-9)


def test_fixed_neighbourhood_size():
    rng = np.random.default_rng(6)
    X = rng.random((40, 2))
    Y = smooth(X, 2, rng)
    xq = rng.random(2)
    Xc, dist, rows = sorted_candidates(X, xq, 40)
    y, info = local_fit(Xc, Y[rows], dist, xq, LWRParams(kernel="uniform", neighbors=9, ridge=0.0))
    assert info["k"] == 9 and list(info["press_curve"]) == [9]
    assert info["press"] == pytest.approx(ref_loo(Xc, Y[rows], dist, 9, "uniform", 1), rel=1e-9)
    beta = ref_wls(ref_features(Xc[:9], 1), Y[rows][:9], np.ones(9))
    np.testing.assert_allclose(y, ref_features(xq, 1)[0] @ beta, rtol=1e-9)


# ------------------------------------------------------------- exact recovery
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("degree", [1, 2])
def test_a_globally_linear_function_is_recovered_exactly(kernel, degree):
    rng = np.random.default_rng(11)
    d, p = 3, 4
    B = rng.normal(size=(d, p))
    c = rng.normal(size=p)
    X = rng.random((200, d))
    model = LocallyWeightedRegression(kernel=kernel, degree=degree, ridge=0.0).fit(X, X @ B + c)
    # inside the data and far outside it (extrapolation is the local linear fit's)
    inside = rng.random((5, d))
    np.testing.assert_allclose(model.predict(inside), inside @ B + c, rtol=0, atol=1e-12)
    # A quadratic fit amplifies rounding in its (zero) curvature terms by the
    # square of (distance out / neighbourhood radius), about 30^2 here.
    far = np.array([[3.0, -2.0, 1.5], [-1.0, -1.0, -1.0]])
    np.testing.assert_allclose(model.predict(far), far @ B + c, rtol=0, atol=1e-12 if degree == 1 else 1e-6)
    Q = np.vstack([inside, far])
    y, info = predict_one(model, Q[-1])
    assert info["fallback"] is None
    np.testing.assert_allclose(info["gradient"], B, atol=1e-8)


def test_a_quadratic_is_recovered_exactly_by_degree_two_with_its_gradient():
    rng = np.random.default_rng(13)
    d = 2
    S = np.array([[1.5, -0.4], [-0.4, 0.7]])
    g = np.array([0.3, -1.2])

    def f(X):
        return np.einsum("ni,ij,nj->n", X, S, X) + X @ g + 2.0

    X = rng.random((150, d))
    model = LocallyWeightedRegression(kernel="gaussian", degree=2, ridge=0.0).fit(X, f(X))
    for xq in (np.array([0.4, 0.6]), np.array([1.3, -0.2])):
        y, info = predict_one(model, xq)
        assert info["fallback"] is None and info["degree"] == 2
        assert y == pytest.approx(f(xq[None])[0], abs=1e-9)
        np.testing.assert_allclose(info["gradient"][:, 0], 2 * S @ xq + g, atol=1e-8)


def test_extrapolation_follows_the_local_slope():
    # y = x^2 sampled on [0, 1]: beyond the hull the estimate continues the
    # tangent of the last neighbourhood rather than flattening or clipping.
    X = np.linspace(0.0, 1.0, 101)[:, None]
    model = LocallyWeightedRegression(kernel="uniform", neighbors=5, ridge=0.0).fit(X, X[:, 0] ** 2)
    # uniform fit of the 5 points 0.96..1.0: slope 2 * 0.98, value at 0.98 is 0.98^2 + 0.0002
    slope, mid = 2 * 0.98, 0.98**2 + 0.0002
    for x in (1.1, 1.5, 2.0):
        assert model.predict([[x]])[0] == pytest.approx(mid + slope * (x - 0.98), rel=1e-9)


# --------------------------------------------------------------- degeneracies
def test_a_single_sample_predicts_its_output_everywhere():
    model = LocallyWeightedRegression().fit([[0.2, 0.3]], [[1.0, -2.0, 3.0]])
    for xq in ([0.2, 0.3], [5.0, -4.0]):
        y, info = predict_one(model, xq)
        np.testing.assert_array_equal(y, [1.0, -2.0, 3.0])
        assert info["fallback"] == "weighted mean" and info["reason"] == "too few points"
        assert info["k"] == 1 and list(info["indices"]) == [0]


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_fewer_points_than_the_fit_needs(kernel, n):
    rng = np.random.default_rng(n)
    X = rng.random((n, 4))  # an affine fit in 4-d has 5 terms: needs 6 points
    Y = rng.normal(size=(n, 5))
    model = LocallyWeightedRegression(kernel=kernel, ridge=0.0).fit(X, Y)  # the fallback's own penalty only
    for xq in rng.random((4, 4)) * 3 - 1:
        y, info = predict_one(model, xq)
        assert np.isfinite(y).all() and y.shape == (5,)
        assert info["reason"] == "too few points"
        assert info["k"] == n
        rows = info["indices"]
        dist = np.linalg.norm(X[rows] - xq, axis=1)
        w = ref_weights(dist, n, kernel)
        np.testing.assert_allclose(info["weights"], w, rtol=1e-9)
        if info["fallback"] == "ridge":
            # the penalised affine fit on all n points, evaluated at xq (the
            # fallback's ridge leaves a condition number ~1e6, and xq may lie
            # well outside the points: 1e-7 of the size of the terms summed, per
            # output; relative to the output itself is no bound where the terms
            # cancel, and how much they cancel moves with the CPU's rounding)
            beta = ref_wls(ref_features(X[rows], 1), Y[rows], w, info["penalty"])
            a = ref_features(xq, 1)[0]
            assert np.all(np.abs(y - a @ beta) <= 1e-7 * (np.abs(a) @ np.abs(beta))), (y, a @ beta)
        else:
            # tricube, n = 2: the nearest point carries all but ~1e-17 of the weight
            assert info["fallback"] == "weighted mean" and kernel == "tricube" and n == 2
            np.testing.assert_allclose(y, w @ Y[rows] / w.sum(), rtol=1e-12)


def test_ridge_fallback_on_too_few_points_interpolates_nearly():
    # 3 points in 4-d, uniform weights: the ridge fit is (almost) the minimum-norm
    # affine interpolant, which reproduces the data at the data points.
    rng = np.random.default_rng(3)
    X = rng.random((3, 4))
    Y = rng.normal(size=(3, 2))
    model = LocallyWeightedRegression(kernel="uniform").fit(X, Y)
    for i in range(3):
        y, info = predict_one(model, X[i])
        assert info["fallback"] == "ridge"
        np.testing.assert_allclose(y, Y[i], atol=1e-4 * np.abs(Y).max())


def test_duplicate_points_give_their_mean():
    rng = np.random.default_rng(4)
    X = np.tile([[0.5, 0.5]], (20, 1))
    Y = rng.normal(size=(20, 3))
    for kernel in KERNELS:
        # (a ridge alone, the default 1e-8, makes the fit defined: the fallback is tested without one)
        model = LocallyWeightedRegression(kernel=kernel, ridge=0.0).fit(X, Y)
        for xq in ([0.5, 0.5], [0.1, 0.9]):
            y, info = predict_one(model, xq)
            assert info["fallback"] == "ridge" and info["reason"] == "degenerate neighbourhood"
            k = info["k"]
            # all k duplicates are at one distance, so their weights are equal
            np.testing.assert_allclose(y, Y[info["indices"]].mean(axis=0), rtol=1e-8, atol=1e-10)
            assert info["press"] == pytest.approx(ref_loo(X[info["indices"]], Y[info["indices"]],
                                                          np.full(k, np.linalg.norm(X[0] - xq)), k, kernel, 0),
                                                  rel=1e-6)


def test_collinear_points_fall_back_to_ridge_along_the_line():
    # Points on a line in the plane, y linear along it: the slope across the line
    # is undetermined. The ridge fallback sets it to ~0, so the estimate off the
    # line is the value at the foot of the perpendicular.
    t = np.linspace(0.0, 1.0, 30)
    direction = np.array([0.6, 0.8])
    X = np.outer(t, direction) + [0.1, 0.2]
    Y = (2.0 + 3.0 * t)[:, None]
    model = LocallyWeightedRegression(kernel="gaussian", ridge=0.0).fit(X, Y)
    for s, off in ((0.3, 0.0), (0.5, 0.2), (0.7, -0.1)):
        xq = [0.1, 0.2] + s * direction + off * np.array([-0.8, 0.6])
        y, info = predict_one(model, xq)
        assert info["fallback"] == "ridge" and info["reason"] == "degenerate neighbourhood"
        assert y[0] == pytest.approx(2.0 + 3.0 * s, abs=1e-4)
        # the criterion is the leave-one-out of the penalised fit that was used
        k = info["k"]
        Xc, dist, rows = sorted_candidates(X, np.asarray(xq), k)
        np.testing.assert_array_equal(rows, info["indices"])
        assert info["press"] == pytest.approx(ref_loo(Xc, Y[rows], dist, k, "gaussian", 1, info["penalty"]),
                                              rel=1e-6)


def test_degree_two_with_too_few_points_lowers_the_degree_or_uses_ridge():
    rng = np.random.default_rng(8)
    X = rng.random((8, 3))  # a full quadratic in 3-d has 10 terms
    Y = smooth(X, 2, rng)
    model = LocallyWeightedRegression(degree=2, kernel="uniform").fit(X, Y)
    y, info = predict_one(model, rng.random(3))
    assert np.isfinite(y).all()
    assert info["reason"] == "too few points"
    assert info["fallback"] == "ridge"


def test_duplicates_exclude_small_neighbourhoods_only():
    # The nearest two candidates coincide. Leaving out the third point at k = 3
    # (or either point at k = 2) leaves no slope information, so H_ii = 1 there:
    # both are excluded and the criterion is used from k = 4 on; no fallback.
    X = np.array([[0.0], [0.0], [1.0], [1.0], [2.0]])
    Y = np.array([[1.0], [1.2], [3.0], [2.9], [5.1]])
    y, info = local_fit(X, Y, np.abs(X[:, 0]), np.array([0.0]),
                        LWRParams(kernel="uniform", degree=1, min_neighbors=2, ridge=0.0))
    assert info["fallback"] is None
    assert math.isinf(info["press_curve"][2]) and math.isinf(info["press_curve"][3])
    for k in (4, 5):
        assert info["press_curve"][k] == pytest.approx(ref_loo(X, Y, np.abs(X[:, 0]), k, "uniform", 1), rel=1e-9)


def test_lower_degree_fallback(monkeypatch):
    # Two distinct locations, each twice: a quadratic in 1-d is singular there.
    X = np.array([[0.0], [0.0], [1.0], [1.0]])
    Y = np.array([[1.0], [1.2], [3.0], [2.9]])
    dist = np.abs(X[:, 0] - 0.3)
    order = np.argsort(dist, kind="stable")
    X, Y, dist = X[order], Y[order], dist[order]
    xq = np.array([0.3])
    y, info = local_fit(X, Y, dist, xq, LWRParams(kernel="uniform", degree=2, ridge=0.0))
    assert info["fallback"] == "ridge" and info["degree"] == 2
    # Without the ridge step's penalty the next step is the lower degree, whose
    # estimate is the plain line through the two pairs' means.
    import kickctl.learning.lwr as lwr

    monkeypatch.setattr(lwr, "FALLBACK_RIDGE", 0.0)
    y, info = local_fit(X, Y, dist, xq, LWRParams(kernel="uniform", degree=2, ridge=0.0))
    assert info["fallback"] == "degree 1" and info["degree"] == 1 and info["k"] == 4
    assert y[0] == pytest.approx(1.1 + 0.3 * (2.95 - 1.1), rel=1e-12)
    assert info["press"] == pytest.approx(ref_loo(X, Y, dist, 4, "uniform", 1), rel=1e-9)


def test_weighted_mean_is_the_last_resort():
    # two points with the tricube: the second (the k-th) carries ~2.7e-17 of the
    # weight, so the first has leverage ~1 in a fit of any degree and no
    # leave-one-out residual is defined: the estimate is the weighted mean,
    # i.e. (to 1e-16) the nearest point's output.
    X = np.array([[0.0], [1.0]])
    Y = np.array([[1.0], [3.0]])
    y, info = local_fit(X, Y, np.array([0.2, 0.8]), np.array([0.2]), LWRParams(kernel="tricube"))
    assert info["fallback"] == "weighted mean" and info["reason"] == "too few points"
    assert y[0] == pytest.approx(1.0, abs=1e-15)
    assert math.isinf(info["press"])


def test_random_degenerate_memories_never_give_nan():
    rng = np.random.default_rng(9)
    seen = set()
    for trial in range(150):
        n = int(rng.integers(1, 25))
        d = int(rng.integers(1, 5))
        # coarse integer grids: many duplicates and collinear subsets
        X = rng.integers(0, 2, size=(n, d)).astype(float)
        Y = rng.normal(size=(n, 2))
        model = LocallyWeightedRegression(kernel=KERNELS[trial % 3], degree=int(rng.integers(0, 3))).fit(X, Y)
        Q = rng.integers(-1, 3, size=(3, d)).astype(float)
        out, infos = model.predict(Q, return_info=True)
        assert np.isfinite(out).all()
        for info in infos:
            assert np.isfinite(info["weights"]).all() and (info["weights"] >= 0).all()
            assert not math.isnan(info["press"])
            seen.add(info["fallback"])
    assert {"ridge", "weighted mean"} <= seen


# ----------------------------------------------------------------- estimator
def test_batch_and_single_predictions_agree():
    rng = np.random.default_rng(10)
    X = rng.random((300, 4))
    Y = smooth(X, 5, rng)
    model = LocallyWeightedRegression().fit(X, Y)
    Q = rng.random((15, 4)) * 1.2 - 0.1
    batch, infos = model.predict(Q, return_info=True)
    assert batch.shape == (15, 5)
    np.testing.assert_array_equal(model.predict(Q), batch)
    for row, xq in enumerate(Q):
        y, info = predict_one(model, xq)
        np.testing.assert_array_equal(y, batch[row])
        assert info["k"] == infos[row]["k"]
        np.testing.assert_array_equal(info["indices"], infos[row]["indices"])


def test_info_indices_are_the_k_nearest_training_rows():
    rng = np.random.default_rng(12)
    X = rng.random((500, 3))
    Y = smooth(X, 2, rng)
    model = LocallyWeightedRegression(kernel="uniform", ridge=0.0).fit(X, Y)
    xq = rng.random(3)
    y, info = predict_one(model, xq)
    k = info["k"]
    nearest = np.argsort(np.linalg.norm(X - xq, axis=1))[:k]
    np.testing.assert_array_equal(info["indices"], nearest)
    np.testing.assert_array_equal(info["weights"], np.ones(k))
    beta = ref_wls(ref_features(X[nearest], 1), Y[nearest], np.ones(k))
    np.testing.assert_allclose(y, ref_features(xq, 1)[0] @ beta, rtol=1e-9)
    # default bounds: min = terms + 1 = 5, max = 40
    assert sorted(info["press_curve"]) == list(range(5, 41))


def test_one_dimensional_outputs_and_inputs():
    X = np.linspace(0, 1, 50)[:, None]
    model = LocallyWeightedRegression().fit(X, 3 * X[:, 0] - 1)
    assert model.predict([[0.5]]).shape == (1,)
    assert model.predict([[0.2], [0.4]]).shape == (2,)
    assert model.predict([[0.5]])[0] == pytest.approx(0.5)
    assert model.n_outputs_ == 1 and model.n_features_in_ == 1


def test_params_and_validation():
    model = LocallyWeightedRegression(kernel="gaussian", max_neighbors=12)
    assert model.get_params() == {"kernel": "gaussian", "degree": 1, "neighbors": "press",
                                  "min_neighbors": None, "max_neighbors": 12, "ridge": 1e-8, "selection": "press"}
    assert model.set_params(ridge=0.1) is model and model.ridge == 0.1
    with pytest.raises(ValueError, match="Invalid parameter 'bandwidth'"):
        model.set_params(bandwidth=1.0)
    for bad in (dict(kernel="box"), dict(degree=3), dict(neighbors="loo"), dict(neighbors=0),
                dict(min_neighbors=10, max_neighbors=5), dict(max_neighbors=None), dict(ridge=-1.0),
                dict(ridge=math.inf)):
        with pytest.raises(ValueError):
            LocallyWeightedRegression(**bad).fit(np.zeros((3, 1)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match="ascending"):
        local_fit(np.zeros((2, 1)), np.zeros((2, 1)), np.array([1.0, 0.5]), np.zeros(1))
    with pytest.raises(ValueError, match="at least one"):
        local_fit(np.zeros((0, 1)), np.zeros((0, 1)), np.zeros(0), np.zeros(1))


X3, Y3 = np.linspace(0, 1, 12).reshape(6, 2), np.arange(6.0)


@pytest.mark.parametrize("X, y, error, match", [
    ([[0.0], [np.nan]], [1.0, 2.0], ValueError, "Input X contains NaN"),
    ([[0.0], [np.inf]], [1.0, 2.0], ValueError, "Input X contains infinity"),
    ([[0.0], [1.0]], [1.0, np.nan], ValueError, "Input y contains NaN"),
    (np.empty((0, 2)), np.empty(0), ValueError, "0 sample"),
    (X3 + 1j, Y3, ValueError, "Complex data not supported"),
    (scipy.sparse.csr_matrix(X3), Y3, TypeError, "Sparse data was passed"),
    (X3, Y3[:5], ValueError, "inconsistent numbers of samples"),
], ids=["nan", "inf", "nan-y", "empty", "complex", "sparse", "lengths"])
def test_fit_refuses_bad_data_with_a_clear_error(X, y, error, match):
    with pytest.raises(error, match=match):
        LocallyWeightedRegression().fit(X, y)


@pytest.mark.parametrize("Xq, error, match", [
    ([0.0, 0.0], ValueError, "Expected 2D array, got 1D array"),
    ([[0.0, 0.0, 0.0]], ValueError, "has 3 features, but LocallyWeightedRegression is expecting 2"),
    ([[0.0, np.nan]], ValueError, "Input X contains NaN"),
    (np.empty((0, 2)), ValueError, "0 sample"),
    (scipy.sparse.csr_matrix([[0.0, 1.0]]), TypeError, "Sparse data was passed"),
], ids=["1-d", "features", "nan", "empty", "sparse"])
def test_predict_refuses_bad_queries_with_a_clear_error(Xq, error, match):
    with pytest.raises(error, match=match):
        LocallyWeightedRegression().fit(X3, Y3).predict(Xq)


def test_predict_before_fit_says_so():
    from sklearn.exceptions import NotFittedError

    with pytest.raises(NotFittedError, match="not fitted yet"):
        LocallyWeightedRegression().predict([[0.0, 0.0]])


# (a fixed k and the query selection too: their paths through fit and predict differ from PRESS's. A degree-2
# fit with the default max_neighbors of 40 refuses scikit-learn's 10-feature data by design, 67 neighbours
# needed: with max_neighbors=80 it passes every check, in minutes, so it is not run here)
@parametrize_with_checks([LocallyWeightedRegression(), LocallyWeightedRegression(degree=0, kernel="gaussian"),
                          LocallyWeightedRegression(neighbors=5, kernel="uniform", selection="query")])
def test_scikit_learn_estimator_checks(estimator, check):
    check(estimator)


def test_works_in_a_pipeline_cross_validation_and_a_grid_search(global_random_seed):
    from sklearn.model_selection import GridSearchCV, KFold, cross_val_score
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    rng = np.random.default_rng(global_random_seed)
    X = rng.random((240, 2)) * [10.0, 0.1]   # mixed units: the scaler makes the distances meaningful
    y = np.sin(X[:, 0] / 2) + np.sin(60 * X[:, 1])
    folds = KFold(4, shuffle=True, random_state=0)
    pipe = make_pipeline(StandardScaler(), LocallyWeightedRegression())
    scores = cross_val_score(pipe, X, y, cv=folds)
    # Until issue 37 one fold in about twenty was ruined by one wild prediction, down to R^2 = -1.3 (seed 82:
    # test_press_does_not_pick_a_neighbourhood_whose_last_point_has_no_weight). Since, over seeds 0-99, every
    # fold scored 0.879 at least (seed 5), the second-lowest 0.986 and the median 0.991.
    assert scores.shape == (4,) and np.median(scores) > 0.95 and scores.min() > 0.8
    search = GridSearchCV(pipe, {"locallyweightedregression__degree": [0, 1],
                                 "locallyweightedregression__kernel": ["uniform", "tricube"]}, cv=folds).fit(X, y)
    assert search.best_params_["locallyweightedregression__degree"] == 1   # a local line beats a local mean
    assert search.best_estimator_.score(X, y) > 0.95
    # without the scaler the neighbourhoods span the whole of the small-unit axis and miss its wave
    raw = cross_val_score(LocallyWeightedRegression(), X, y, cv=folds)
    # (over seeds 0-99: raw.mean() at most 0.665, and at least 0.327 below the scaled median)
    assert raw.mean() < 0.75 and raw.mean() < np.median(scores) - 0.25


def test_press_does_not_pick_a_neighbourhood_whose_last_point_has_no_weight():
    # seed 82 of the pipeline test, its first fold, the worst point: an error of 11.1 on a function within
    # [-2, 2] before issue 37 (k = 4, weights [2.7e-17, 0.020, 0.031, 0.575], max leverage 0.981: an affine
    # fit pinned by its three weighted points, extrapolated); selection="query" there is 0.084 off.
    from sklearn.model_selection import KFold
    from sklearn.preprocessing import StandardScaler

    rng = np.random.default_rng(82)
    X = rng.random((240, 2)) * [10.0, 0.1]
    y = np.sin(X[:, 0] / 2) + np.sin(60 * X[:, 1])
    train, test = next(KFold(4, shuffle=True, random_state=0).split(X))
    scaler = StandardScaler().fit(X[train])
    model = LocallyWeightedRegression().fit(scaler.transform(X[train]), y[train])
    errors = np.abs(model.predict(scaler.transform(X[test])) - y[test])
    assert errors.max() < 1.0, errors.max()


@pytest.mark.parametrize("d", [1, 2, 3])
def test_no_neighbourhood_has_fewer_weighted_points_than_terms(d, global_random_seed):
    # the tricube gives the k-th neighbour (and any tied with it) a weight of about 2.7e-17: a candidate
    # k counts only its points of non-negligible weight, which must outnumber the affine fit's d + 1 terms
    from kickctl.learning.lwr import NEGLIGIBLE_WEIGHT, local_fit

    rng = np.random.default_rng(global_random_seed)
    X = rng.random((60, d))
    Y = np.sin(3 * X).sum(axis=1) + 0.05 * rng.standard_normal(60)
    for q in rng.random((20, d)) * 1.2 - 0.1:
        dist = np.linalg.norm(X - q, axis=1)
        order = np.argsort(dist)
        _, info = local_fit(X[order], Y[order], dist[order], q)
        w = info["weights"]
        assert info["fallback"] is None
        assert (w > NEGLIGIBLE_WEIGHT * w.max()).sum() > d + 1, (info["k"], w)


def test_one_set_of_defaults_the_regimens():
    import dataclasses

    from kickctl.regimen.schema import LearnerSpec

    assert dataclasses.asdict(LWRParams()) == {"kernel": "tricube", "degree": 1, "neighbors": "press",
                                               "min_neighbors": None, "max_neighbors": 40, "ridge": 1e-8,
                                               "selection": "press"}
    assert LocallyWeightedRegression().get_params() == dataclasses.asdict(LWRParams())
    assert LearnerSpec().params() == LWRParams()


@pytest.mark.parametrize("bad, field", [(dict(kernel="box"), "kernel"), (dict(degree=True), "degree"),
                                        (dict(neighbors=2.5), "neighbors"), (dict(min_neighbors=0), "min_neighbors"),
                                        (dict(max_neighbors=None), "max_neighbors"),
                                        (dict(min_neighbors=41), "min_neighbors"), (dict(ridge=math.nan), "ridge"),
                                        (dict(selection="loo"), "selection")])
def test_params_name_the_bad_setting(bad, field):
    with pytest.raises(ValueError, match=rf"^{field} "):
        LWRParams(**bad)


def test_predict_uses_the_settings_resolved_at_fit():
    # Two locations, each twice: a 1-d quadratic is singular there and, without the
    # ridge step's penalty, the fit falls back to degree 1. That fallback keeps the
    # fitted min_neighbors_ (4 for degree 2), where a degree-1 fit alone would start at 3.
    X = np.array([[0.0], [0.0], [1.0], [1.0]])
    Y = np.array([[1.0], [1.2], [3.0], [2.9]])
    model = LocallyWeightedRegression(kernel="uniform", degree=2, ridge=0.0).fit(X, Y)
    assert model.min_neighbors_ == 4 and model.params_.min_neighbors == 4
    import kickctl.learning.lwr as lwr

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(lwr, "FALLBACK_RIDGE", 0.0)
        y, info = predict_one(model, [0.3])
    assert info["fallback"] == "degree 1" and list(info["press_curve"]) == [4]
    # parameters set after fit take effect at the next fit, not in predict
    before = model.predict(np.array([[0.3], [0.8]]))
    model.set_params(min_neighbors=2, kernel="gaussian", ridge=0.5)
    np.testing.assert_array_equal(model.predict(np.array([[0.3], [0.8]])), before)
    assert not np.array_equal(model.fit(X, Y).predict(np.array([[0.3], [0.8]])), before)


def test_a_fit_whose_default_min_neighbors_exceeds_max_neighbors_is_refused():
    X = np.random.default_rng(0).random((100, 8))  # a full quadratic in 8-d has 45 terms: needs 46 points
    with pytest.raises(ValueError, match=r"max_neighbors \(40\) is below the 46 neighbours a degree-2 fit in 8"):
        LocallyWeightedRegression(degree=2).fit(X, X[:, 0])
    assert LocallyWeightedRegression(degree=2, max_neighbors=46).fit(X, X[:, 0]).min_neighbors_ == 46
    assert LocallyWeightedRegression(degree=2, neighbors=50).fit(X, X[:, 0]).params_.min_neighbors is None


def test_top_level_export():
    import kickctl

    assert kickctl.LocallyWeightedRegression is LocallyWeightedRegression


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(6)
