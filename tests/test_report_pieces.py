"""The results report's generic pieces: kickctl.comparison's per-stage, evaluation and learning-curve
statistics, checked against a brute-force recomputation from the run files, and kickctl.plots'
figures over several runs, checked to draw the runs' own data (what the Figure holds, and a PNG that
decodes to a picture of its size).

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
from kickctl.comparison import episode_metrics, evaluation_stats, learning_curve, stage_stats
from kickctl.plots import BOX_METRICS, box_figure, comparison_figure, evaluation_figure, kicks_figure, learned_figure
from kickctl.runs import Run
from tests.support.figures import check_png
from tests.support.paths import DATA, ROOT

ROLLING = DATA / "rolling-analytic.yaml"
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
    check_png(path)   # decodes, and is not blank


def _legend(ax) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def _box_medians(ax, values_per_box) -> None:
    """Each box's median line is drawn at the median of its values (a box without values: none)."""
    flat = [ln for ln in ax.lines if len(ln.get_xdata()) == 2 and ln.get_ydata()[0] == ln.get_ydata()[1]]
    for pos, values in enumerate(values_per_box, start=1):
        if not values:
            continue
        here = [ln for ln in flat if abs(np.mean(ln.get_xdata()) - pos) < 0.3]
        assert any(np.isclose(ln.get_ydata()[0], np.median(values), rtol=1e-12) for ln in here), (pos, values)


def _curve_lines(ax) -> dict[str, tuple]:
    """label -> (x, y) of the step lines (the learning curves)."""
    return {ln.get_label(): (np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float))
            for ln in ax.lines if ln.get_drawstyle() == "steps-post"}


def _check_curves(ax, runs_by_name) -> None:
    curves = _curve_lines(ax)
    assert set(curves) == {f"{name} (n={len(episode_metrics(run))})" for name, run in runs_by_name.items()}
    for name, run in runs_by_name.items():
        t, f = learning_curve(episode_metrics(run))
        x, y = curves[f"{name} (n={len(episode_metrics(run))})"]
        np.testing.assert_array_equal(x, t)
        np.testing.assert_array_equal(y, f)
    assert ax.get_xlabel() == "trials (demonstrations included)"
    assert ax.get_ylabel() == "fraction of episodes that have learned"


def _points(ax, label) -> np.ndarray:
    """The (y, z) points of the scatter labelled ``label``."""
    found = [c for c in ax.collections if c.get_label() == label]
    assert len(found) == 1, (label, [c.get_label() for c in ax.collections])
    return np.asarray(found[0].get_offsets(), float)


def _check_kicks(ax, kicks) -> None:
    """Goals as x, crossings as o, the infeasible marked: the kicks' own points, in order."""
    np.testing.assert_allclose(_points(ax, "goal"), [k["target"] for k in kicks], rtol=0, atol=0)
    crossed = [k["crossing"] for k in kicks if k["feasible"] and k.get("crossing") and None not in k["crossing"]]
    labels = [c.get_label() for c in ax.collections]
    result = "crossing" if "crossing" in labels else "result"
    if crossed:
        np.testing.assert_allclose(_points(ax, result), crossed, rtol=0, atol=0)
    missed = len(kicks) - len(crossed)
    assert (missed > 0) == ("no crossing (infeasible)" in labels)
    if missed:
        assert len(_points(ax, "no crossing (infeasible)")) == missed
    assert ax.get_xlabel() == "y (m), goal plane" and ax.get_ylabel() == "z (m)"
    assert "goal" in _legend(ax)


