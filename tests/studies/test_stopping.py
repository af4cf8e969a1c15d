"""kickctl.studies.stopping on kickctl.study: its two studies, and its text (templates/stopping.md.j2),
whose numbers are checked against a brute-force recomputation from the rows they come from.

The studies themselves (PyBullet, 20 episodes a cell) are run by hand."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kickctl.studies import TEMPLATES, stopping
from kickctl.study import ResultTable
from kickctl.study.common import render
from tests.support.markdown_check import check_markdown


def test_each_task_is_its_default_beside_the_same_regimen_with_the_rule():
    for task, prowess, sure, _, _ in stopping.TASKS:
        spec = stopping.study(prowess, sure, 7071, 20)
        fp = spec.fingerprint()
        rules = [c["regimen"].get("stages.0.stop.kind") for c in fp["cells"]]
        assert rules == ["prowess", "predicted-error"], task
        assert fp["hash"] != stopping.study(prowess, sure, 7072, 20).fingerprint()["hash"]


def _table(spec, rng, n=6, spans=((15, 30), (6, 12))):
    rows = []
    for i, c in enumerate(spec.sweep_cells()):
        lo, hi = spans[min(i, len(spans) - 1)]
        for e in range(n):
            rows.append({"cell": c.name, "episode": e, "regimen": c.regimen, "converged": True, "evaluated": True,
                         "trials_total": int(rng.integers(lo, hi)), "mean_error": float(rng.uniform(0.01, 0.05)),
                         "worst_error": float(rng.uniform(0.05, 0.2)), "success_rate": float(rng.uniform(0.85, 1)),
                         "at": 0.05, "eval_tolerance": 0.1, "claimed": float(rng.uniform(0.95, 1)),
                         "success_at_rule": float(rng.uniform(0.7, 1)), "curve": {}})
    return ResultTable(rows)


def test_the_sections_numbers_are_the_rows_and_the_text_is_well_formed_markdown(tmp_path):
    rng = np.random.default_rng(3)
    sections = []
    for task, prowess, sure, unit, scale in stopping.TASKS:
        spec = stopping.study(prowess, sure, 7071, 6)
        table = _table(spec, rng)
        sec = stopping.task_section(task, spec, tmp_path / task, table, unit, scale)
        a, b = (table.cell(c.name) for c in spec.sweep_cells())
        trials_a, trials_b = np.mean(a.values("trials_total")), np.mean(b.values("trials_total"))
        assert sec["fewer"] == f"{1 - trials_b / trials_a:.0%}"
        assert sec["ratio"] == f"{np.mean(b.values('mean_error')) / np.mean(a.values('mean_error')):.2f}"
        assert sec["success"] == f"{np.mean(b.values('success_rate')):.0%}"
        assert sec["success_at_rule"] == f"{np.mean(b.values('success_at_rule')):.0%}"
        assert sec["rows"][1].endswith(f"| {np.mean(b.values('success_at_rule')):.0%} |")
        assert sec["at"] == f"{0.05 * scale:g} {unit}" and sec["eval_tolerance"] == f"{0.1 * scale:g} {unit}"
        assert f"{np.mean(a.values('mean_error')) * scale:.3g} ± " in sec["rows"][0]
        sections.append(sec)
    cal_spec = stopping.calibration_study(5151, 6)
    cal_table = _table(cal_spec, rng)
    cal = stopping.calibration_section(cal_spec, cal_table, tmp_path / "cal")
    # brute force: each claimed level's row, each form's mean claimed and evaluated success, and the shortfall
    worst, gaps, trials = {}, {}, {}
    for level, row in zip(stopping.LEVELS, cal["rows"]):
        cols = [c.strip() for c in row.strip("|").split("|")]
        assert cols[0] == f"{float(level):.0%}"
        for j, (key, name, _, _) in enumerate(stopping.FORMS):
            t = cal_table.cell(f"{key}-{level}")
            got = np.array(t.values("success_at_rule"))
            assert cols[1 + 3 * j] == f"{np.mean(t.values('claimed')):.1%}"
            assert cols[2 + 3 * j] == f"{got.mean():.1%} ± {got.std(ddof=1) / np.sqrt(len(got)):.1%}"
            worst[name] = max(worst.get(name, 0.0), float(level) - got.mean())
            gaps.setdefault(name, []).append(np.mean(t.values("claimed")) - got.mean())
            trials.setdefault(name, []).append(np.mean(t.values("trials_total")))
    assert cal["shortfall"] == {name: f"{v:.1%}" for name, v in worst.items()} and cal["at"] == "5 cm"
    assert cal["gap"] == {name: f"{np.mean(v):.1%}" for name, v in gaps.items()}
    assert cal["trials"] == {name: f"{np.mean(v):.3g}" for name, v in trials.items()}
    figure = stopping.calibration_figure(cal_table, tmp_path / "img" / "calibration.png")
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cal["figure"] = "img/calibration.png"
    text = render(TEMPLATES / "stopping.md.j2", cmd="kickctl study run stopping", now="now", seed=7071, episodes=6,
                  tasks=sections, calibration=cal)
    tables = check_markdown(text)
    assert len(tables) == 3 and "## History" in text and "root seed 7071" in text and "root seed 5151" in text
    assert f"root seed {stopping.CALIBRATION_TUNING_SEED}" in text


def test_the_calibration_cells_are_each_form_at_each_claimed_level_and_the_held_out_seed_is_not_the_tuning_one():
    spec = stopping.calibration_study(stopping.CALIBRATION_SEED, 12)
    fp = spec.fingerprint()
    got = [tuple(c["regimen"].get(f"stages.0.stop.{k}") for k in ("confidence", "calibrate", "calibrate.kicks",
                                                                   "calibrate.level")) for c in fp["cells"]]
    levels = list(stopping.LEVELS)
    assert got == [(v, "null", None, None) for v in levels] * 2 + [(v, None, "8", "0.5") for v in levels]
    waits = [c["regimen"]["stages.0.stop.min_goals"] for c in fp["cells"]]
    assert waits == ["1"] * len(levels) + ["8"] * len(levels) + ["1"] * len(levels)
    assert stopping.CALIBRATION_SEED not in (stopping.CALIBRATION_TUNING_SEED, stopping.SEED)


def test_the_outcomes_of_the_stop_are_read_from_each_episode(tmp_path):
    from kickctl.study import Cell, Study, run_study
    from kickctl.study.common import regimen

    pytest.importorskip("sklearn")
    # a tiny study on the analytic backend (its own demonstrations: the regimen's are PyBullet's)
    cells = (Cell(regimen("stand-kick-noisy-gp.yaml"), name="prowess"),) + tuple(
        c for c in stopping.calibration_study(31, 1).cells if c.name in ("sure-0.8", "calibrated-0.8"))
    spec = Study(cells=cells, seed=31, episodes=1, backend="analytic",
                 sets=("demonstrations={source: backend}", "backend_options={}"))
    res = run_study(spec, tmp_path, "tiny", log=lambda m: None)
    table = stopping.with_stop_outcomes(res.table())
    assert len(table) == 3
    for row in table.rows():
        episode = Path(row["run"]) / "episodes" / "000"
        stop = json.loads((episode / "summary.json").read_text())["stages"][0].get("stop")
        conditions = json.loads((episode / "evaluation.json").read_text())["conditions"]
        # the stand's stage tolerance, 5 cm, is the rule's bound and prowess's; the evaluation's is 10 cm
        assert row["at"] == 0.05 and row["eval_tolerance"] == 0.1
        if row["cell"] == "prowess":
            assert stop is None and row["claimed"] is None
        else:
            assert row["claimed"] == stop["predicted_success"] >= 0.8
        assert row["success_at_rule"] == sum(c["error"] < 0.05 for c in conditions) / len(conditions)
