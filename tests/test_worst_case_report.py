"""benchmarks/worst_case.py: the split of a worst-case error adds up to it, and the template renders.

The diagnosis itself (the check study's 20 episodes, a search of PyBullet kicks per worst condition) is run
by hand."""

from __future__ import annotations

import pytest

from benchmark_module import load_benchmark
from markdown_check import check_markdown


@pytest.fixture(scope="module")
def worst():
    return load_benchmark("worst_case")


@pytest.mark.parametrize("d", [
    {"error": 0.5, "feasible": True, "floor": 0.1, "model_error": 0.3, "predicted_miss": 0.1},
    {"error": 0.2, "feasible": True, "floor": 0.4, "model_error": 0.0, "predicted_miss": 0.0},  # floor above: capped
    {"error": 0.3, "feasible": True, "floor": 0.0, "model_error": 0.0, "predicted_miss": 0.0},
    {"error": 4.2, "feasible": False, "floor": None, "model_error": None, "predicted_miss": None},
])
def test_the_shares_of_a_worst_case_add_up_to_it(worst, d):
    s = worst.shares(d)
    assert sum(s.values()) == pytest.approx(d["error"], rel=1e-12) and min(s.values()) >= 0
    if not d["feasible"]:
        assert s["penalty"] == d["error"]
    else:
        assert s["unreachable"] == min(d["floor"], d["error"])
        if d["model_error"] + d["predicted_miss"] > 0:
            assert s["model"] / s["predicted"] == pytest.approx(d["model_error"] / d["predicted_miss"])


def test_the_text_is_well_formed(worst):
    row = "| 2 | 0.784 | 3.93 | +0.58 | -1.99, 0.51 | yes | 0.604 | 0.466 | 0.318 | 0.542 (100%) |"
    text = worst.render("worst-case.md.j2", cmd="c", now="n", run="r", seed=9091, episodes=1, search=8, rows=[row],
                        shares={"penalty": "0%", "unreachable": "31%", "model": "62%", "predicted": "8%"},
                        mean_worst="0.784", far=1, infeasible=0,
                        fix={"tune_seed": 8081, "check_seed": 9191, "tune_path": "t", "check_path": "c",
                             "tune_rows": ["| 1.0 | 1/1 | 1 | 2 | 3 |  |"], "check_rows": ["| 1.0 | 1/1 | 1 | 2 | 3 |  |"],
                             "chosen": "10.0", "verdict": "v"})
    assert len(check_markdown(text)) == 3 and row in text


def test_the_fix_is_chosen_on_one_seed_and_checked_on_another(worst):
    tune, check = worst.fix_studies("10.0")
    assert tune.seed != check.seed and [dict(c.overrides)[worst.KEY] for c in check.cells] == ["1.0", "10.0"]
    # every cell pins the weight, so neither study moves when the default does: the check's first cell is the
    # rolling default as the report found it (1.0); docs/peers.md later made the chosen weight the default
    assert all(worst.KEY in dict(c.overrides) for c in tune.cells + check.cells)
    assert dict(check.cells[0].overrides)[worst.KEY] == "1.0"