def test_figures_of_several_runs_are_written(runs, tmp_path, drawn):
    both = [runs["rolling"], runs["stand"]]
    rows = [episode_metrics(r) for r in both]

    def per_run(metric):
        return [[x[metric] for x in rr if x[metric] is not None] for rr in rows]

    path = box_figure(both, tmp_path / "sub" / "box.png", names=["a", "b"], references={"mean_error": 0.35},
                      reference_label="paper", title="two runs")
    _png(path)
    fig = drawn.check(path)
    assert fig._suptitle.get_text() == "two runs" and len(fig.axes) == len(BOX_METRICS)
    for ax, (metric, title) in zip(fig.axes, BOX_METRICS.items()):
        assert ax.get_title() == title and [t.get_text() for t in ax.get_xticklabels()] == ["a", "b"]
        _box_medians(ax, per_run(metric))
        assert ax.get_yscale() == ("linear" if metric == "trials_total" else "log")
        refs = [ln for ln in ax.lines if ln.get_label() == "paper"]
        assert (metric == "mean_error") == bool(refs) and (not refs or list(refs[0].get_ydata()) == [0.35, 0.35])
    assert _legend(fig.axes[1]) == ["paper"]

    path = box_figure(both, tmp_path / "box1.png", metrics=("trials_total",))
    _png(path)
    (ax,) = drawn.check(path).axes
    assert [t.get_text() for t in ax.get_xticklabels()] == ["rolling", "stand"]
    _box_medians(ax, per_run("trials_total"))

    path = learned_figure(both, tmp_path / "curves.png", reference=346)
    _png(path)
    (ax,) = drawn.check(path).axes
    _check_curves(ax, {"rolling": runs["rolling"], "stand": runs["stand"]})
    ref = [ln for ln in ax.lines if ln.get_label() == "reference"]
    assert len(ref) == 1 and list(ref[0].get_xdata()) == [346, 346] and "reference" in _legend(ax)

    path = comparison_figure(both, tmp_path / "cmp.png")
    _png(path)
    fig = drawn.check(path)
    assert [ax.get_title() for ax in fig.axes] == [BOX_METRICS["trials_total"], BOX_METRICS["mean_error"],
                                                  "learning curves"]
    _box_medians(fig.axes[0], per_run("trials_total"))
    _box_medians(fig.axes[1], per_run("mean_error"))
    _check_curves(fig.axes[2], {"rolling": runs["rolling"], "stand": runs["stand"]})

    for run in both:
        path = kicks_figure(run, tmp_path / f"{run.path.name}-kicks.png", limit=20)
        _png(path)
        (ax,) = drawn.check(path).axes
        kicks = evaluation_stats(run, "evaluation.json")["kicks"]
        _check_kicks(ax, kicks[:20])
        assert f"20 of {len(kicks)} kicks" in ax.get_title()
        path = evaluation_figure(run, 1, tmp_path / f"{run.path.name}-ev.png")
        _png(path)
        (ax,) = drawn.check(path).axes
        ev = run.evaluation(1)
        _check_kicks(ax, ev["conditions"])
        assert f"mean error {ev['mean_error']:.3g} m" in ax.get_title() and f"(n={ev['n']}," in ax.get_title()
    path = kicks_figure(runs["stand"], tmp_path / "points.png", file="evaluation-points.json")
    _png(path)
    (ax,) = drawn.check(path).axes
    _check_kicks(ax, evaluation_stats(runs["stand"], "evaluation-points.json")["kicks"])
    assert len(_points(ax, "goal")) == 10      # 5 kicks of each of the two episodes that hold the file
    assert kicks_figure(runs["stand"], tmp_path / "none.png", file="no-such.json") is None
    assert not (tmp_path / "none.png").exists()


def test_a_run_without_evaluations_still_gets_its_boxes(runs, tmp_path, drawn):
    bare = tmp_path / "bare"
    shutil.copytree(runs["stand"].path, bare)
    for i in range(3):
        (bare / "episodes" / f"{i:03d}" / "evaluation.json").unlink()
    (bare / "summary.json").unlink()
    path = box_figure([Run.open(bare), runs["rolling"]], tmp_path / "box.png")
    _png(path)
    fig = drawn.check(path)
    rows = [episode_metrics(Run.open(bare)), episode_metrics(runs["rolling"])]
    for ax, metric in zip(fig.axes, BOX_METRICS):
        values = [[x[metric] for x in rr if x[metric] is not None] for rr in rows]
        assert [t.get_text() for t in ax.get_xticklabels()] == ["bare", "rolling"]   # the bare run keeps its place
        _box_medians(ax, values)
    assert not [x for x in rows[0] if x["mean_error"] is not None]  # (it has no evaluation to box)


def _record(stage, goal, kind, success):
    from types import SimpleNamespace

    return SimpleNamespace(stage=stage, goal=goal, kind=kind, success=success)


def test_trial_spending_counts_each_goals_trials_by_how_the_goal_ended():
    from kickctl.comparison import trial_spending

    recs = ([_record(0, 0, "demo", True)] * 3                                          # 3 demonstrations
            + [_record(0, 1, "goal", True)]                                             # reached at the first attempt
            + [_record(0, 2, "goal", False), _record(0, 2, "practice", True),
               _record(0, 2, "goal", True)]                                             # reached later
            + [_record(0, 3, "goal", False)] + [_record(0, 3, "practice", True)] * 4   # never reached
            + [_record(1, 1, "goal", True)])                                            # goal 1 of another stage
    got = trial_spending(recs)
    assert got == {"trials": 13, "demos": 3, "fresh": 4, "first_ok": 2, "reached_more": 2, "given_up": 4}


def test_trial_spending_of_real_episodes_adds_up_to_their_summaries(runs):
    from kickctl.comparison import trial_spending
    from kickctl.regimen import load_regimen

    prowess = load_regimen(runs["stand"].regimen_yaml).stages[0].prowess
    for name, run in runs.items():
        for i, row in enumerate(episode_metrics(run)):
            got = trial_spending(run.trials(i))
            assert got["trials"] == row["trials_total"] == len(_records(run, i))
            assert got["demos"] + got["fresh"] + got["reached_more"] + got["given_up"] == got["trials"]
            assert got["demos"] == row["demonstrations"]
            if name == "stand":   # converged: its last `prowess` fresh goals each succeeded at the first attempt
                assert got["first_ok"] >= prowess


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(5)
