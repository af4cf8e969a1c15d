"""kickctl.studies.paper, quick: a smoke run of the results report on the analytic backend.

The report's tables are checked against the sweep folders it names, recomputed
here from the raw files (trials.jsonl line counts, evaluation.json per-kick
errors), not from the statistics module the report uses. Rendered again from the
same runs, the report is the same, byte for byte.

It runs the smallest configuration that exercises every table and claim checked
here: two variants (``QUICK``), two episodes each (``quick``; two are needed for
the ``jobs`` check and for a standard error), on the tuning seed and, for
paper-4stage (a held-out row), on the held-out seed.
"""

from __future__ import annotations

import json
import math
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from kickctl.studies import paper
from kickctl.study import FingerprintMismatch
from tests.support.figures import check_png

#: paper-4stage: the rolling task, a four-stage row (per-stage trial counts), a held-out row (the
#: targets table is judged on it), and the rolling figures (box plot, curves, Figure 1); stand-kick:
#: the stand task, a one-stage row, the --jobs check, the stand figures and the paper's 5-point evaluation.
QUICK = ("paper-4stage", "stand-kick")


def _args(out: Path, jobs: int = 1, **options):
    return paper.arguments(out, jobs=jobs, quick=True, only=list(QUICK), **options)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("paper")
    out = tmp / "runs"
    assert paper.run(out, jobs=1, doc=tmp / "results.md", quick=True, only=list(QUICK)) == tmp / "results.md"
    return paper, out, tmp / "results.md", tmp / "img" / "results"


def _tables(report: Path) -> dict[str, dict[str, list[str]]]:
    """The report's main tables: ``{"tuned" | "heldout": {key: cells}}``."""
    tables: dict[str, dict[str, list[str]]] = {}
    section = None
    for line in report.read_text().splitlines():
        if line.startswith("### Root seed"):
            section = "tuned"
        elif line.startswith("### Held-out root seed"):
            section = "heldout"
        elif line.startswith("#"):
            section = None
        m = re.match(r"\| `([\w-]+)` \| (as specified|improved|ablation|ladder) \|", line)
        if m and section:
            tables.setdefault(section, {})[m.group(1)] = [c.strip() for c in line.strip().strip("|").split("|")]
    return tables


def _mean(cell: str) -> float:
    return float(cell.split("±")[0])


def _plans(paper, out: Path, tmp: Path):
    return {p.name: p for p in paper.sweep_plans(_args(out))}


def test_every_row_has_a_cell_of_a_sweep(quick):
    paper, out, report, _ = quick
    from kickctl.comparison import sweep_table

    tables = _tables(report)
    assert set(tables["tuned"]) == set(QUICK) and set(tables["heldout"]) == {"paper-4stage"}
    plans = _plans(paper, out, report.parent)
    assert set(plans) == {"rolling", "stand", "heldout-rolling"}
    for plan in plans.values():
        table = sweep_table(out / plan.name)            # what kickctl compare-runs OUT/NAME reads
        assert table["status"] == "completed" and [c["name"] for c in table["cells"]] == [v.key for v in plan.rows]
        for v in plan.rows:
            info = json.loads((out / plan.name / v.key / "run.json").read_text())
            assert info["backend"] == "analytic" and info["episodes"] == 2 and info["seed_entropy"] == plan.seed
            rows = tables["heldout" if plan.heldout else "tuned"]
            assert rows[v.key][2] == "2"                  # episodes column


def test_tables_match_the_raw_run_files(quick):
    paper, out, report, _ = quick
    tables = _tables(report)
    for plan in _plans(paper, out, report.parent).values():
        for v in plan.rows:
            cells = tables["heldout" if plan.heldout else "tuned"][v.key]
            trials, errors, worst, converged = [], [], [], 0
            by_stage: dict[str, list[int]] = {}
            for ep in sorted((out / plan.name / v.key / "episodes").iterdir()):
                records = [json.loads(line) for line in (ep / "trials.jsonl").read_text().splitlines() if line.strip()]
                for name in dict.fromkeys(r["stage_name"] for r in records):
                    by_stage.setdefault(name, []).append(sum(r["stage_name"] == name for r in records))
                summary = json.loads((ep / "summary.json").read_text())
                assert summary["trials_total"] == len(records)    # every executed trial is logged once
                trials.append(len(records))
                converged += bool(summary["converged"])
                e = [c["error"] for c in json.loads((ep / "evaluation.json").read_text())["conditions"]]
                errors.append(np.mean(e))
                worst.append(np.max(e))
            assert cells[3] == f"{converged}/2"
            assert _mean(cells[4]) == pytest.approx(np.mean(trials), abs=0.051)   # one decimal
            assert _mean(cells[8]) == pytest.approx(np.mean(errors), rel=6e-3)   # 3 significant digits
            assert _mean(cells[9]) == pytest.approx(np.mean(worst), rel=6e-3)
            # per-stage trials: the mean over the episodes that reached the stage, from the raw log
            per_stage = {m.group(1): float(m.group(2)) for m in re.finditer(r"(\w+) (\d+) \(", cells[6])}
            assert set(per_stage) == set(by_stage)
            for name, counts in by_stage.items():
                assert per_stage[name] == pytest.approx(np.mean(counts), abs=0.5)


