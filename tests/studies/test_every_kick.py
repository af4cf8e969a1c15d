"""docs/every-kick.md's study: its cells are the shipped regimens and what they were, its per-episode facts
are recounts of the logs, and the report's numbers are its runs'."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kickctl.regimen import load_regimen
from kickctl.studies import every_kick as ek


def test_before_is_the_shipped_default_with_issue_36s_settings_undone():
    for task, (file, _, _) in ek.TASKS.items():
        before, shipped = ek.pair(task)
        a = load_regimen(before.regimen, [f"{k}={v}" for k, v in before.overrides])
        b = load_regimen(shipped.regimen)
        assert a.stages[0].reach == "feasibility" and b.stages[0].reach == "limits"
        assert a.learner.length_prior == "none" and b.learner.length_prior == "lognormal"
        assert a.stages[0].goal_budget == 60
        # nothing else differs
        da, db = a.model_dump(mode="json"), b.model_dump(mode="json")
        for d in (da, db):
            d["stages"][0].pop("reach"), d["stages"][0].pop("goal_budget"), d["learner"].pop("length_prior")
        assert da == db, task
    # the shipped candidate of the tuning table is the shipped file as it is
    assert dict((k, o) for k, _, o in ek.CANDIDATES)["shipped"] == ()


def test_the_tuning_and_held_out_seeds_are_apart():
    studies = ek.studies(ek.TUNING_SEEDS, ek.HELDOUT_SEEDS, 16, None, ())
    seeds = {(part, seed) for _, part, _, seed, _ in studies}
    assert {s for p, s in seeds if p == "tuning"}.isdisjoint({s for p, s in seeds if p == "heldout"})
    assert len({f for f, *_ in studies}) == len(studies)


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory):
    import kickctl

    out = tmp_path_factory.mktemp("ek")
    trained = kickctl.train(ek.regimen("stand-kick.yaml"), backend="analytic", seed=3, episodes=2, out=out,
                            name="r", sets=["budget=40"], figures=False)
    kickctl.evaluate(trained.run)
    return trained.run


def test_episode_facts_are_recounts_of_the_log(stand_run):
    facts = ek.episode_facts(stand_run)
    assert len(facts) == 2
    for i, f in enumerate(facts):
        lines = [json.loads(l) for l in stand_run.trials_path(i).read_text().splitlines()]
        trials = [d for d in lines if "event" not in d]
        assert f["trials"] == len(trials)
        s = f["spending"]
        assert s["demos"] + s["fresh"] + s["reached_more"] + s["given_up"] == len(trials)
        assert s["demos"] == sum(d["kind"] == "demo" for d in trials)
        assert f["refused_sent"] == sum(d.get("reason") in ("limits", "refused") for d in trials)
        ev = json.loads((stand_run.episode_dir(i) / "evaluation.json").read_text())
        assert f["mean_error"] == ev["mean_error"] and f["worst_error"] == ev["worst_error"]


def test_the_rows_and_the_saved_line_are_the_facts_numbers():
    eps = [{"trials": t, "mean_error": e, "worst_error": 2 * e, "unreachable": {},
            "spending": {"trials": t, "demos": 5, "fresh": 10, "first_ok": 8, "reached_more": t - 15, "given_up": 0},
            "refused_sent": 0, "refused_evaluated": 0} for t, e in [(20, 0.1), (40, 0.2), (300, 0.3)]]
    row = ek.row("x", eps, 1.0).split(" | ")
    assert row[1] == "3" and row[2].startswith("120 ± ") and row[2].endswith("(40)")
    assert row[3] == f"{np.percentile([20, 40, 300], 90):.0f}" and row[4] == "300" and row[5] == "1"
    fewer = [{**e, "trials": e["trials"] - 10, "spending": {**e["spending"], "trials": e["trials"] - 10,
                                                           "reached_more": e["trials"] - 25}} for e in eps]
    line = ek.saved_line(eps, fewer)
    assert "(+10.0 saved)" in line and "further trials at goals reached +10.0" in line
