"""kickctl.study: a study's sweep is reused only when the fingerprint of its resolved cells matches
(else refused, naming cell, field, old -> new), a stopped one resumed; the results table answers as the
trial logs and evaluation files do; one Markdown formatter."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from kickctl.stats import iqm, iqm_interval
from kickctl.study import Cell, FingerprintMismatch, ResultTable, Study, fmt_iqm, fmt_mean, fmt_median_iqr, fmt_p, \
    markdown_table, run_study
from tests.support.clirun import cli
from tests.support.paths import ROOT

ROLLING = ROOT / "tests" / "data" / "rolling-analytic.yaml"  # the paper's four stages, analytic backend
TINY = (("budget", "40"), ("evaluation.conditions", "4"))


def _regimen(tmp: Path, tolerance: float = 0.4) -> Path:
    """A regimen file of its own (extending the test regimen), so that a test may edit it."""
    path = tmp / "tiny.yaml"
    path.write_text(f"extends: {ROLLING}\nevaluation:\n  tolerance: {tolerance}\n")
    return path


def _study(reg: Path, **kw) -> Study:
    cells = (Cell(reg, TINY, name="a"), Cell(reg, TINY + (("stages.3.tolerance", "0.6"),), name="b"))
    return Study(cells, **{"seed": 5, "episodes": 2, **kw})


def _trial_lines(sweep: Path) -> int:
    return sum(len(p.read_text().splitlines()) for p in sweep.glob("*/episodes/*/trials.jsonl"))


def _recorded_as(path: Path, tmp_path: Path, edit) -> tuple[Path, dict]:
    """A copy of the sweep folder ``path`` (as ``tmp_path / "s"``) whose recorded fingerprint is what another
    kickctl recorded: its body changed in place by ``edit(body)``, hashed again; the copy and its record."""
    import hashlib

    copy = tmp_path / "s"
    shutil.copytree(path, copy)
    rec = json.loads((copy / "sweep.json").read_text())
    body = {k: v for k, v in rec["fingerprint"].items() if k != "hash"}
    edit(body)
    rec["fingerprint"] = {"hash": hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode())
                          .hexdigest(), **body}
    (copy / "sweep.json").write_text(json.dumps(rec))
    return copy, rec


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """One finished study of two cells (2 episodes each), with curves at 10 and 20 trials."""
    tmp = tmp_path_factory.mktemp("study")
    reg = _regimen(tmp)
    study = _study(reg, checkpoints=(10, 20))
    res = run_study(study, tmp / "out", "s")
    assert res.how == "ran" and res.status == "completed" and res.curves == 4
    return tmp, reg, study, res.path


def test_identical_cells_have_equal_fingerprints_and_any_change_another(tmp_path):
    reg = _regimen(tmp_path)
    a, b = _study(reg).fingerprint(), _study(reg).fingerprint()
    assert a == b and len(a["hash"]) == 64
    assert a["trial_record_version"] >= 1 and a["seed"] == 5 and a["episodes"] == 2
    assert _study(reg, episodes=3).fingerprint()["hash"] != a["hash"]
    assert _study(reg, seed=6).fingerprint()["hash"] != a["hash"]
    # the same resolved regimen reached another way (the value set, not inherited) is the same cell
    same = Study((Cell(reg, TINY + (("evaluation.tolerance", "0.4"),), name="a"),
                  Cell(reg, TINY + (("stages.3.tolerance", "0.6"),), name="b")), seed=5, episodes=2)
    assert same.fingerprint()["hash"] == a["hash"]


def test_a_finished_study_is_reused_without_a_trial_and_recorded_in_sweep_json(done):
    tmp, reg, study, path = done
    record = json.loads((path / "sweep.json").read_text())
    assert record["fingerprint"]["hash"] == study.fingerprint()["hash"]
    assert [c["name"] for c in record["fingerprint"]["cells"]] == ["a", "b"]
    before = _trial_lines(path)
    stamp = {p: p.stat().st_mtime_ns for p in path.glob("*/episodes/*/*.json*")}
    res = run_study(study, tmp / "out", "s")
    assert res.how == "reused" and res.curves == 0
    assert _trial_lines(path) == before > 0
    assert {p: p.stat().st_mtime_ns for p in path.glob("*/episodes/*/*.json*")} == stamp



def test_a_sweep_made_before_the_fingerprint_is_judged_by_what_its_runs_logged(done, tmp_path):
    tmp, reg, study, path = done
    copy = tmp_path / "s"
    shutil.copytree(path, copy)
    rec = json.loads((copy / "sweep.json").read_text())
    del rec["fingerprint"]
    (copy / "sweep.json").write_text(json.dumps(rec))
    before = _trial_lines(copy)
    assert run_study(study, tmp_path, "s").how == "reused" and _trial_lines(copy) == before
    with pytest.raises(FingerprintMismatch, match="cell b: stages.3.tolerance: 0.6 -> 0.7"):
        run_study(Study((study.cells[0], Cell(reg, TINY + (("stages.3.tolerance", "0.7"),), name="b")),
                        seed=5, episodes=2), tmp_path, "s")


@pytest.mark.parametrize("version", [1, 99])
def test_a_sweep_logged_in_an_older_readable_record_format_is_the_same_sweep(done, tmp_path, version):
    from kickctl.runs import Run

    tmp, reg, study, path = done
    copy, _ = _recorded_as(path, tmp_path, lambda body: body.update(trial_record_version=version))
    for run_json in copy.glob("*/run.json"):
        Run(run_json.parent).update_info(trial_record_version=version)
    before = _trial_lines(copy)
    if version == 1:  # read, and resumed in today's format: the same sweep
        assert run_study(study, tmp_path, "s").how == "reused" and _trial_lines(copy) == before
    else:  # a format this kickctl does not read is another sweep
        with pytest.raises(FingerprintMismatch, match=r"trial_record_version: 99 -> 2"):
            run_study(study, tmp_path, "s")


def test_an_edited_regimen_is_refused_naming_the_cell_field_and_values(done, tmp_path):
    tmp, reg, study, path = done
    copy = tmp_path / "s"
    shutil.copytree(path, copy)
    reg.write_text(reg.read_text().replace("tolerance: 0.4", "tolerance: 0.5"))
    try:
        with pytest.raises(FingerprintMismatch) as e:
            run_study(study, tmp_path, "s")
        msg = str(e.value)
        assert "cell a: evaluation.tolerance: 0.4 -> 0.5" in msg and "cell b: evaluation.tolerance" in msg
        # kickctl sweep --resume refuses it too (the sweep marked stopped, so that it would resume)
        rec = json.loads((copy / "sweep.json").read_text())
        rec["status"] = "interrupted"
        (copy / "sweep.json").write_text(json.dumps(rec))
        before = _trial_lines(copy)
        res = cli("sweep", "--resume", copy)
        assert res.exit_code == 2 and "evaluation.tolerance: 0.4 -> 0.5" in res.stderr, res.stderr
        assert _trial_lines(copy) == before
    finally:
        reg.write_text(reg.read_text().replace("tolerance: 0.5", "tolerance: 0.4"))
    with pytest.raises(FingerprintMismatch, match=r"episodes: 2 -> 3"):
        run_study(_study(reg, episodes=3), tmp_path, "s")


def test_a_stopped_study_resumes_to_the_logs_of_an_uninterrupted_one(done, tmp_path):
    tmp, reg, study, path = done
    copy = tmp_path / "s"
    shutil.copytree(path, copy)
    logs = {p.relative_to(copy): p.read_bytes() for p in copy.glob("*/episodes/*/trials.jsonl")}
    # stop it mid-way: cell b's second episode loses its end and its summaries
    ep = copy / "b" / "episodes" / "001"
    lines = (ep / "trials.jsonl").read_text().splitlines(keepends=True)
    (ep / "trials.jsonl").write_text("".join(lines[:len(lines) // 2]))
    for name in ("summary.json", "evaluation.json", "curve.json"):
        (ep / name).unlink(missing_ok=True)
    for f in ("run.json", "summary.json"):
        if f == "run.json":
            info = json.loads((copy / "b" / f).read_text())
            info["status"] = "interrupted"
            (copy / "b" / f).write_text(json.dumps(info))
        else:
            (copy / "b" / f).unlink(missing_ok=True)
    rec = json.loads((copy / "sweep.json").read_text())
    rec["status"] = "interrupted"
    rec["cells"][1].update(status="interrupted", evaluated=False)
    (copy / "sweep.json").write_text(json.dumps(rec))
    res = run_study(study, tmp_path, "s")
    assert res.how == "resumed" and res.status == "completed"
    assert {p.relative_to(copy): p.read_bytes() for p in copy.glob("*/episodes/*/trials.jsonl")} == logs
    assert (ep / "evaluation.json").is_file() and (ep / "curve.json").is_file()


def test_the_results_table_answers_as_the_trial_logs_and_evaluation_files(done):
    tmp, reg, study, path = done
    table = ResultTable.from_sweep(path)
    assert table.cells == ["a", "b"] and len(table) == 4
    # brute force: every row against the raw files
    for row in table:
        ep = Path(row["run"]) / "episodes" / f"{row['episode']:03d}"
        trials = [json.loads(x) for x in (ep / "trials.jsonl").read_text().splitlines()]
        ev = json.loads((ep / "evaluation.json").read_text())
        curve = json.loads((ep / "curve.json").read_text())
        assert row["trials_total"] == len(trials)
        assert row["demonstrations"] == sum(t["kind"] == "demo" for t in trials)
        assert row["mean_error"] == ev["mean_error"] and row["worst_error"] == ev["worst_error"]
        assert row["curve"] == {p["trials"]: {k: v for k, v in p.items() if k != "trials"}
                                for p in curve["points"]}
    assert table.filter(config__stages__3__tolerance=0.6).cells == ["b"]
    assert table.filter(lambda r: r["episode"] == 1).column("cell") == ["a", "b"]
    groups = table.by_cell()
    assert list(groups) == ["a", "b"] and all(len(g) == 2 for g in groups.values())
    b_runs = [Path(path / "b" / "episodes" / f"{i:03d}" / "evaluation.json") for i in range(2)]
    want = [json.loads(p.read_text())["mean_error"] for p in b_runs]
    d = groups["b"].describe("mean_error")
    assert d["n"] == 2 and d["mean"] == pytest.approx(sum(want) / 2)
    assert groups["a"].at(10) == [json.loads((path / "a" / "episodes" / f"{i:03d}" / "curve.json").read_text())
                                  ["points"][0]["mean_error"] for i in range(2)]
    assert [p["trials"] for p in table.curve()] == [10, 20]
    assert all(isinstance(r, dict) for r in table.rows())


def test_markdown_formatters_and_compare_runs_format_markdown(done):
    d = {"n": 20, "mean": 0.23149, "se": 0.01834, "median": 0.2211, "q25": 10.4, "q75": 31.6}
    assert fmt_mean(d) == "0.231 ± 0.0183"
    assert fmt_mean(d, n=True) == "0.231 ± 0.0183 (n=20)"
    assert fmt_mean(d, se_digits=2, median=True) == "0.231 ± 0.018 (0.221)"
    assert fmt_mean(d, 1, fixed=True) == "0.2 ± 0.0"
    assert fmt_mean({"n": 1, "mean": 2.0, "se": None}) == "2"
    assert fmt_mean({"n": 0, "mean": None, "se": None}) == fmt_mean(None) == "-"
    assert fmt_median_iqr(d) == "0 [10, 32]"
    assert fmt_p({"p": 0.012345}) == "0.012" and fmt_p({"p": None}) == "-"
    v = [1, 2, 3, 4, 100, 200, 300, 400]
    assert fmt_iqm(v, interval=False) == f"{iqm(v):.3g}"
    ci = iqm_interval([v])
    assert fmt_iqm(v, 2) == f"{ci['iqm']:.2g} [{ci['ci'][0]:.2g}, {ci['ci'][1]:.2g}]"
    assert markdown_table(["a", "b"], [[1, "x|y"]], ["l", "r"]) == ["| a | b |", "|:---|---:|", "| 1 | x\\|y |"]
    with pytest.raises(ValueError):
        markdown_table(["a"], [[1, 2]])
    tmp, reg, study, path = done
    res = cli("compare-runs", path, "--format", "markdown")
    assert res.exit_code == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("| cell | converged | trials: mean ± s.e. (n) |")
    assert lines[1].startswith("|:---|---:|")
    table = ResultTable.from_sweep(path)
    a = table.cell("a").describe("trials_total")
    assert lines[2].startswith("| `a` | ") and f"| {fmt_mean(a, 4, n=True)} |" in lines[2]
    assert any(x.startswith("| `a` | `b` |") for x in lines)  # the rank test between the two cells


def test_the_common_curves_figure_draws_every_cell_with_its_band(done, tmp_path):
    from PIL import Image

    tmp, reg, study, path = done
    from kickctl.study.figures import curves

    table = ResultTable.from_sweep(path)
    out = curves(table, tmp_path / "c.png", title="tiny")
    img = Image.open(out)
    assert img.format == "PNG" and img.size[0] > 300
    import numpy as np

    colours = np.unique(np.asarray(img.convert("RGB")).reshape(-1, 3), axis=0)
    assert len(colours) > 20     # lines, bands, text: not a blank canvas
    with pytest.raises(KeyError, match="no cell 'zz'"):
        curves(table, tmp_path / "d.png", cells=["zz"])


def test_a_field_the_schema_gained_later_unset_is_the_same_sweep_and_set_another(done, tmp_path):
    """A sweep recorded before a field existed (its cells lack the key) is reused while the field is
    unset (null), and refused, naming the field, once a cell sets it."""
    tmp, reg, study, path = done
    nulls = [k for k, v in study.fingerprint()["cells"][0]["regimen"].items() if v == "null"]
    assert nulls, "the test regimen has no unset field to drop"

    def drop(body):  # what a kickctl without that field recorded
        for cell in body["cells"]:
            del cell["regimen"][nulls[0]]

    copy, rec = _recorded_as(path, tmp_path, drop)
    before = _trial_lines(copy)
    assert run_study(study, tmp_path, "s").how == "reused" and _trial_lines(copy) == before
    # the same field dropped from the record but set by a cell today is a difference
    from kickctl.sweeps import fingerprint_diff
    wanted = study.fingerprint()
    flat = dict(wanted["cells"][1]["regimen"])
    flat[nulls[0]] = "1"
    changed = {**wanted, "hash": "x", "cells": [wanted["cells"][0], {"name": "b", "regimen": flat}]}
    assert fingerprint_diff(rec["fingerprint"], changed) == [f"cell b: {nulls[0]}: (absent) -> 1"]


def test_a_sweep_recorded_before_the_reach_field_is_the_same_where_reach_decides_nothing(done, tmp_path):
    """Issue 36 gave goal-loop stages ``reach`` (default ``limits``). It is asked only of a forward model
    that predicts outcomes, so an LWR sweep recorded without it is still the same sweep, while a
    gp-forward cell recorded without it (the ``feasibility`` rule, then) is another."""
    from kickctl.sweeps import fingerprint_diff

    tmp, reg, study, path = done
    wanted = study.fingerprint()
    reach = [k for k in wanted["cells"][0]["regimen"] if k.endswith(".reach")]
    assert len(reach) == 4 and wanted["cells"][0]["regimen"]["learner.kind"] == "lwr"

    def drop(body):  # what a kickctl before the field recorded
        for cell in body["cells"]:
            for k in reach:
                del cell["regimen"][k]

    copy, _ = _recorded_as(path, tmp_path, drop)
    before = _trial_lines(copy)
    assert run_study(study, tmp_path, "s").how == "reused" and _trial_lines(copy) == before

    cell = dict(wanted["cells"][0]["regimen"])

    def diff(old: dict, new: dict) -> list[str]:
        return fingerprint_diff({**wanted, "hash": "old", "cells": [{"name": "a", "regimen": old}]},
                                {**wanted, "hash": "new", "cells": [{"name": "a", "regimen": new}]})

    without = {k: v for k, v in cell.items() if k != "stages.0.reach"}
    assert diff(without, cell) == []  # LWR: reach decides nothing
    gp = {**cell, "learner.kind": "gp-forward"}
    assert diff({k: v for k, v in gp.items() if k != "stages.0.reach"}, gp) == \
        ["cell a: stages.0.reach: (absent) -> limits"]
    assert diff({**gp, "stages.0.reach": "feasibility"}, gp) == ["cell a: stages.0.reach: feasibility -> limits"]
    # a stage's own learner overrides the regimen's, and a policy search asks no reach rule
    staged = {**cell, "stages.0.learner.kind": "gp-forward"}
    assert diff({**staged, "stages.0.reach": "feasibility"}, staged) == \
        ["cell a: stages.0.reach: feasibility -> limits"]
    assert diff({**gp, "stages.0.strategy": "creps", "stages.0.reach": "feasibility"},
                {**gp, "stages.0.strategy": "creps"}) == []
    # a deep-RL peer runs its own loop: a stage's goal-loop fields decide none of its kicks, its tolerance does
    sac = {**cell, "learner.kind": "sb3"}
    assert diff({**sac, "stages.0.goal_budget": "60", "stages.0.prowess": "3"}, sac) == []
    assert diff({**sac, "stages.0.tolerance": "9"}, sac) == [
        f"cell a: stages.0.tolerance: 9 -> {cell['stages.0.tolerance']}"]
    assert diff({**cell, "stages.0.goal_budget": "7"}, cell) == [
        f"cell a: stages.0.goal_budget: 7 -> {cell['stages.0.goal_budget']}"]
    assert diff({**cell, "description": "Stages found from /elsewhere/paper-4stage.yaml"}, cell) == []  # prose
    # an inert field does not hide a real difference beside it
    assert diff({**without, "stages.1.tolerance": "9"}, cell) == [
        f"cell a: stages.1.tolerance: 9 -> {cell['stages.1.tolerance']}"]


def test_a_kept_measurement_is_read_back_for_the_same_key_and_made_again_for_another(tmp_path):
    from kickctl.study.common import kept_measurement

    path, calls = tmp_path / "m" / "timing.json", []

    def measure(value):
        def f():
            calls.append(value)
            return {"seconds": value, "walls": [value, 0.1 + value]}
        return f

    first = kept_measurement(path, {"task": "stand", "seed": 1}, measure(1.25))
    assert first == {"seconds": 1.25, "walls": [1.25, 1.35]} and calls == [1.25]
    assert kept_measurement(path, {"seed": 1, "task": "stand"}, measure(9.0)) == first and calls == [1.25]
    assert kept_measurement(path, {"task": "stand", "seed": 2}, measure(2.5))["seconds"] == 2.5
    assert calls == [1.25, 2.5] and json.loads(path.read_text())["key"] == {"task": "stand", "seed": 2}
    path.write_text('{"key": {"task": "stand", "se')   # a torn file (not atomic: by hand) is measured again
    assert kept_measurement(path, {"task": "stand", "seed": 2}, measure(3.0))["seconds"] == 3.0