def test_stand_five_points_match_their_files(quick):
    _, out, report, _ = quick
    line = next(x for x in report.read_text().splitlines() if x.startswith("| `stand-kick` | 0 |"))
    cells = [c.strip() for c in line.strip().strip("|").split("|")]
    files = sorted((out / "stand" / "stand-kick" / "episodes").glob("*/evaluation-paper.json"))
    evs = [json.loads(f.read_text()) for f in files]
    assert len(evs) == 2 and all(len(e["conditions"]) == 5 and e["mode"] == "points" for e in evs)
    assert cells[2] == "2"
    assert _mean(cells[3]) == pytest.approx(np.mean([np.mean([k["error"] for k in e["conditions"]]) for e in evs]),
                                            rel=0.05)   # 2 significant digits
    assert _mean(cells[4]) == pytest.approx(np.mean([max(k["error"] for k in e["conditions"]) for e in evs]),
                                            rel=0.05)


def _logs(run: Path) -> list[bytes]:
    return [p.read_bytes() for p in sorted(run.glob("episodes/*/trials.jsonl"))]


def test_results_do_not_depend_on_jobs(quick, tmp_path):
    """The report's stand cell, trained by a pool of two workers (no evaluation: one pool), logs the same trials."""
    from kickctl import sweeps as sw
    from kickctl.executors import make_executor

    paper, out, _, _ = quick
    args = _args(tmp_path, jobs=2)
    plan = next(p for p in paper.sweep_plans(args) if p.name == "stand")
    study = paper.plan_study(plan, args)
    cells, sets, resolved = study.sweep_cells(), list(study.sets), study.resolved()
    built = sw.backends_for(resolved)
    try:
        sweep, runs = sw.create_sweep(tmp_path, "jobs-2", cells, resolved, sets=sets, seed=plan.seed,
                                      episodes=plan.episodes, backend=args.backend, grid=[], executor="local", jobs=2,
                                      backends=built)
    finally:
        for b in built.values():
            b.close()
    with make_executor("local", jobs=2) as ex:
        assert sw.run_sweep(sweep, runs, executor=ex, evaluate=False).status == "completed"
    assert _logs(tmp_path / "jobs-2" / "stand-kick") == _logs(out / "stand" / "stand-kick")


def test_a_finished_sweep_is_reused_a_stopped_one_resumed_another_refused(quick):
    paper, out, report, _ = quick
    args = _args(out)
    plan = next(p for p in paper.sweep_plans(args) if p.name == "stand")
    before = _logs(out / "stand" / "stand-kick")
    assert paper.run_plan(plan, args)["how"] == "reused"
    sweep = json.loads((out / "stand" / "sweep.json").read_text())
    (out / "stand" / "sweep.json").write_text(json.dumps({**sweep, "status": "interrupted"}))
    assert paper.run_plan(plan, args)["how"] == "resumed"
    assert json.loads((out / "stand" / "sweep.json").read_text())["status"] == "completed"
    assert _logs(out / "stand" / "stand-kick") == before
    points = out / "stand" / "stand-kick" / "episodes" / "001" / "evaluation-paper.json"
    kicks = json.loads(points.read_text())["conditions"]
    points.unlink()
    assert paper.run_plan(plan, args)["how"] == "reused"     # trained; the evaluation it lacks made again
    assert json.loads(points.read_text())["conditions"] == kicks
    assert _logs(out / "stand" / "stand-kick") == before
    other = _args(out, episodes_stand=1)
    with pytest.raises(FingerprintMismatch, match=r"(?s)made for other cells than these.*episodes: 2 -> 1"):
        paper.run_plan(next(p for p in paper.sweep_plans(other) if p.name == "stand"), other)


