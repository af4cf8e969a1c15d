"""kickctl.studies.transfer's reading of the fitted correlations, against lists built by hand."""

from __future__ import annotations

import statistics

from kickctl.studies import transfer


def _row(i, trials, early, end):
    return {"episode": i, "trials": trials, "early": dict(zip("yz", early)), "rho": dict(zip("yz", end))}


def test_episodes_found_apart_early_are_counted_and_the_rest_of_the_tail_is_named():
    rows = [_row(0, 30, (0.99, 0.95), (0.99, 0.96)), _row(1, 1000, (0.9, 0.01), (0.99, 0.8)),
            _row(2, 300, (0.95, 0.7), (0.9, 0.6)), _row(3, 20, (0.4, 0.9), (0.99, 0.99)),
            _row(4, 40, (0.99, 0.99), (1.0, 1.0))]
    out = transfer._correlation_lines(rows)
    assert out["apart"] == 2 and out["n"] == 5 and out["apart_outputs"] == "y in 1, z in 1"
    assert out["apart_trials"] == "510" and out["apart_median"] == "510"          # episodes 1 and 3
    assert out["alike_trials"] == f"{(30 + 300 + 40) / 3:.4g}" and out["alike_median"] == "40"
    assert out["median"] == f"y {statistics.median([0.99, 0.99, 0.9, 0.99, 1.0]):.3f}, z 0.960"
    # of the three longest (1, 2, 4), episode 1 was apart early; 2 and 4 are the unexplained tail
    assert out["unexplained"].startswith("episode 2 (300 trials): least correlation 0.70 after 10 trials, 0.60")
    assert "episode 4 (40 trials)" in out["unexplained"] and "episode 1 " not in out["unexplained"]
    assert out["per_episode"].split("; ")[1] == "1: y 0.90 -> 0.99, z 0.01 -> 0.80 (1000 trials)"
