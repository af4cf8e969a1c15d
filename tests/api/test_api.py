"""kickctl's Python API (kickctl.api) against independent truth: the run engine called directly, the
files the API wrote, and numbers recomputed from them; bad input raises the specific error, writes nothing.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import kickctl
from kickctl.api import UsageError
from kickctl.regimen import RegimenError
from kickctl.runs import RunError
from tests.support.paths import ROOT
from tests.support.processes import trials_bytes

STAND = str(ROOT / "regimens" / "stand-kick.yaml")
#: the analytic stand task at a CI size: 2 episodes of at most 30 trials
SMALL = dict(backend="analytic", seed=17, episodes=2, sets=["budget=30"])


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The SMALL run made by the run engine directly, as kickctl train strung it before the API."""
    from kickctl import training
    from kickctl.executors import InProcess
    from kickctl.regimen import check_against_backend

    out = tmp_path_factory.mktemp("engine")
    plan = training.plan_new(STAND, ["budget=30"], episodes=2, seed=17, backend="analytic")
    spec = training.BackendSpec.of(plan.regimen)
    be = training.build_backend(spec)
    try:
        check_against_backend(plan.resolved, be)
        run = training.create_run(plan.resolved, out=out, name="ref", episodes=2, regimen_file=STAND,
                                  overrides=list(plan.overrides), backend_description=be.describe(), jobs=1)
        with InProcess({spec: be}) as ex:
            result = training.train_run(run, plan.regimen, executor=ex, backend=spec)
    finally:
        be.close()
    assert result.status == "completed"
    return run.path


def test_train_logs_the_engines_trials_bit_for_bit_and_returns_what_it_wrote(tmp_path, reference):
    res = kickctl.train(STAND, out=tmp_path, name="api", **SMALL)
    assert res.run.path == tmp_path / "api" and res.status == "completed"
    for ep in (0, 1):
        assert trials_bytes(res.run.path, ep) == trials_bytes(reference, ep)
        on_disk = json.loads((res.run.path / "episodes" / f"{ep:03d}" / "summary.json").read_text())
        assert res.summaries[ep]["trials_total"] == on_disk["trials_total"] == len(
            trials_bytes(reference, ep).splitlines())
    assert trials_bytes(reference, 0) != trials_bytes(reference, 1)  # the episodes differ: the check can fail
    assert res.summary == json.loads((res.run.path / "summary.json").read_text())
    assert json.loads((res.run.path / "run.json").read_text())["overrides"] == ["budget=30", "seed=17",
                                                                                  "backend=analytic"]


