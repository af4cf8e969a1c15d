"""The results report's generic pieces: kickctl.compare's per-stage, evaluation and learning-curve
statistics, checked against a brute-force recomputation from the run files, and kickctl.plots'
figures over several runs, checked to be written.

Two small analytic runs are trained and evaluated through the CLI: the paper's four stages
(several stages, episodes that do not converge) and the stand task (one stage, converging).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from kickctl.cli import app
from kickctl.compare import episode_metrics, evaluation_stats, learning_curve, stage_stats
from kickctl.plots import box_figure, comparison_figure, evaluation_figure, kicks_figure, learned_figure
from kickctl.runs import Run

ROOT = Path(__file__).resolve().parents[1]
ROLLING = Path(__file__).resolve().parent / "data" / "rolling-analytic.yaml"
STAND = ROOT / "regimens" / "stand-kick.yaml"


def _cli(*args) -> None:
    res = CliRunner().invoke(app, [str(a) for a in args])
    assert res.exit_code == 0, res.output


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Run]:
    tmp = tmp_path_factory.mktemp("pieces")
    out = {}
    for name, regimen, sets in (("rolling", ROLLING, ["budget=160", "stages.0.goal_budget=20"]),
                                ("stand", STAND, ["backend_options={}"])):
        _cli("train", regimen, "--backend", "analytic", "--episodes", 3, "--seed", 5, "--out", tmp, "--name", name,
             "--no-figures", *[a for s in sets for a in ("--set", s)])
        _cli("evaluate", tmp / name)
        out[name] = Run.open(tmp / name)
    # a second evaluation file held by episodes 0 and 2 only (as the report's 5-point evaluation)
    for i in (0, 2):
        ev = json.loads((out["stand"].episode_dir(i) / "evaluation.json").read_text())
        ev["conditions"] = ev["conditions"][:5]
        ev["mean_error"] = float(np.mean([k["error"] for k in ev["conditions"]]))
        (out["stand"].episode_dir(i) / "evaluation-points.json").write_text(json.dumps(ev))
    return out


def _records(run: Run, i: int) -> list[dict]:
    text = (run.episode_dir(i) / "trials.jsonl").read_text()
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def test_the_runs_cover_what_the_statistics_distinguish(runs):
    rolling = episode_metrics(runs["rolling"])
    assert any(not r["converged"] for r in rolling)            # the budget counts, not a convergence
    assert len({s for i in range(3) for s in (r["stage_name"] for r in _records(runs["rolling"], i))}) > 1
    assert all(r["converged"] for r in episode_metrics(runs["stand"]))


@pytest.mark.parametrize("name", ["rolling", "stand"])
def test_stage_stats_against_the_logs_and_summaries(runs, name):
    run = runs[name]
    st = stage_stats(run)
    trials: dict[str, list[int]] = {}
    failed: dict[str, list[int]] = {}
    cycles: dict[str, list[int]] = {}
    for i in range(run.episodes()):
        recs = _records(run, i)
        for stage in dict.fromkeys(r["stage_name"] for r in recs):
            trials.setdefault(stage, []).append(sum(r["stage_name"] == stage for r in recs))
        summary = json.loads((run.episode_dir(i) / "summary.json").read_text())
        for s in summary["stages"]:
            failed.setdefault(s["name"], []).append(s["goals_failed"])
            cycles.setdefault(s["name"], []).append(s["limit_cycles"])
    assert list(st) == list(trials)                             # stages in the order met
    for stage, counts in trials.items():
        assert st[stage]["trials"]["n"] == len(counts)           # only the episodes that reached it
        assert st[stage]["trials"]["mean"] == pytest.approx(np.mean(counts))
        assert st[stage]["trials"]["median"] == pytest.approx(np.median(counts))
        assert st[stage]["goals_failed"]["mean"] == pytest.approx(np.mean(failed[stage]))
        assert st[stage]["limit_cycles"]["mean"] == pytest.approx(np.mean(cycles[stage]))


def test_evaluation_stats_against_the_evaluation_files(runs):
    for run in runs.values():
        ev = evaluation_stats(run)
        files = [json.loads((run.episode_dir(i) / "evaluation.json").read_text()) for i in range(run.episodes())]
        errors = [[k["error"] for k in f["conditions"]] for f in files]
        assert ev["episodes"] == 3 and len(ev["kicks"]) == sum(map(len, errors))
        assert ev["metrics"]["mean_error"]["mean"] == pytest.approx(np.mean([np.mean(e) for e in errors]))
        assert ev["metrics"]["worst_error"]["mean"] == pytest.approx(np.mean([np.max(e) for e in errors]))
        se = np.std([np.max(e) for e in errors], ddof=1) / np.sqrt(3)
        assert ev["metrics"]["worst_error"]["se"] == pytest.approx(se)
        assert ev["metrics"]["success_rate"]["mean"] == pytest.approx(
            np.mean([np.mean([k["success"] for k in f["conditions"]]) for f in files]))
    other = evaluation_stats(runs["stand"], "evaluation-points.json")
    assert other["episodes"] == 2 and len(other["kicks"]) == 10 and other["metrics"]["mean_error"]["n"] == 2
    assert evaluation_stats(runs["stand"], "no-such.json")["episodes"] == 0


def _fraction_at(t_points, f_points, t) -> float:
    return float(f_points[np.searchsorted(t_points, t, side="right") - 1])


@pytest.mark.parametrize("rows", [
    [{"converged": True, "trials_total": 30}, {"converged": False, "trials_total": 200},
     {"converged": True, "trials_total": 12}, {"converged": True, "trials_total": 30}],
    [{"converged": False, "trials_total": 50}, {"converged": False, "trials_total": 80}],
    [{"converged": True, "trials_total": 7}],
])
def test_learning_curve_is_the_fraction_learned_by_each_trial(rows):
    t, f = learning_curve(rows)
    assert t[0] == 0 and f[0] == 0 and t[-1] == max(r["trials_total"] for r in rows)
    for trial in range(0, int(t[-1]) + 1):
        brute = sum(r["converged"] and r["trials_total"] <= trial for r in rows) / len(rows)
        assert _fraction_at(t, f, trial) == pytest.approx(brute), trial


def test_learning_curve_of_a_run(runs):
    rows = episode_metrics(runs["rolling"])
    t, f = learning_curve(rows)
    for trial in (0, 50, 100, 159, 160, 1000):
        brute = sum(r["converged"] and r["trials_total"] <= trial for r in rows) / len(rows)
        assert _fraction_at(t, f, trial) == pytest.approx(brute)
    assert learning_curve([])[1].tolist() == [0.0]


def _png(path: Path) -> None:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size < 300_000


def test_figures_of_several_runs_are_written(runs, tmp_path):
    both = [runs["rolling"], runs["stand"]]
    _png(box_figure(both, tmp_path / "sub" / "box.png", names=["a", "b"], references={"mean_error": 0.35},
                    reference_label="paper", title="two runs"))
    _png(box_figure(both, tmp_path / "box1.png", metrics=("trials_total",)))
    _png(learned_figure(both, tmp_path / "curves.png", reference=346))
    _png(comparison_figure(both, tmp_path / "cmp.png"))
    for run in both:
        _png(kicks_figure(run, tmp_path / f"{run.path.name}-kicks.png", limit=20))
        _png(evaluation_figure(run, 1, tmp_path / f"{run.path.name}-ev.png"))
    _png(kicks_figure(runs["stand"], tmp_path / "points.png", file="evaluation-points.json"))
    assert kicks_figure(runs["stand"], tmp_path / "none.png", file="no-such.json") is None
    assert not (tmp_path / "none.png").exists()


def test_a_run_without_evaluations_still_gets_its_boxes(runs, tmp_path):
    bare = tmp_path / "bare"
    shutil.copytree(runs["stand"].path, bare)
    for i in range(3):
        (bare / "episodes" / f"{i:03d}" / "evaluation.json").unlink()
    (bare / "summary.json").unlink()
    _png(box_figure([Run.open(bare), runs["rolling"]], tmp_path / "box.png"))
