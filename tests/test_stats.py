"""Robust statistics (kickctl.stats, compare-runs): checked against brute-force recomputation."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from kickctl.cli import app
from kickctl.stats import improvement_interval, iqm, iqm_interval, probability_of_improvement
from tests.support.paths import ROOT



def brute_iqm(values):
    v = sorted(values)
    k = len(v) // 4  # floor(n/4) cut from each end
    kept = v[k:len(v) - k]
    return sum(kept) / len(kept)


def brute_poi(a, b, lower=True):
    wins = 0.0
    for x in a:
        for y in b:
            wins += 1.0 if (x < y if lower else x > y) else 0.5 if x == y else 0.0
    return wins / (len(a) * len(b))


def exact_bootstrap(strata, statistic):
    """Every resample of every stratum (with replacement, its own size), each equally likely."""
    per = [list(itertools.product(s, repeat=len(s))) for s in strata]
    return np.array([statistic(*combo) for combo in itertools.product(*per)])


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 20, 21])
def test_iqm_is_the_mean_of_the_middle_half(n):
    x = list(np.random.default_rng(n).normal(size=n) ** 3)
    assert iqm(x) == pytest.approx(brute_iqm(x))
    assert iqm(x + [None, float("nan")]) == pytest.approx(brute_iqm(x))  # missing values are left out
    assert iqm([]) is None


def test_probability_of_improvement_counts_pairs_and_half_ties():
    a, b = [1, 2, 2, 5], [2, 3, 0]
    assert probability_of_improvement(a, b) == pytest.approx(brute_poi(a, b))
    assert probability_of_improvement(a, b, lower_is_better=False) == pytest.approx(brute_poi(a, b, lower=False))
    rng = np.random.default_rng(3)
    a, b = list(rng.integers(0, 6, 13)), list(rng.integers(0, 6, 9))
    assert probability_of_improvement(a, b) == pytest.approx(brute_poi(a, b))
    assert probability_of_improvement(a, b) + probability_of_improvement(b, a) == pytest.approx(1.0)


def test_the_stratified_iqm_interval_is_the_exact_bootstrap_distributions_percentiles():
    # two strata far apart: a stratified resample always holds 3 values of the first and 4 of the
    # second, an unstratified one does not, so the two exact distributions differ widely
    strata = [[0.0, 0.3, 1.1], [10.0, 10.5, 12.0, 13.5]]
    exact = exact_bootstrap(strata, lambda s, t: brute_iqm(list(s) + list(t)))
    lo, hi = np.percentile(exact, [2.5, 97.5])
    pooled = strata[0] + strata[1]
    unstratified = np.array([brute_iqm(list(c)) for c in itertools.product(pooled, repeat=len(pooled))])
    ulo, uhi = np.percentile(unstratified, [2.5, 97.5])
    assert abs(ulo - lo) > 1.0  # the check below can tell them apart
    got = iqm_interval(strata, resamples=20000)
    assert got["iqm"] == pytest.approx(brute_iqm(pooled))
    spread = exact.max() - exact.min()
    assert got["ci"][0] == pytest.approx(lo, abs=0.03 * spread)
    assert got["ci"][1] == pytest.approx(hi, abs=0.03 * spread)


def test_the_improvement_interval_is_the_exact_bootstrap_distributions_percentiles():
    a, b = [1.0, 4.0, 2.5], [3.0, 5.0, 2.0]
    exact = exact_bootstrap([a, b], lambda s, t: brute_poi(s, t))
    lo, hi = np.percentile(exact, [2.5, 97.5])
    got = improvement_interval(a, b, resamples=20000)
    assert got["p"] == pytest.approx(brute_poi(a, b))
    assert got["ci"][0] == pytest.approx(lo, abs=0.03)
    assert got["ci"][1] == pytest.approx(hi, abs=0.03)


def test_intervals_are_reproducible_and_depend_on_the_seed_only():
    x = list(np.random.default_rng(0).normal(size=20))
    y = list(np.random.default_rng(1).normal(size=20))
    first = iqm_interval([x]), improvement_interval(x, y)
    iqm_interval([y])  # other computations in between change nothing
    assert (iqm_interval([x]), improvement_interval(x, y)) == first
    assert iqm_interval([x], seed=7)["ci"] != first[0]["ci"]


def test_too_few_values_give_no_interval():
    assert iqm_interval([[0.3]]) == {**iqm_interval([[0.3]]), "iqm": 0.3, "ci": None, "n": 1}
    assert improvement_interval([1.0], [2.0, 3.0])["ci"] is None
    assert improvement_interval([], [2.0])["p"] is None


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("stats")
    runs = []
    for name, k in (("a", 20), ("b", 40)):
        res = CliRunner().invoke(app, ["train", str(ROOT / "regimens" / "stand-kick.yaml"), "--backend", "analytic",
                                       "--episodes", "5", "--seed", "3", "--set", f"learner.max_neighbors={k}",
                                       "--set", "evaluation.conditions=10", "--out", str(out), "--name", name,
                                       "--no-figures"])
        assert res.exit_code == 0, res.stderr
        assert CliRunner().invoke(app, ["evaluate", str(out / name)]).exit_code == 0
        runs.append(out / name)
    return runs


def test_compare_runs_json_has_the_robust_statistics_of_the_episodes(two_runs):
    res = CliRunner().invoke(app, ["compare-runs", *map(str, two_runs), "--json"])
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    rows = [r["per_episode"] for r in out["runs"]]
    for run, eps in zip(out["runs"], rows):
        for m in ("trials_total", "mean_error", "worst_error", "success_rate"):
            assert run["robust"][m]["iqm"] == pytest.approx(brute_iqm([e[m] for e in eps]))
            lo, hi = run["robust"][m]["ci"]
            assert lo <= run["robust"][m]["iqm"] <= hi
        assert run["metrics"]["mean_error"]["se"] is not None  # today's statistics are still there
    (test,) = out["tests"]
    for m in ("trials_total", "mean_error"):
        assert test["improvement"][m]["p"] == pytest.approx(brute_poi([e[m] for e in rows[0]], [e[m] for e in rows[1]]))
        assert test[m]["p"] is not None  # beside the rank test
    again = CliRunner().invoke(app, ["compare-runs", *map(str, two_runs), "--json"])
    assert again.stdout == res.stdout  # seeded: the same runs give the same numbers


def test_compare_runs_prints_them(two_runs):
    res = CliRunner().invoke(app, ["compare-runs", *map(str, two_runs)])
    assert res.exit_code == 0
    assert "IQM trials to learn" in res.stdout and "probability of improvement" in res.stdout
    assert "a over b: fewer trials" in res.stdout
