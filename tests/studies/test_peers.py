"""kickctl.studies.peers: the default regimens are the report's cells, and the report picks and judges by
what its curves say (checked against curves built by hand, with known medians).

The full report (PyBullet, an hour) is run by hand; these check the parts that decide its conclusions.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from kickctl.regimen import load_regimen
from kickctl.studies import peers
from kickctl.study import FingerprintMismatch
from kickctl.study.common import regimen
from tests.support.markdown_check import check_markdown


def test_each_default_regimen_is_its_task_regimen_with_the_report_cells_learner():
    """The default regimen of a task is the report's regimen with only the learner the tuning chose
    for that kind (so its trials are the report's cell's, seed for seed): checked field by field
    against the YAML of the two files, not through the report's own comparison."""
    for task in peers.TASKS:
        default = load_regimen(regimen(task.default))
        base = load_regimen(regimen(task.regimen))
        if task.default == task.regimen:
            continue
        method = peers.tuned(task, next(m for m in peers.METHODS if m.key == task.default_method))
        options = method.learner
        assert default.learner.kind == options["kind"]
        assert {k: v for k, v in default.learner.model_dump().items() if k in options} == options
        a, b = default.model_dump(mode="json"), base.model_dump(mode="json")
        assert sorted(k for k in a if a[k] != b[k]) == ["description", "learner"] + (["stages"] if method.stage else []), \
            task.key
        # the file says so itself: it extends the task regimen and sets the learner (and the cell's stage fields)
        tree = yaml.safe_load(Path(regimen(task.default)).read_text())
        assert tree["extends"] == Path(task.regimen).name
        assert set(tree) == {"extends", "description", "learner"} | ({"stages"} if method.stage else set())
        assert tree["learner"] == options
        assert tree.get("stages", {}) == ({0: {k: yaml.safe_load(v) for k, v in method.stage}} if method.stage else {})
        assert peers.same_regimen(default, peers.cell_regimen(task, method)) == []


def _cell(curves: list[list[tuple[int, float]]]) -> dict:
    return {"curves": [{"points": [{"trials": t, "mean_error": e} for t, e in c]} for c in curves]}


def _info(task, cells):
    names = list(cells)
    return {"names": names, "labels": {n: n.split("-", 1)[1] for n in names},
            "levels": {n: peers.to_levels(cells[n], task.levels) for n in names},
            "tops": {n: max(p["trials"] for c in cells[n]["curves"] for p in c["points"]) + 1 for n in names}}


def test_the_pick_is_the_lowest_mean_log_median_and_the_targets_follow_the_curves():
    task = next(t for t in peers.TASKS if t.key == "rolling-1")
    at = peers.PICK_AT
    rng = np.random.default_rng(3)
    # three episodes per method; "b" is 2x better than "a" everywhere, "c" 4x worse than "a", and "d"
    # a little worse than "b" (it reaches 0.15 m about as soon: a trials target b does not meet)
    base = {t: 1.0 / math.sqrt(t) for t in at}
    scale = {"a": 1.0, "b": 0.5, "c": 4.0, "d": 0.7}
    jitter = rng.uniform(0.9, 1.1, size=(3, len(at)))
    cells = {f"rolling-1-{k}": _cell([[(t, base[t] * s * jitter[i, j]) for j, t in enumerate(at)] for i in range(3)])
             for k, s in scale.items()}
    # brute force: the mean of log10 of the per-checkpoint medians
    for n, cell in cells.items():
        meds = [np.median([c["points"][j]["mean_error"] for c in cell["curves"]]) for j in range(len(at))]
        assert peers.pick_score(cell) == pytest.approx(np.mean(np.log10(meds)), rel=1e-12)
    scores = {n: peers.pick_score(c) for n, c in cells.items()}
    assert scores["rolling-1-b"] < scores["rolling-1-a"] < scores["rolling-1-c"]
    assert scores["rolling-1-a"] - scores["rolling-1-b"] == pytest.approx(math.log10(2), abs=0.05)

    info = _info(task, cells)
    rows = peers.targets_lines(task, cells, info, "rolling-1-b")
    # b is never worse than a or c at any checkpoint: the "every checkpoint" row is met
    assert rows[-1].endswith("| met |")
    # judged for a, it is worse than b at every checkpoint, and the row names each of them
    rows_a = peers.targets_lines(task, cells, info, "rolling-1-a")
    assert "**not met**" in rows_a[-1] and all(f"b at {t} " in rows_a[-1] for t in at)
    # trials to 0.15 m, by brute force: each episode's first checkpoint at or below it, the
    # median over episodes (never reached: past the last checkpoint), and the ratio the row states
    def med_trials(cell):
        firsts = [next((p["trials"] for p in c["points"] if p["mean_error"] <= 0.15), max(at) + 1)
                  for c in cell["curves"]]
        return float(np.median(firsts))
    for row, peer in zip(rows, [n for n in cells if n != "rolling-1-b"]):
        ratio = med_trials(cells[peer]) / med_trials(cells["rolling-1-b"])
        assert f"| {ratio:.2g}x" in row, row
        assert row.endswith("| met |") == (ratio >= (20 if peer.endswith("creps") else 2))
    # the "why" lines: one per trials target not met, with both medians as brute force finds them
    why = peers.why_lines(task, cells, info, "rolling-1-b")
    unmet = [p for p in cells if p != "rolling-1-b"
             and med_trials(cells[p]) / med_trials(cells["rolling-1-b"]) < (20 if p.endswith("creps") else 2)]
    assert len(why) == len(unmet) >= 1
    for line, peer in zip(why, unmet):
        assert f"at a median of {med_trials(cells['rolling-1-b']):.0f} trials" in line
        assert f"{peer.split('-', 2)[2]} at {med_trials(cells[peer]):.0f};" in line


