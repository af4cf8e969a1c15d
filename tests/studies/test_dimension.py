"""kickctl.studies.dimension on kickctl.study: its cells are one study (reused only by fingerprint), and its
text (templates/dimension.md.j2) renders, for given numbers, into well-formed Markdown.

The study itself (PyBullet, 20 episodes a cell, hours) is run by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kickctl.comparison import describe
from kickctl.studies import dimension
from tests.support.markdown_check import check_markdown


def test_the_study_is_every_row_with_the_curves_of_the_6d_pair():
    study = dimension.study_spec(3, 7)
    assert [c.name for c in study.cells] == [r.key for r in dimension.ROWS]
    assert study.checkpoints_of("6d-one") == dimension.CURVE_AT and study.checkpoints_of("4d-one") == ()
    fp = study.fingerprint()
    assert fp == dimension.study_spec(3, 7).fingerprint()
    assert fp["hash"] != dimension.study_spec(3, 8).fingerprint()["hash"]
    by = {c["name"]: c["regimen"] for c in fp["cells"]}
    assert by["stand-3.6m"]["goal.distance"] == "3.6" and by["4d-one-gb25"]["stages.0.goal_budget"] == "25"


def _stats(seed: int, n: int = 4) -> dict:
    rng = np.random.default_rng(seed)
    out = {}
    for k in [r.key for r in dimension.ROWS] + [r.name for r in dimension.RELEARNS]:
        per = [{"trials_total": int(rng.integers(50, 2000)), "mean_error": float(rng.uniform(0.05, 0.6)),
                "worst_error": float(rng.uniform(0.5, 2))} for _ in range(n)]
        out[k] = {"metrics": {m: describe([p[m] for p in per]) for m in ("trials_total", "mean_error", "worst_error")},
                  "episodes": n, "converged": n - 1, "per_episode": per,
                  "trials_by_stage": {f"s{j}": describe(rng.integers(5, 300, n).tolist()) for j in range(2)}}
    return out


class _Run:
    """A run with learning curves and nothing else (what curve_lines reads)."""

    def __init__(self, path):
        self.rng = np.random.default_rng(len(Path(path).name))

    @classmethod
    def open(cls, path):
        return cls(path)

    def episodes(self):
        return 3

    def curve(self, i):
        return {"points": [{"trials": t, "mean_error": float(self.rng.uniform(0.05, 1.5))}
                           for t in (25, 50, 100, 200, 400, 800, 1200, 1600, 2000)]}


def test_the_report_renders_its_sections_and_well_formed_tables(tmp_path, monkeypatch):
    import kickctl.plots
    import kickctl.runs

    monkeypatch.setattr(kickctl.runs, "Run", _Run)
    monkeypatch.setattr(kickctl.plots, "curves_figure", lambda *a, **k: None)
    monkeypatch.setattr(kickctl.plots, "scaling_figure", lambda *a, **k: None)
    stats = _stats(1)
    info = {"sweep": tmp_path / "dimension", "resumed": False, "sweep_time": 600.0, "init_time": 60.0,
            "finished": "2026-12-24 10:00 UTC"}
    frozen = {r.source: describe([0.5, 0.7]) for r in dimension.RELEARNS}
    spread = {f"s{j}": describe([0.1, 0.3]) for j in range(2)}
    tables = {"spending_rows": ["| `5d-one` | 1 | 2 | 3 | 4% | 5 | 6 | 7% |"],
              "base_rows": ["| `4d-staged` | angle | 0.1 ± 0.01 (n=4) | 0.1 |"],
              "base": {"4d-staged": spread, "4d-staged-gp": spread}}
    text = dimension.write_report(info, stats, frozen, tables, tmp_path / "d.md", episodes=4, seed=2026, jobs=2,
                                  figure_dir=tmp_path, cmd="kickctl study run dimension", mass=0.04)
    heads = [x for x in text.splitlines() if x.startswith("#")]
    assert heads[:4] == ["# The dimension study: one stage against stages, as the rolling task gains dimensions",
                         "## The tasks", "## Trials and errors against dimension", "### Growth per added dimension"]
    assert heads[-3:] == ["## Moved goals", "## Targets", "## How the regimens were chosen"]
    tables = check_markdown(text)
    assert len(tables) == 14
    assert "## With the default learner" in heads and heads.index("## With the default learner") < heads.index(
        "## Re-learning after the goal moves from 9 m to 11 m")
    assert [h for h in heads if h in ("### LWR", "### The default learner")] == ["### LWR", "### The default learner"]
    assert "| `5d-one` | 1 | 2 | 3 | 4% | 5 | 6 | 7% |" in text
    assert "| `4d-staged` | angle | 0.1 ± 0.01 (n=4) | 0.1 |" in text
    # the targets name issue 20's for the default learner, judged on the numbers given
    r = stats["6d-one-gp"]["metrics"]["trials_total"]["mean"] / stats["4d-one-gp"]["metrics"]["trials_total"]["mean"]
    row = next(x for x in text.splitlines() if x.startswith("| default, one stage, 6-D trials / 4-D trials (shipped"))
    assert row.endswith(f"| <= 3 | {r:.2f} | {'met' if r <= 3 else '**not met**'} |")
    m = stats["5d-one"]["metrics"]["trials_total"]
    assert f"| {m['mean']:.4g} ± {m['se']:.4g} (n=4) |" in text    # mean ± s.e. (n=), the report's way
    assert "Wall time (noisy, shared machine): the sweep 10.0 min, the re-learning run 1.0 min." in text


def _rec(stage, goal, kind, success, h=(0.0, 0.0), h_stage=(0.0, 0.0), stage_name="s"):
    from types import SimpleNamespace

    return SimpleNamespace(stage=stage, goal=goal, kind=kind, success=success, h=h, h_stage=h_stage,
                           stage_name=stage_name)


def test_base_spread_is_the_median_over_goals_of_the_widest_spread_in_box_widths():
    low, high = (0.0, 0.0), (2.0, 10.0)
    recs = [
        # stage 1, goal 1: bases (1, 5) and (1.5, 5) -> spreads 0.25, 0 of the widths -> 0.25
        _rec(1, 1, "goal", False, h=(1.2, 6.0), h_stage=(0.2, 1.0), stage_name="angle"),
        _rec(1, 1, "practice", True, h=(1.5, 5.0), h_stage=(0.0, 0.0), stage_name="angle"),
        # goal 2: bases (0, 0), (0, 4), (0, 2) -> 0, 0.4 -> 0.4
        _rec(1, 2, "goal", False, h=(0.0, 0.0), h_stage=(0.0, 0.0), stage_name="angle"),
        _rec(1, 2, "practice", True, h=(0.0, 4.0), h_stage=(0.0, 0.0), stage_name="angle"),
        _rec(1, 2, "practice", True, h=(0.5, 2.5), h_stage=(0.5, 0.5), stage_name="angle"),
        # goal 3: one trial, no spread; goal 4: bases equal -> 0
        _rec(1, 3, "goal", True, h=(9.0, 9.0), stage_name="angle"),
        _rec(1, 4, "goal", False, h=(1.0, 1.0), stage_name="angle"),
        _rec(1, 4, "goal", True, h=(1.0, 1.0), stage_name="angle"),
        # the first stage and the demonstrations have no base to measure
        _rec(0, 5, "goal", False, h=(0.0, 0.0)), _rec(0, 5, "goal", True, h=(2.0, 10.0)),
        _rec(1, 6, "demo", True, h=(0.0, 0.0), stage_name="angle"),
        _rec(1, 6, "demo", True, h=(2.0, 10.0), stage_name="angle")]
    assert dimension.base_spread(recs, low, high) == {"angle": pytest.approx(0.25)}   # median of 0.25, 0.4, 0
