"""The associative memory: normalised neighbour queries and prediction, against brute force."""

import numpy as np
import pytest

from kickctl import LocallyWeightedRegression
from kickctl.learning.params import LWRParams
from kickctl.learning.memory import Memory


def test_nearest_matches_brute_force_in_normalised_units_while_growing():
    rng = np.random.default_rng(1)
    scale = np.array([3.0, 0.5, 20.0])
    mem = Memory(scale, h_dim=2)
    U = rng.uniform(-1, 1, size=(400, 3)) * scale
    for i, u in enumerate(U):
        mem.add(u, rng.normal(size=2), trial=i, kind="practice")
        if i % 37 == 0 or i == len(U) - 1:
            q = rng.uniform(-1, 1, 3) * scale
            d_ref = np.linalg.norm((U[: i + 1] - q) / scale, axis=1)
            k = min(5, i + 1)
            dist, rows = mem.nearest(q, k)
            np.testing.assert_allclose(dist, np.sort(d_ref)[:k], rtol=1e-12)
            assert set(rows) == set(np.argsort(d_ref, kind="stable")[:k])
    assert len(mem) == 400 and mem.meta(5).trial == 5


def test_prediction_equals_the_estimator_on_normalised_data():
    rng = np.random.default_rng(2)
    scale = np.array([2.0, 0.1])
    U = rng.uniform(0, 1, size=(300, 2)) * scale
    H = np.column_stack([np.sin(3 * U[:, 0]) + U[:, 1] * 5, U[:, 0] ** 2])
    mem = Memory(scale, h_dim=2)
    for u, h in zip(U, H):
        mem.add(u, h)
    est = LocallyWeightedRegression(kernel="tricube", degree=1, neighbors="press", max_neighbors=30).fit(U / scale, H)
    for q in rng.uniform(0, 1, size=(20, 2)) * scale:
        h_mem, info = mem.predict(q, LWRParams(kernel="tricube", degree=1, neighbors="press", max_neighbors=30))
        h_est, info_est = est.predict([q / scale], return_info=True)
        h_est, info_est = h_est[0], info_est[0]
        np.testing.assert_allclose(h_mem, h_est, rtol=1e-10, atol=1e-12)
        assert info["k"] == info_est["k"]
        assert len(info["rows"]) == info["k"]


def test_exact_repeats_are_not_stored_twice():
    mem = Memory([1.0], h_dim=1)
    assert mem.add([0.5], [1.0]) == 0
    assert mem.add([0.5], [1.0]) == 0  # same u, same h: no information
    assert mem.add([0.5], [2.0]) == 1  # same u, another h: a real experience
    assert mem.add([0.5], [2.0]) == 1  # ... and its repeat, though another row shares u
    assert len(mem) == 2 and mem.duplicates == 2


def test_bad_experiences_and_empty_memory_are_rejected():
    mem = Memory([1.0, 1.0], h_dim=3)
    with pytest.raises(ValueError, match="empty memory"):
        mem.predict([0.0, 0.0])
    with pytest.raises(ValueError, match="length"):
        mem.add([0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        mem.add([np.nan, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="positive"):
        Memory([1.0, 0.0], h_dim=1)


def test_an_experience_keeps_the_full_tuple_it_came_from():
    mem = Memory([1.0], h_dim=2)
    row = mem.add([0.3], [1.0, 2.0], trial=7, kind="goal", stage=2, x0=[2.5, 0.1], xf=[14.0, 0, 5, 0.2, 0.3])
    e = mem.meta(row)
    assert (e.trial, e.kind, e.stage, e.x0, e.xf) == (7, "goal", 2, (2.5, 0.1), (14.0, 0.0, 5.0, 0.2, 0.3))