def test_the_peer_targets_compare_with_the_better_peer_and_name_every_worse_checkpoint():
    """Issue 21's rows: the trials ratio is taken against the better (fewer trials to 0.15 m) of BoTorch
    and GPREPS, by brute force; a checkpoint at which the default's median is worse is named; the stand
    task is judged at 15 and 25 trials only."""
    task = next(t for t in peers.TASKS if t.key == "rolling-1")
    at = peers.PICK_AT
    # ours halves the error of "botorch" everywhere; "gpreps" is ours shifted: it reaches each error at 2x the trials
    curve = {t: 0.6 / math.sqrt(t) for t in at}
    cells = {"rolling-1-gp-forward": _cell([[(t, curve[t] * f) for t in at] for f in (0.9, 1.0, 1.1)]),
             "rolling-1-botorch": _cell([[(t, 2 * curve[t] * f) for t in at] for f in (0.9, 1.0, 1.1)]),
             "rolling-1-gpreps": _cell([[(t, 0.6 / math.sqrt(t / 2) * f) for t in at] for f in (0.9, 1.0, 1.1)])}
    info = _info(task, cells)
    rows = peers.peer_targets_lines(task, cells, info, "rolling-1-gp-forward")
    firsts = {n: float(np.median([next((p["trials"] for p in c["points"] if p["mean_error"] <= 0.15), max(at) + 1)
                                  for c in cell["curves"]])) for n, cell in cells.items()}
    best = min(firsts["rolling-1-botorch"], firsts["rolling-1-gpreps"])
    ratio = best / firsts["rolling-1-gp-forward"]
    assert f"| {ratio:.2g}x (median {firsts['rolling-1-gp-forward']:.0f} vs" in rows[0]
    assert rows[0].endswith("| met |") == (ratio >= 1.5)
    assert len(rows) == 3 and all(r.endswith("| met |") for r in rows[1:])
    # judged for botorch's curves, ours is worse than gpreps at every checkpoint, and each is named
    rows_b = peers.peer_targets_lines(task, {**cells, "rolling-1-gp-forward": cells["rolling-1-botorch"]}, info,
                                      "rolling-1-gp-forward")
    assert "**not met**" in rows_b[2] and all(f" {t} (" in rows_b[2] for t in at)
    # the stand task: no trials row, and only t = 15 and 25 count (ours worse at 50 only: met)
    stand = next(t for t in peers.TASKS if t.key == "stand")
    good = _cell([[(15, 0.01), (25, 0.01), (50, 0.05)]])
    peer = _cell([[(15, 0.02), (25, 0.02), (50, 0.01)]])
    sc = {"stand-gp-forward": good, "stand-botorch": peer}
    rows_s = peers.peer_targets_lines(stand, sc, _info(stand, sc), "stand-gp-forward")
    assert len(rows_s) == 1 and rows_s[0].endswith("| met |") and "t = 15 and 25" in rows_s[0]
    sc["stand-botorch"] = _cell([[(15, 0.02), (25, 0.005), (50, 0.01)]])
    rows_s = peers.peer_targets_lines(stand, sc, _info(stand, sc), "stand-gp-forward")
    assert "worse at 25 (1 vs 0.5 cm" in rows_s[0] and rows_s[0].endswith("**not met** |")