def test_a_stopped_run_resumes_to_the_uninterrupted_log(tmp_path, reference):
    whole = len(trials_bytes(reference, 0).splitlines())
    seen = []

    def progress(kind, key, payload):
        if kind == "trial":
            seen.append(payload["trials"])

    # stopped half way through episode 0 (the flag is polled between trials)
    stopped = kickctl.train(STAND, out=tmp_path, name="s", progress=progress,
                            should_stop=lambda: len(seen) >= whole // 2, **SMALL)
    assert stopped.status == "interrupted"
    logged = len(trials_bytes(stopped.run.path, 0).splitlines())
    assert whole // 2 <= logged < whole and not (stopped.run.path / "episodes" / "001" / "trials.jsonl").exists()
    resumed = kickctl.resume(stopped.run.path)
    assert resumed.status == "completed" and resumed.run.path == stopped.run.path
    for ep in (0, 1):
        assert trials_bytes(resumed.run.path, ep) == trials_bytes(reference, ep)
    assert resumed.run.episode_summary(0)["resumed_after"] == logged
    # a completed run: returned as it is, nothing written
    before = {p: p.read_bytes() for p in resumed.run.path.rglob("*") if p.is_file()}
    again = kickctl.resume(resumed.run.path)
    assert again.extra["already_completed"] and again.status == "completed"
    assert {p: p.read_bytes() for p in resumed.run.path.rglob("*") if p.is_file()} == before


def test_evaluate_returns_the_evaluations_and_curves_it_wrote(tmp_path, reference):
    import shutil

    run = tmp_path / "r"
    shutil.copytree(reference, run)
    ev = kickctl.evaluate(run, conditions=8)
    assert sorted(ev.episodes) == [0, 1] and ev.at is None
    for ep, result in ev.episodes.items():
        # not the regimen's own evaluation: kept beside its evaluation.json, never replacing it (issue 37)
        assert result["file"].startswith("evaluation-random-n8-seed")
        written = json.loads((run / "episodes" / f"{ep:03d}" / result["file"]).read_text())
        assert {k: v for k, v in result.items() if k != "file"} == written and written["n"] == 8
    own = kickctl.evaluate(run)
    # the run's summary gathered the regimen's own
    assert [e["evaluation"]["mean_error"] for e in json.loads((run / "summary.json").read_text())["episodes"]] \
        == [own.episodes[0]["mean_error"], own.episodes[1]["mean_error"]]
    curves = kickctl.evaluate(run, conditions=8, at=[5, 30])
    assert curves.at == [5, 30]  # 30: the budget, so the final model
    for ep, curve in curves.episodes.items():
        assert curve == json.loads((run / "episodes" / f"{ep:03d}" / "curve.json").read_text())
        # the final model's point is the evaluation's (same conditions, same model)
        final = [p for p in curve["points"] if p["final"]]
        assert final and final[-1]["mean_error"] == pytest.approx(ev.episodes[ep]["mean_error"])


def test_compare_rows_recomputed_from_the_summaries(tmp_path, reference):
    other = kickctl.train(STAND, out=tmp_path, name="b", backend="analytic", seed=18, episodes=2,
                          sets=["budget=30"])
    cmp = kickctl.compare(reference, other.run.path)
    assert [r["name"] for r in cmp.rows] == ["ref", "b"] and cmp.sweep is None
    for row, path in zip(cmp.rows, (reference, other.run.path)):
        totals = [json.loads((path / "episodes" / f"{e:03d}" / "summary.json").read_text())["trials_total"]
                  for e in (0, 1)]
        assert row["metrics"]["trials_total"]["median"] == float(np.median(totals))
    assert len(cmp.stats["tests"]) == 1 and {cmp.stats["tests"][0]["a"], cmp.stats["tests"][0]["b"]} == {"ref", "b"}
    assert kickctl.compare([reference, other.run.path]).rows == cmp.rows  # a list, as the CLI passes


def test_sweep_cells_are_the_runs_train_makes(tmp_path, reference):
    res = kickctl.sweep([STAND], grid={"budget": [20, 30]}, episodes=2, seed=17, backend="analytic",
                        out=tmp_path, name="sw", evaluate=False)
    assert res.status == "completed" and res.sweep.path == tmp_path / "sw"
    cells = {c["overrides"]["budget"]: res.sweep.path / c["run"] for c in res.sweep.record["cells"]}
    assert sorted(cells) == [20, 30]
    for ep in (0, 1):  # the budget=30 cell is the reference run (the same regimen, seed and backend)
        assert trials_bytes(cells[30], ep) == trials_bytes(reference, ep)
    short = kickctl.train(STAND, out=tmp_path, name="b20", backend="analytic", seed=17, episodes=2, sets=["budget=20"])
    assert trials_bytes(cells[20], 0) == trials_bytes(short.run.path, 0)
    assert kickctl.compare(res.sweep.path).sweep["keys"] == ["budget"]
    # the sweep's dry run plans the same cells, writing nothing
    plan = kickctl.api.sweep_plan([STAND], grid=["budget=20,30"], episodes=2, seed=17, backend="analytic")
    assert [c["planned_trials"] for c in plan["cells"]] == [40, 60] and plan["seed"] == 17


def test_bad_input_raises_its_error_and_writes_nothing(tmp_path, reference):
    out = tmp_path / "out"
    with pytest.raises(UsageError, match="--backend must be one of"):
        kickctl.train(STAND, backend="nope", out=out)
    with pytest.raises(UsageError, match="--executor must be one of"):
        kickctl.train(STAND, backend="analytic", executor="cluster", out=out)
    with pytest.raises(UsageError, match="hardware backend's"):
        kickctl.train(STAND, backend="analytic", bridge="tcp://127.0.0.1:1", out=out)
    with pytest.raises(RegimenError) as e:
        kickctl.train(STAND, backend="analytic", sets=["budget=-3"], out=out)
    assert any("budget" in str(i) for i in e.value.issues)
    with pytest.raises(RegimenError):
        kickctl.train(tmp_path / "missing.yaml", out=out)
    assert not out.exists()
    with pytest.raises(RunError):
        kickctl.evaluate(tmp_path)
    with pytest.raises(UsageError, match="--at"):
        kickctl.evaluate(reference, at="ten")
    with pytest.raises(RunError):
        kickctl.resume(tmp_path)
    with pytest.raises(UsageError, match="learning curves"):
        kickctl.compare(reference, curves=tmp_path / "c.png")
    with pytest.raises(UsageError, match="missing REGIMEN"):
        kickctl.sweep([], episodes=1)
    assert not (tmp_path / "c.png").exists() and not out.exists()


def test_the_package_serves_the_api_lazily():
    import subprocess
    import sys

    code = ("import sys, kickctl; assert 'kickctl.api' not in sys.modules; "
            "from kickctl import sweeps; "
            "assert sweeps.parse_grid and kickctl.sweep is __import__('kickctl.api').api.sweep; "
            "assert kickctl.train is __import__('kickctl.api').api.train; print(sorted(kickctl.__all__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(sorted(["train", "resume", "evaluate", "sweep", "compare", "LocallyWeightedRegression",
                                      "__version__"]))


def test_lent_backends_train_in_this_process_and_are_closed_for_other_ones():
    from kickctl.executors import InProcess, LocalPool, make_executor

    class Backend:
        closed = 0

        def close(self):
            self.closed += 1

    be, spec = Backend(), ("a spec",)
    lent = {spec: be}
    ex = make_executor("local", jobs=1, lend=lent)
    assert isinstance(ex, InProcess) and ex.backend(spec) is be
    ex.close()
    assert be.closed == 0 and lent == {spec: be}  # still the lender's, to close
    lent = {spec: be}
    assert isinstance(make_executor("local", jobs=2, lend=lent), LocalPool)
    assert be.closed == 1 and lent == {}  # a pool's workers build their own: nothing is held open
