"""kickctl.studies.informative on kickctl.study: its two studies, its pick, the regimen it names, and its text
(templates/informative.md.j2), checked against the rows the numbers come from.

The studies themselves (PyBullet, 80 episodes) are run by hand."""

from __future__ import annotations

import numpy as np

from kickctl.regimen import load_regimen
from kickctl.studies import TEMPLATES, informative
from kickctl.study import ResultTable
from kickctl.study.common import render
from tests.support.markdown_check import check_markdown


def _table(spec, worst_means, rng, n=5):
    rows = []
    for c, w in zip(spec.sweep_cells(), worst_means):
        for e in range(n):
            rows.append({"cell": c.name, "episode": e, "regimen": c.regimen, "converged": True, "evaluated": True,
                         "trials_total": int(rng.integers(40, 120)), "mean_error": float(rng.uniform(0.04, 0.09)),
                         "worst_error": w + float(rng.uniform(-0.01, 0.01)), "success_rate": 1.0, "curve": {}})
    return ResultTable(rows)


def test_the_pick_is_the_least_mean_worst_case_and_the_check_is_the_default_against_it():
    tune = informative.tune_study(10)
    assert len(tune.cells) == 4 and tune.seed != informative.HELD_SEED
    _, tables = informative.rows(tune, _table(tune, [0.4, 0.35, 0.5, 0.2], np.random.default_rng(1)))
    chosen = informative.pick(tune, tables)
    assert chosen == ("informative", 32)
    held = informative.held_study(chosen)
    assert [dict(c.overrides) for c in held.cells] == [
        {"stages.0.goal_sampling": "spread", "stages.0.goal_candidates": "8"},
        {"stages.0.goal_sampling": "informative", "stages.0.goal_candidates": "32"}]
    # the default's own rule is the first cell: its --set changes nothing
    default = load_regimen(informative.REGIMEN)
    assert default.stages[0].goal_sampling == "spread" and default.stages[0].goal_candidates == 8


def test_the_named_regimen_is_the_chosen_cell():
    a = load_regimen("regimens/one-stage-gp-informative.yaml").model_dump()
    b = load_regimen("regimens/one-stage-gp.yaml", ["stages.0.goal_sampling=informative",
                                                   "stages.0.goal_candidates=32"]).model_dump()
    a.pop("description"), b.pop("description")
    assert a == b


def test_the_text_is_well_formed_and_the_verdict_is_the_rows():
    rng = np.random.default_rng(2)
    tune = informative.tune_study(10)
    tune_rows, tune_tables = informative.rows(tune, _table(tune, [0.4, 0.35, 0.5, 0.2], rng))
    held = informative.held_study(("informative", 32))
    held_rows, held_tables = informative.rows(held, _table(held, [0.4, 0.2], rng))
    v = informative.verdict(held_tables)
    w = [np.mean(t.values("worst_error")) for t in held_tables]
    assert f"{w[1]:.3g} m against the default's {w[0]:.3g} m ({w[1] / w[0]:.2f} times" in v
    text = render(TEMPLATES / "informative.md.j2", cmd="c", now="n", chosen="informative, 32 candidates",
                              tune={"seed": 8081, "episodes": 10, "path": "p", "rows": tune_rows},
                              held={"seed": 9091, "episodes": 20, "path": "q", "rows": held_rows}, verdict=v)
    assert len(check_markdown(text)) == 2 and v in text


def test_when_the_default_wins_the_choice_the_check_is_the_variant_against_it():
    rng = np.random.default_rng(3)
    tune = informative.tune_study(10)
    _, tables = informative.rows(tune, _table(tune, [0.2, 0.35, 0.5, 0.3], rng))
    chosen = informative.pick(tune, tables)
    assert chosen == ("spread", 8)
    held = informative.held_study(chosen)   # never the default against itself
    assert [dict(c.overrides)["stages.0.goal_sampling"] for c in held.cells] == ["spread", "informative"]
    for worst, said in (([0.4, 0.2], "mean worst case is lower, but"), ([0.2, 0.4], "does not lower it either")):
        _, held_tables = informative.rows(held, _table(held, worst, rng, n=20))
        v = informative.verdict_of(held_tables, chosen)
        assert v.startswith("The choosing seed picked the rolling default's own rule") and "variant's mean" in v
        if worst[1] < worst[0]:   # lower; p decides whether it is "better"
            p = informative.rank_test(held_tables[0].values("worst_error"), held_tables[1].values("worst_error"))["p"]
            said = "The variant lowers the worst case" if p < 0.05 else said
        assert said in v
    # a pick other than the default: the plain verdict
    assert informative.verdict_of(held_tables, ("informative", 8)) == informative.verdict(held_tables)