def test_the_printed_command_reruns_a_row(quick, tmp_path):
    _, out, report, _ = quick
    from kickctl.cli import app

    line = next(x for x in report.read_text().splitlines() if x.startswith("kickctl sweep regimens/stand-kick.yaml"))
    argv = shlex.split(line)[1:]
    argv[argv.index("--out") + 1] = str(tmp_path)
    res = CliRunner().invoke(app, argv, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    name = argv[argv.index("--name") + 1]
    cell = json.loads((tmp_path / name / "sweep.json").read_text())["cells"][0]["run"]
    assert _logs(tmp_path / name / cell) == _logs(out / "stand" / "stand-kick")


def test_figures_are_small_pngs_the_report_links(quick):
    _, _, report, img = quick
    text = report.read_text()
    pngs = sorted(img.glob("*.png"))
    assert len(pngs) >= 6  # box plots and learning curves of each task, held-out boxes, Figure 1 of paper-4stage
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size < 300_000
        img = check_png(p)   # decodes to a picture that is not blank
        assert min(img.shape[:2]) >= 200, (p.name, img.shape)
        assert f"img/results/{p.name}" in text
    assert "Where our simulator differs" in text and "Why: measured evidence" in text
    # the targets table states met / not met from the measured (held-out) means, never blank
    target = next(x for x in text.splitlines() if x.startswith("| `paper-4stage` trials"))
    assert target.rstrip().endswith(("met |", "**not met** |"))
    held = _tables(report)["heldout"]["paper-4stage"]
    assert float(target.split("|")[3].strip()) == pytest.approx(_mean(held[4]), rel=6e-3)
    assert not math.isnan(float(target.split("|")[3].strip()))
    # an episode stopped at the budget unlearned makes the trials mean a lower bound: never "met", even
    # when the (capped) mean is under the bound, as here: the smoke run's 150-trial budget is under the
    # paper's 346 and too short for the four stages to converge
    converged, episodes = map(int, held[3].split("/"))
    assert converged < episodes and float(held[4].split()[0]) <= 346
    assert f"{episodes - converged} of {episodes} episodes stopped at the budget unlearned" in target
    assert target.rstrip().endswith("**not met** |")


def test_the_report_is_its_template_filled_in_with_well_formed_tables(quick):
    from tests.support.markdown_check import check_markdown

    _, _, report, _ = quick
    text = report.read_text()
    heads = [x for x in text.splitlines() if x.startswith("## ")]
    assert heads == ["## The table", "## Figures", "## Where our simulator differs from the paper's",
                     "## Why: measured evidence", "## What the improved regimens change, and why",
                     "## Limitations of this report"]
    assert len(check_markdown(text)) >= 8 and text.endswith("\n\n")



def test_the_profile_finds_the_backends_trials():
    # the table's rows come from cProfile entries looked up by function and file: each row is found (a moved
    # function once made "backend trials" read 0.00 ms in docs/results.md), and the parts fit in the whole
    lines = paper.profile_lines("analytic", trials=40)
    rows = {cells[0]: (float(cells[1]), cells[2]) for cells in
            ([c.strip() for c in line.strip("|").split("|")] for line in lines if line.startswith("| ") and "---" not in line)
            if cells[0] != "where"}
    whole = rows.pop("the whole episode")[0]
    trials, learner = rows["backend trials"][0], rows["learner (memory.predict: neighbours, PRESS, local fits)"][0]
    assert 0 < trials < whole and 0 < learner < whole and trials + learner <= whole, rows

#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(10)


def test_written_again_from_the_same_runs_the_report_is_the_same_bytes(quick, tmp_path):
    """Every sweep reused, and the episode profile (a timing) read back from ``OUT/profile.json``. (Both
    written here: other tests of the module resume and evaluate these sweeps again, which their report says.)"""
    paper, out, _, _ = quick
    assert json.loads((out / "profile.json").read_text())["value"]["lines"][0].startswith("cProfile of one")
    first, again = (paper.run(out, jobs=1, doc=tmp_path / name / "results.md", quick=True, only=list(QUICK))
                    for name in ("a", "b"))
    assert again.read_bytes() == first.read_bytes()