# -- the report end to end on a tiny spec (kickctl.study underneath) ------------------------------

@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The report's run on the stand task, analytic backend, quick sizes; the compute-per-trial
    timing (a minute of GP fits, and a measurement, not the report's structure) replaced by fixed numbers.
    Run twice: the second reuses every study and the kept timing, and writes the same report."""
    out = tmp_path_factory.mktemp("peers")
    fake = {m.key: {25: 1.0 + i, 50: 2.0 + i} for i, m in enumerate(peers.METHODS)}
    measured = []

    def timing(*a, **k):
        measured.append(a)
        return {k: dict(v) for k, v in fake.items()}

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(peers, "compute_per_trial", timing)
        options = dict(quick=True, tasks=["stand"], methods=["lwr", "gp-inverse", "gp-forward", "creps", "gpreps"],
                       episodes=1, creps_episodes=1, budget=30, creps_budget=200)
        assert peers.run(out, jobs=1, doc=out / "peers.md", **options) == out / "peers.md"
        lines = sum(len(p.read_text().splitlines()) for p in out.glob("*/*/episodes/*/trials.jsonl"))
        text = (out / "peers.md").read_text()
        peers.run(out, jobs=1, doc=out / "peers.md", **options)   # again: every study reused, no trial run
        assert sum(len(p.read_text().splitlines()) for p in out.glob("*/*/episodes/*/trials.jsonl")) == lines
        assert (out / "peers.md").read_text() == text   # and the same report
        assert len(measured) == 1   # its timing kept in OUT/compute-per-trial.json, not measured again
    return out, text


def test_the_tiny_report_has_its_sections_and_well_formed_tables(tiny):
    out, text = tiny
    heads = [x for x in text.splitlines() if x.startswith("#")]
    assert heads == ["# Peers on the same scene: evaluation error against trials",
                     "## stand task, tracker noise (`regimens/stand-kick-noisy-improved.yaml`)",
                     "## Where a peer wins", "## The default learner per task", "## Targets",
                     "### Against BoTorch and GPREPS (issue 21)",
                     "## The default regimens on a held-out seed", "## Compute per trial as the memory grows",
                     "## How the peers were tuned"]
    assert text.endswith("has the table.\n")
    assert len(check_markdown(text)) >= 6
    assert "| GP inverse | 1 |" in text and "| gp-inverse | 2 ms (2x) | 3 ms (1.5x) |" in text
    assert "`kickctl study run peers-tuning`" in text
    assert text.splitlines()[2].startswith("Generated by `kickctl study run peers --jobs 1 --out ")


def test_an_edited_cell_refuses_the_reused_sweep(tiny):
    out, _ = tiny
    sweep = out / "defaults"
    rec = json.loads((sweep / "sweep.json").read_text())
    rec["fingerprint"]["cells"][0]["regimen"]["budget"] = "1"
    rec["fingerprint"]["hash"] = "edited"
    (sweep / "sweep.json").write_text(json.dumps(rec))
    cells, _ = peers.heldout_cells([t for t in peers.TASKS if t.key == "stand"], True)
    with pytest.raises(FingerprintMismatch, match=r"cell 00-stand-kick-noisy-gp: budget: 1 -> "):
        peers.run_cells(cells, episodes=1, seed=peers.HELDOUT_SEED, jobs=1, out=out, name="defaults", at=None,
                        backend="analytic", log=print)


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(5)
