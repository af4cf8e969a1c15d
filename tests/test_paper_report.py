"""benchmarks/paper.py --quick: a smoke run of the results report on the analytic backend.

The report's table is checked against the run directories it names, recomputed
here from the raw files (trials.jsonl line counts, evaluation.json per-kick
errors), not from the statistics module the report uses.
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_paper():
    spec = importlib.util.spec_from_file_location("paper_report", ROOT / "benchmarks" / "paper.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    paper = _load_paper()
    tmp = tmp_path_factory.mktemp("paper")
    report = tmp / "results.md"
    out = tmp / "runs"
    code = paper.main(["--quick", "--jobs", "1", "--out", str(out), "--report", str(report),
                       "--img", str(tmp / "img")])
    assert code == 0
    return paper, out, report, tmp / "img"


def _rows(report: Path) -> dict[str, list[str]]:
    rows = {}
    for line in report.read_text().splitlines():
        m = re.match(r"\| `([\w-]+)` \| (as specified|improved|ablation|ladder) \|", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in line.strip().strip("|").split("|")]
    return rows


def _mean(cell: str) -> float:
    return float(cell.split("±")[0])


def test_every_variant_has_a_row_and_run_directory(quick):
    paper, out, report, _ = quick
    rows = _rows(report)
    assert set(rows) == {v.key for v in paper.VARIANTS}
    for v in paper.VARIANTS:
        info = json.loads((out / v.key / "run.json").read_text())
        assert info["backend"] == "analytic" and info["episodes"] == 2
        assert rows[v.key][2] == "2"                     # episodes column


def test_table_matches_the_raw_run_files(quick):
    paper, out, report, _ = quick
    rows = _rows(report)
    for key, cells in rows.items():
        trials, errors, worst, converged = [], [], [], 0
        for ep in sorted((out / key / "episodes").iterdir()):
            n_lines = sum(1 for line in (ep / "trials.jsonl").read_text().splitlines() if line.strip())
            summary = json.loads((ep / "summary.json").read_text())
            assert summary["trials_total"] == n_lines     # every executed trial is logged once
            trials.append(n_lines)
            converged += bool(summary["converged"])
            ev = json.loads((ep / "evaluation.json").read_text())
            e = [c["error"] for c in ev["conditions"]]
            errors.append(np.mean(e))
            worst.append(np.max(e))
        assert cells[3] == f"{converged}/2"
        assert _mean(cells[4]) == pytest.approx(np.mean(trials), rel=2e-3)
        assert _mean(cells[8]) == pytest.approx(np.mean(errors), rel=1e-2, abs=1e-3)
        assert _mean(cells[9]) == pytest.approx(np.mean(worst), rel=1e-2, abs=1e-3)
        # per-stage trials add up to the total
        per_stage = [float(x) for x in re.findall(r"\w+ (\d+) \(", cells[6])]
        assert sum(per_stage) == pytest.approx(np.mean(trials), abs=len(per_stage))


def test_results_do_not_depend_on_jobs(quick, tmp_path):
    paper, out, _, _ = quick
    v = next(v for v in paper.VARIANTS if v.key == "stand-kick")
    run_dir, _ = paper.train_variant(v, 2, 2, tmp_path, "analytic", ("budget=150", "stages.0.goal_budget=20"))
    for ep in ("000", "001"):
        a = (out / v.key / "episodes" / ep / "trials.jsonl").read_text().splitlines()
        b = (run_dir / "episodes" / ep / "trials.jsonl").read_text().splitlines()
        strip = lambda lines: [{k: r[k] for k in ("x0", "h", "xf", "error")} for r in map(json.loads, lines)]  # noqa: E731
        assert strip(a) == strip(b)


def test_figures_are_small_pngs_the_report_links(quick):
    _, _, report, img = quick
    text = report.read_text()
    pngs = sorted(img.glob("*.png"))
    assert len(pngs) >= 5
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size < 300_000
        assert f"img/{p.name}" in text
    assert "Where our simulator differs" in text and "Why: measured evidence" in text
    # the targets table states met / not met from the measured means, never blank
    for line in text.splitlines():
        if line.startswith("| `paper-4stage` trials"):
            assert line.rstrip().endswith(("met |", "**not met** |"))
            assert not math.isnan(float(line.split("|")[3].strip()))
