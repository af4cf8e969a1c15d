"""Benchmark: LWR query time with PRESS-chosen neighbourhoods against memory size.

Run by hand (not part of the test suite)::

    .venv/bin/python benchmarks/bench_lwr.py            # the full table, about a minute
    .venv/bin/python benchmarks/bench_lwr.py --quick    # fewer queries

Setting: d = 4 inputs, p = 5 outputs, max_neighbors = 40, tricube kernel, affine
fits (so every query tries k = 6..40), no ridge (the naive baseline has none, so
the two must agree to rounding). For each memory size it times single-point
queries (what the learning loops do: one query per trial) and reports medians:

* ``lwr`` -- ``LocallyWeightedRegression.predict([x])`` (with scikit-learn's input checks): k-d tree
  query + batched closed-form PRESS over all k (``index`` and ``fit`` split it in two);
* ``naive`` -- the baseline, measured in the same run on the same queries: a
  full scan of all distances with a sort, then for each k a separate weighted
  least-squares fit and its hat matrix (one ``np.linalg.lstsq`` and one
  ``np.linalg.pinv`` per k). Its estimates are checked against ``lwr``'s.

A second table grows a ``GrowingIndex`` one point at a time (as the memory does)
and reports the cost of one add plus one 40-neighbour query, beside the same
index with the rebuild rule ``max(64, n / 8)`` as a baseline.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from kickctl import LocallyWeightedRegression
from kickctl.learning.index import GrowingIndex
from kickctl.learning.lwr import kernel_weights, local_fit

D, P, MAX_NEIGHBORS = 4, 5, 40


def make_data(n: int, rng: np.random.Generator):
    X = rng.random((n, D))
    A = rng.normal(size=(D, P))
    Y = np.sin(2.0 * X @ A) + 0.3 * (X**2) @ A + 0.01 * rng.normal(size=(n, P))
    return X, Y


def naive_predict(X, Y, xq, kmin=D + 2, kmax=MAX_NEIGHBORS):
    """Full scan, then one weighted least-squares fit and hat matrix per k."""
    dist = np.sqrt(((X - xq) ** 2).sum(axis=1))
    order = np.argsort(dist, kind="stable")[:kmax]
    Xc, Yc, dc = X[order], Y[order], dist[order]
    best = (math.inf, None)
    for k in range(kmin, kmax + 1):
        w = kernel_weights(dc, [k], "tricube")[0, :k]
        A = np.c_[np.ones(k), Xc[:k] - Xc[0]]
        sw = np.sqrt(w)[:, None]
        beta = np.linalg.lstsq(A * sw, Yc[:k] * sw, rcond=None)[0]
        H = A @ np.linalg.pinv(A.T @ (A * w[:, None])) @ (A.T * w)  # hat matrix A (A^T W A)^-1 A^T W
        h = np.diag(H)
        if h.max() >= 1 - 1e-10:
            continue
        r = Yc[:k] - A @ beta
        crit = (w * ((r / (1 - h)[:, None]) ** 2).sum(axis=1)).sum() / w.sum()
        if crit < best[0]:
            best = (crit, np.r_[1.0, xq - Xc[0]] @ beta)
    return best[1]


def median_us(fn, args_list, repeats):
    times = []
    for _ in range(repeats):
        for args in args_list:
            t0 = time.perf_counter_ns()
            fn(*args)
            times.append(time.perf_counter_ns() - t0)
    return float(np.median(times)) / 1e3


def bench_queries(sizes, n_queries, repeats, n_naive):
    rng = np.random.default_rng(20261214)
    rows = []
    for n in sizes:
        X, Y = make_data(n, rng)
        model = LocallyWeightedRegression(kernel="tricube", max_neighbors=MAX_NEIGHBORS, ridge=0.0).fit(X, Y)
        Q = rng.random((n_queries, D))
        t_lwr = median_us(model.predict, [(q[None],) for q in Q], repeats)   # one row: a batch of one
        t_index = median_us(model.index_.query, [(q, MAX_NEIGHBORS) for q in Q], repeats)
        cands = []
        for q in Q:
            dist, idx = model.index_.query(q, MAX_NEIGHBORS)
            cands.append((X[idx], Y[idx], dist, q))
        t_fit = median_us(lambda *a: local_fit(*a, model.params_), cands, repeats)
        naive_q = Q[:n_naive]
        t_naive = median_us(lambda q: naive_predict(X, Y, q), [(q,) for q in naive_q], 1)
        # same answers (same weights, same criterion, same choice of k)
        agree = max(float(np.abs(naive_predict(X, Y, q) - model.predict(q[None])[0]).max()) for q in naive_q[:20])
        rows.append((n, t_lwr, t_index, t_fit, t_naive, agree))
    return rows


class _EighthBuffer(GrowingIndex):
    """Baseline rebuild rule: buffer up to max(64, n / 8) points."""

    @staticmethod
    def buffer_limit(n: int) -> int:
        return max(64, n // 8)


def bench_growth(cls, n_final, marks):
    rng = np.random.default_rng(7)
    pts = rng.random((n_final, D))
    index = cls(D)
    out, times = [], []
    for i, p in enumerate(pts, start=1):
        t0 = time.perf_counter_ns()
        index.add(p)
        index.query(p, MAX_NEIGHBORS)
        times.append(time.perf_counter_ns() - t0)
        if i in marks:
            window = np.asarray(times[-max(1, i // 2) :])  # the second half of the growth so far
            out.append((i, float(np.median(window)) / 1e3, float(window.mean()) / 1e3, index.rebuilds))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer queries and repeats")
    args = ap.parse_args()
    sizes = [100, 1_000, 10_000, 100_000]
    n_queries, repeats, n_naive = (100, 2, 20) if args.quick else (300, 5, 60)

    print(f"LWR query, PRESS over k = {D + 2}..{MAX_NEIGHBORS}, d = {D}, p = {P}, tricube, affine; "
          f"median of {n_queries} queries x {repeats} repeats (naive: {n_naive} queries)")
    rows = bench_queries(sizes, n_queries, repeats, n_naive)
    base = rows[0][1]
    print(f"{'n':>8} {'lwr us':>9} {'index us':>9} {'fit us':>8} {'naive us':>10} {'naive/lwr':>10} "
          f"{'lwr/lwr@100':>12} {'log ratio':>10} {'max |diff|':>11}")
    for n, t_lwr, t_index, t_fit, t_naive, agree in rows:
        print(f"{n:>8} {t_lwr:>9.1f} {t_index:>9.1f} {t_fit:>8.1f} {t_naive:>10.1f} {t_naive / t_lwr:>10.1f} "
              f"{t_lwr / base:>12.2f} {math.log(n) / math.log(sizes[0]):>10.2f} {agree:>11.1e}")
    at_10k = dict((r[0], r[1]) for r in rows)[10_000]
    print(f"goal: < 1000 us a query at n = 10,000: {'met' if at_10k < 1000 else 'NOT met'} ({at_10k:.0f} us); "
          f"growth 100 -> 100,000: x{rows[-1][1] / base:.2f} (log ratio x{math.log(1e5) / math.log(100):.2f})")

    n_final = 20_000 if args.quick else 100_000
    marks = [m for m in (1_000, 10_000, 100_000) if m <= n_final]
    print(f"\nGrowingIndex grown one point at a time: add + {MAX_NEIGHBORS}-NN query per step, "
          f"median and mean over the second half of the growth to n; rebuild rule max(64, 2 sqrt n) "
          f"against the baseline max(64, n/8), same run")
    print(f"{'n':>8} {'median us':>10} {'mean us':>9} {'rebuilds':>9} {'n/8 median':>11} {'n/8 mean':>9} "
          f"{'n/8 rebuilds':>13} {'mean ratio':>11}")
    ours = bench_growth(GrowingIndex, n_final, marks)
    eighth = bench_growth(_EighthBuffer, n_final, marks)
    for (n, med, mean, rb), (_, med8, mean8, rb8) in zip(ours, eighth):
        print(f"{n:>8} {med:>10.1f} {mean:>9.1f} {rb:>9} {med8:>11.1f} {mean8:>9.1f} {rb8:>13} {mean8 / mean:>11.2f}")


if __name__ == "__main__":
    main()
