"""The compiled solve and likelihood (kickctl.learning.gp.compiled, .compiled_likelihood) against their
numpy references in kickctl.learning.gp (forward, likelihood): the same objective, the same Newton steps to
the same end points, the same likelihood, to rounding; and the small eigensolver against LAPACK."""

import math

import numpy as np
import pytest

pytest.importorskip("sklearn")

from tests.support.gp_data import gp_data  # noqa: E402

import kickctl.learning.gp as gp  # noqa: E402
from kickctl.learning.gp import forward, kernel, likelihood  # noqa: E402
from kickctl.learning.gp.compiled import _eigh, proximal_newton  # noqa: E402


@pytest.mark.parametrize("outputs", ["separate", "shared"])
@pytest.mark.parametrize("w", [0.0, 1.0, 10.0])
def test_the_compiled_objective_is_the_numpy_objective(outputs, w):
    """maxiter=0 returns the values, gradients and Hessians at the starts (anchored there, so the
    regulariser adds only its curvature): the numpy objective's, divided by the unit."""
    X0, H, XF = gp_data(45, seed=21)
    model = gp.GPForward(outputs=outputs, seed=3).fit(X0, H, XF)
    st = model._gp.stack
    rng = np.random.default_rng(22)
    m, unit, rho = 9, 0.37, 1e-3
    x0, start, T = rng.random((m, 2)), rng.random((m, 4)), rng.normal(size=(m, 2))
    J, g, Hs = st.objective(np.concatenate([x0, start], axis=1), T, w, 2, 2)
    X, f, gc, Hc, anchor, its = proximal_newton(st.X, st.Linv, st.alpha, st.y_mean, st.y_std, st.s2, st.constant,
                                                st.length, x0, T, start, np.zeros((m, 4)), np.ones((m, 4)), w, unit,
                                                rho, 1, 0, 1e-10, 20, 0.25, 1e-6, 1e-4)
    np.testing.assert_array_equal(X, start)
    np.testing.assert_array_equal(anchor, start)
    np.testing.assert_array_equal(its, 0)
    # the means carry rounding of |k| |alpha| eps (alpha is large where the noise is small): 1e-12 of J here
    np.testing.assert_allclose(f, J / unit, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(gc, g / unit, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(Hc, Hs / unit + 2 * rho * np.eye(4), rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(Hc, np.swapaxes(Hc, 1, 2))


@pytest.mark.parametrize("n, outputs, w", [(12, "separate", 1.0), (60, "separate", 10.0), (60, "shared", 0.0),
                                           (180, "separate", 1.0)])
def test_the_compiled_solve_ends_where_the_numpy_solve_ends(monkeypatch, n, outputs, w):
    """Both paths from the same starts, on boxes that bind and boxes that do not: the same end points and
    objective to rounding, hence the same choice."""
    X0, H, XF = gp_data(n, seed=n)
    model = gp.GPForward(outputs=outputs, seed=4).fit(X0, H, XF)
    rng = np.random.default_rng(n + 1)
    k = 10
    x0s = rng.random((k, 2))
    targets = XF[rng.integers(n, size=k)] + 0.05 * rng.normal(size=(k, 2))
    targets[:2] += 5.0  # out of reach: the solve ends on the box's faces
    low = np.where(rng.random((k, 4)) < 0.3, 0.2, 0.0)
    high = np.where(rng.random((k, 4)) < 0.3, 0.7, 1.0)
    out = {}
    for compiled in (False, True):
        monkeypatch.setattr(forward, "COMPILED_SOLVE", compiled)
        out[compiled] = model.solve_many(x0s, targets, low, high, starts=4, variance_weight=w,
                                         rngs=[np.random.default_rng([7, i]) for i in range(k)])
    on_face = 0
    for (h0, i0), (h1, i1) in zip(out[False], out[True]):
        np.testing.assert_allclose(h1, h0, rtol=0, atol=1e-8)
        # J near its minimum is small and carries the means' rounding (~1e-12 in output units) twice
        assert i1["objective"] == pytest.approx(i0["objective"], rel=1e-8, abs=1e-10)
        assert i1["starts"] == i0["starts"] and i1["data_starts"] == i0["data_starts"]
        on_face += bool(np.any((h1 == low[0]) | (h1 == high[0])))
    assert on_face >= 1  # the test reaches the held components


@pytest.mark.parametrize("e", [1, 2, 3, 4, 6])
def test_the_jacobi_eigensolver_is_lapacks_to_rounding(e):
    rng = np.random.default_rng(e)
    cases = []
    for _ in range(60):
        A = rng.normal(size=(e, e))
        cases.append(A + A.T)
    scaled = cases[0] * np.logspace(-6, 6, e)[:, None] * np.logspace(-6, 6, e)[None, :]
    cases += [scaled, np.diag(rng.normal(size=e)), np.eye(e), np.zeros((e, e)), np.ones((e, e))]
    for A in cases:
        lam, Q = _eigh(A)
        scale = max(np.abs(A).max(), 1e-300)
        np.testing.assert_allclose(Q @ np.diag(lam) @ Q.T, A, rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(Q.T @ Q, np.eye(e), rtol=0, atol=1e-13)
        np.testing.assert_allclose(np.sort(lam), np.linalg.eigvalsh(A), rtol=0, atol=1e-13 * scale)


@pytest.mark.parametrize("n", [5, 40, 130])
def test_the_compiled_likelihood_is_the_numpy_likelihood(n):
    X0, H, XF = gp_data(n, seed=n + 2)
    Z = np.concatenate([X0, H], axis=1)
    y = (XF - XF.mean(axis=0)) / XF.std(axis=0)
    D = (Z.T[:, :, None] - Z.T[:, None, :]) ** 2
    lo, hi = kernel.log_bounds(6)
    rng = np.random.default_rng(n)
    start = np.log([1.0] + [kernel.LENGTH_SCALE] * 6 + [kernel.NOISE_LEVEL])
    for theta in [start] + [rng.uniform(lo, hi) for _ in range(8)]:
        f0, g0 = likelihood._neg_lml_numpy(theta, D, y)
        f1, g1 = likelihood._neg_lml(theta, D, y)
        assert math.isfinite(f1) and f1 == pytest.approx(f0, rel=1e-9)
        np.testing.assert_allclose(g1, g0, rtol=1e-6, atol=1e-7 * np.abs(g0).max())


def test_the_compiled_likelihood_of_a_kernel_that_is_not_positive_definite_is_infinite():
    rng = np.random.default_rng(3)
    D = rng.random((2, 6, 6)) * 50
    D = D + D.transpose(0, 2, 1)  # symmetric but no squared distance: exp(-D / 2 l^2) is not a kernel
    D[:, np.arange(6), np.arange(6)] = 0.0
    D[:, 0, 1] = D[:, 1, 0] = 0.0  # two inputs alike ...
    D[:, 0, 2] = D[:, 2, 0] = 0.0
    D[:, 1, 2] = D[:, 2, 1] = 40.0  # ... whose third is alike the one and far from the other
    theta = np.log([1.0, 1.0, 1.0, 1e-6])
    assert likelihood._neg_lml_numpy(theta, D, np.ones((6, 1)))[0] == math.inf
    f, g = likelihood._neg_lml(theta, D, np.ones((6, 1)))
    assert f == math.inf and not g.any()
