"""kickctl.studies.worst_case: the split of a worst-case error adds up to it, and the template renders.

The diagnosis itself (the check study's 20 episodes, a search of PyBullet kicks per worst condition) is run
by hand."""

from __future__ import annotations

import pytest

from kickctl.studies import TEMPLATES, worst_case as worst
from kickctl.study.common import render
from tests.support.markdown_check import check_markdown


@pytest.mark.parametrize("d", [
    {"error": 0.5, "feasible": True, "floor": 0.1, "model_error": 0.3, "predicted_miss": 0.1},
    {"error": 0.2, "feasible": True, "floor": 0.4, "model_error": 0.0, "predicted_miss": 0.0},  # floor above: capped
    {"error": 0.3, "feasible": True, "floor": 0.0, "model_error": 0.0, "predicted_miss": 0.0},
    {"error": 4.2, "feasible": False, "floor": None, "model_error": None, "predicted_miss": None},
])
def test_the_shares_of_a_worst_case_add_up_to_it(d):
    s = worst.shares(d)
    assert sum(s.values()) == pytest.approx(d["error"], rel=1e-12) and min(s.values()) >= 0
    if not d["feasible"]:
        assert s["penalty"] == d["error"]
    else:
        assert s["unreachable"] == min(d["floor"], d["error"])
        if d["model_error"] + d["predicted_miss"] > 0:
            assert s["model"] / s["predicted"] == pytest.approx(d["model_error"] / d["predicted_miss"])


def _diagnosed(errors, feasible=True):
    return [{"episode": i, "error": e, "feasible": feasible, "x0": [2.0, 0.1], "target": [1.0, 1.0],
             "floor": 0.1 if feasible else None, "model_error": 0.3 if feasible else None,
             "predicted_miss": 0.1 if feasible else None, "gap": 0.2, "gap_rank": 0.95 if i == 0 else 0.5}
            for i, e in enumerate(errors)]


def test_a_run_is_summarised_by_its_shares_largest_first():
    rows = _diagnosed([0.5, 0.9])
    for r in rows:
        r["shares"] = worst.shares(r)
    s = worst.summarise(rows)
    # 0.5: floor 0.1, the rest 0.4 split 3:1; 0.9: floor 0.1, 0.8 split 3:1 -> model 0.9, predicted 0.3, floor 0.2
    assert s["metres"] == {"penalty": "0", "unreachable": "0.1", "model": "0.45", "predicted": "0.15"}
    assert s["shares"] == {"penalty": "0%", "unreachable": "14%", "model": "64%", "predicted": "21%"}
    assert s["largest"] == worst.SHARE_NAMES["model"] and s["mean_worst"] == "0.7" and s["far"] == 1
    assert [r.split(" | ")[1] for r in s["rows"]] == ["0.900", "0.500"]   # the largest worst case first
    miss = _diagnosed([4.0], feasible=False)
    miss[0]["shares"] = worst.shares(miss[0])
    assert worst.summarise(miss)["largest_key"] == "penalty" and worst.summarise(miss)["infeasible"] == 1


@pytest.mark.parametrize("shipped", ["10.0", "1.0"])
def test_the_text_is_well_formed(shipped):
    rows = _diagnosed([0.784, 0.3])
    for r in rows:
        r["shares"] = worst.shares(r)
    d = worst.summarise(rows)
    text = render(TEMPLATES / "worst-case.md.j2", cmd="c", now="n", search=8, diag={"before": d, "after": d},
                        before_path="b", after_path="a", shipped=shipped,
                        fix={"tune_seed": 8081, "check_seed": 9191, "tune_path": "t", "check_path": "c",
                             "tune_rows": ["| 1.0 | 1/1 | 1 | 2 | 3 |  |"],
                             "check_rows": ["| 1.0 | 1/1 | 1 | 2 | 3 |  |"],
                             "chosen": "10.0", "verdict": "v", "status": "lower"})
    assert len(check_markdown(text)) == 5 and d["rows"][0] in text
    assert ("ships with this weight, 10.0" in text) == (shipped == "10.0")


def test_the_fix_is_chosen_on_one_seed_and_checked_on_another():
    tune, check = worst.fix_studies("10.0")
    assert tune.seed != check.seed and [dict(c.overrides)[worst.KEY] for c in check.cells] == ["1.0", "10.0"]
    # every cell pins the weight, so neither study moves when the default does: the check's first cell is the
    # rolling default as the report found it (1.0); docs/peers.md later made the chosen weight the default
    assert all(worst.KEY in dict(c.overrides) for c in tune.cells + check.cells)
    assert dict(check.cells[0].overrides)[worst.KEY] == "1.0"
