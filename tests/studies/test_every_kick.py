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


def _differences(a, b, path=()):
    """The paths at which two JSON-like values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [p for k in a.keys() | b.keys() for p in _differences(a.get(k), b.get(k), path + (k,))]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b) and path[-1:] != ("demonstrations",):
        return [p for i, (x, y) in enumerate(zip(a, b)) for p in _differences(x, y, path + (str(i),))]
    return [] if a == b else [path]


@pytest.mark.parametrize("task", sorted(ek.KNOBS))
def test_every_knob_is_the_shipped_default_with_only_its_own_settings_changed(task):
    shipped = load_regimen(ek.regimen(ek.TASKS[task][0])).model_dump(mode="json")
    cells = ek.knob_cells(task)
    assert [c.name for c in cells] == [k for k, _, _ in ek.KNOBS[task]]
    assert len({c.name for c in cells}) == len(cells)
    for cell in cells:
        mine = load_regimen(cell.regimen, [f"{k}={v}" for k, v in cell.overrides]).model_dump(mode="json")
        changed = {".".join(p) for p in _differences(mine, shipped)}
        keys = [k for k, _ in cell.overrides]
        # each setting named changes the regimen (no candidate that is the shipped file again), and nothing else
        # changes: a path that differs lies under one of the keys
        for key in keys:
            assert any(p == key or p.startswith(key + ".") for p in changed), (cell.name, key, changed)
        for p in changed:
            assert any(p == key or p.startswith(key + ".") for key in keys), (cell.name, p)
    # the held-out checks are candidates of the tuning part, and run on seeds that chose nothing
    assert set(ek.KNOB_CHECKS[task]) <= {c.name for c in cells}
    studies = ek.studies(ek.TUNING_SEEDS, ek.HELDOUT_SEEDS, 16, None, ())
    assert {s for _, part, t, s, _ in studies if part == "knobs-heldout" and t == task} == set(ek.HELDOUT_SEEDS)
    assert {s for _, part, t, s, _ in studies if part == "knobs" and t == task} == set(ek.TUNING_SEEDS)
    # the BoTorch comparison's seed chose nothing either
    assert ek.BOTORCH["seed"] not in ek.TUNING_SEEDS + ek.HELDOUT_SEEDS


def test_reaching_and_dominating_are_the_pooled_means_against_the_targets():
    eps = [{"trials": t, "mean_error": e, "worst_error": w} for t, e, w in [(50, 0.04, 0.2), (70, 0.06, 0.3)]]
    # means: 60 trials, 0.05 m, 0.25 m: on the rolling targets exactly
    assert ek.reaching(eps, "rolling")
    assert not ek.reaching([{**eps[0], "trials": 71}, eps[1]], "rolling")
    assert not ek.reaching([{**eps[0], "worst_error": 0.21}, eps[1]], "rolling")
    assert not ek.reaching(eps, "stand")  # 60 trials, over 12; the stand has no worst-case target
    assert ek.reaching([{"trials": 12, "mean_error": 0.016, "worst_error": 9.0}], "stand")
    ref = [{"trials": 61, "mean_error": 0.05, "worst_error": 0.25}]
    assert ek.dominates(eps, ref) and not ek.dominates(eps, [{**ref[0], "trials": 60}])
    assert not ek.dominates(eps, [{**ref[0], "mean_error": 0.049}]) and not ek.dominates(ref, ref)
    assert ek.names(["a", "b"]) == "`a`, `b`" and ek.names([]) == "none"
