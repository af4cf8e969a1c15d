"""GrowingIndex against brute-force nearest neighbours (ascending distance, ties by index)."""

import numpy as np
import pytest

from kickctl.learning.index import GrowingIndex


def brute_knn(points, xq, k):
    """Naive reference: every distance, sorted by (distance, index)."""
    points = np.asarray(points, dtype=float).reshape(len(points), -1)
    d = np.sqrt(((points - xq) ** 2).sum(axis=1))
    order = np.lexsort((np.arange(len(points)), d))[:k]
    return d[order], order


def assert_matches_brute(index, points, xq, k):
    dist, idx = index.query(xq, k)
    ref_d, ref_i = brute_knn(points, xq, k)
    np.testing.assert_array_equal(idx, ref_i)
    np.testing.assert_allclose(dist, ref_d, rtol=1e-12, atol=0)


def test_empty_index_returns_empty_arrays():
    index = GrowingIndex()
    assert len(index) == 0
    dist, idx = index.query([0.5, 0.5], 3)
    assert dist.shape == (0,) and idx.shape == (0,)
    assert idx.dtype.kind == "i"
    index = GrowingIndex(dim=3)
    dist, idx = index.query(np.zeros((4, 3)), 5)
    assert dist.shape == (4, 0) and idx.shape == (4, 0)
    assert index.points.shape == (0, 3)


@pytest.mark.parametrize("d", [1, 2, 4, 7])
def test_bulk_queries_match_brute_force(d):
    rng = np.random.default_rng(d)
    pts = rng.normal(size=(3000, d))
    index = GrowingIndex(points=pts)
    assert index.n_buffered == 0
    for k in (1, 2, 17, 41):
        for xq in rng.normal(size=(10, d)) * 1.5:
            assert_matches_brute(index, pts, xq, k)


def test_k_is_clipped_to_the_number_of_points():
    rng = np.random.default_rng(1)
    pts = rng.random((5, 2))
    index = GrowingIndex(points=pts)
    dist, idx = index.query(rng.random(2), 50)
    assert len(idx) == 5 and sorted(idx) == list(range(5))
    assert np.all(np.diff(dist) >= 0)
    assert index.query(rng.random(2), 0)[1].shape == (0,)


def test_growing_one_point_at_a_time_matches_brute_force():
    rng = np.random.default_rng(2)
    pts = rng.random((1200, 3))
    queries = rng.random((3, 3))
    index = GrowingIndex(dim=3)
    rebuilds = []
    for n, p in enumerate(pts, start=1):
        index.add(p)
        assert len(index) == n
        # the buffer of recent points stays within its bound
        assert index.n_buffered <= max(64, 2 * np.sqrt(n))
        rebuilds.append(index.rebuilds)
        if n % 7 == 0 or n < 80:
            for xq in queries:
                assert_matches_brute(index, pts[:n], xq, 10)
    np.testing.assert_array_equal(index.points, pts)
    # rebuilds happened (so queries mixed tree and buffer) but only O(log n) times
    assert 5 <= rebuilds[-1] <= 30


def test_ties_are_broken_by_index_across_tree_and_buffer():
    # Integer grid points with duplicates: many exactly equal distances.
    rng = np.random.default_rng(3)
    pts = rng.integers(-3, 4, size=(700, 2)).astype(float)
    index = GrowingIndex(2)
    for n, p in enumerate(pts, start=1):
        index.add(p)
        if n % 5 == 0:
            for xq in ([0.0, 0.0], [0.5, 0.5], [1.0, -2.0]):
                for k in (1, 4, 9, 30):
                    assert_matches_brute(index, pts[:n], np.asarray(xq), k)


def test_all_points_identical():
    pts = np.ones((300, 2))
    index = GrowingIndex(points=pts)
    dist, idx = index.query([1.0, 1.0], 12)
    np.testing.assert_array_equal(idx, np.arange(12))
    np.testing.assert_array_equal(dist, np.zeros(12))


def test_batch_queries_equal_single_queries():
    rng = np.random.default_rng(4)
    pts = rng.random((500, 4))
    index = GrowingIndex(points=pts[:450])
    index.add(pts[450:])  # some points in the buffer
    assert index.n_buffered == 50
    Q = rng.random((20, 4))
    dist, idx = index.query(Q, 15)
    assert dist.shape == idx.shape == (20, 15)
    for row, xq in enumerate(Q):
        d1, i1 = index.query(xq, 15)
        np.testing.assert_array_equal(i1, idx[row])
        np.testing.assert_array_equal(d1, dist[row])


def test_points_view_is_read_only_and_in_insertion_order():
    index = GrowingIndex(points=[[1.0, 2.0], [3.0, 4.0]])
    index.add([5.0, 6.0])
    np.testing.assert_array_equal(index.points, [[1, 2], [3, 4], [5, 6]])
    with pytest.raises(ValueError):
        index.points[0, 0] = 9.0


def test_bad_input_is_refused():
    index = GrowingIndex(2)
    with pytest.raises(ValueError, match="dimension"):
        index.add([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="finite"):
        index.add([np.nan, 1.0])
    index.add([0.0, 0.0])
    with pytest.raises(ValueError, match="dimension"):
        index.query([0.0], 1)
    with pytest.raises(ValueError):
        index.query([0.0, 0.0], -1)
    assert len(index) == 1
