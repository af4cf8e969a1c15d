"""The kickctl CLI end to end: train -> evaluate -> compare-runs, jobs, kill and resume, replay.

The analytic backend keeps these fast; the PyBullet tests use tiny budgets.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kickctl.runs import Run, read_trials
from tests.support.clirun import cli
from tests.support.paths import DATA, ROOT
from tests.support.processes import kickctl_proc, trials_bytes, wait_for_lines

REGIMENS = ROOT / "regimens"
ROLLING = DATA / "rolling-analytic.yaml"  # the paper's four stages on the analytic backend
STAND = REGIMENS / "stand-kick.yaml"
RECORD_FIELDS = {"trial", "stage", "stage_name", "kind", "goal", "x0", "xf_target", "h", "h_stage", "xf", "error",
                 "success", "feasible", "reason", "walk", "noise_seed", "outcome"}


@pytest.fixture(scope="module")
def rolling_reference(tmp_path_factory):
    """An uninterrupted two-episode run of the four-stage regimen, --jobs 1."""
    out = tmp_path_factory.mktemp("ref")
    res = cli("train", ROLLING, "--out", out, "--name", "ref", "--episodes", 2, "--seed", 11, "--no-figures")
    assert res.exit_code == 0, res.stderr
    return out / "ref"


# -- train -> evaluate -> compare-runs ----------------------------------------------------

def test_train_evaluate_compare_end_to_end_stand(tmp_path, drawn):
    res = cli("train", STAND, "--backend", "analytic", "--out", tmp_path, "--name", "s", "--episodes", 2)
    assert res.exit_code == 0, res.stderr
    run = tmp_path / "s"
    assert f"run      {run}" in res.stdout
    assert f"figure   {run}/figures/goals.png" in res.stdout and f"figure   {run}/figures/errors.png" in res.stdout
    # the figures draw the first episode's log: its goals (x) in training order, its error against trial
    log = read_trials(run / "episodes" / "000" / "trials.jsonl")
    (ax,) = drawn.check(run / "figures" / "goals.png").axes
    goals = [c for c in ax.collections if c.get_label() == "goal"]
    assert len(goals) == 1
    np.testing.assert_array_equal(goals[0].get_offsets(), [r.xf_target[3:5] for r in log if r.kind == "goal"])
    assert [t.get_text() for t in ax.texts] == [str(k + 1) for k in range(sum(r.kind == "goal" for r in log))]
    (ax,) = drawn.check(run / "figures" / "errors.png").axes
    (first,) = [ln for ln in ax.lines if ln.get_label() == "episode 0"]
    np.testing.assert_array_equal(first.get_xdata(), [r.trial for r in log])
    assert ax.get_xlabel() == "trial" and ax.get_yscale() == "log"

    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "completed" and info["seed_entropy"] == 0 and info["episodes"] == 2
    assert info["overrides"] == ["backend=analytic"] and info["end"] is not None
    assert not (run / "lock").exists()
    resolved = (run / "regimen.yaml").read_text()
    assert "backend: analytic" in resolved and "tolerance: 0.05" in resolved

    for ep in range(2):
        recs = read_trials(run / "episodes" / f"{ep:03d}" / "trials.jsonl")
        summary = json.loads((run / "episodes" / f"{ep:03d}" / "summary.json").read_text())
        assert [r.trial for r in recs] == list(range(len(recs)))
        assert all(RECORD_FIELDS <= set(r.to_json()) for r in recs)
        assert {r.kind for r in recs} <= {"demo", "practice", "goal"}
        # every executed trial is counted, demonstrations included, and reported separately too
        assert summary["trials_total"] == len(recs) == sum(summary["trials_by_stage"].values())
        assert summary["demonstrations"] == sum(r.kind == "demo" for r in recs) > 0
        assert summary["status"] in ("completed", "not_converged")
        # converged means the last `prowess` goals succeeded at the first attempt
        if summary["converged"]:
            goals = [r for r in recs if r.kind == "goal"]
            assert all(g.success for g in goals[-5:])
            assert all(r.error < 0.05 for r in goals[-5:])

    res = cli("evaluate", run, "--conditions", 12, "--json")
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    assert [e["episode"] for e in out["episodes"]] == [0, 1]
    for ep in range(2):
        # not the regimen's own evaluation (30 conditions): kept beside its evaluation.json (issue 37)
        path = Path(out["episodes"][ep]["evaluation"])
        assert path.parent == run / "episodes" / f"{ep:03d}" and path.name.startswith("evaluation-random-n12-seed")
        ev = json.loads(path.read_text())
        errs = [k["error"] for k in ev["conditions"]]
        assert ev["n"] == len(errs) == 12
        assert ev["mean_error"] == pytest.approx(sum(errs) / 12)
        assert ev["worst_error"] == max(errs)
        assert ev["success_rate"] == pytest.approx(sum(k["feasible"] and k["error"] < ev["tolerance"]
                                                       for k in ev["conditions"]) / 12)
        assert ev["n_infeasible"] == sum(not k["feasible"] for k in ev["conditions"])
        assert all({"x0", "h", "xf", "target", "error", "success", "feasible"} <= set(k) for k in ev["conditions"])
        # memory frozen: evaluation kicks are not in the training log
        assert all(r.kind != "eval" for r in read_trials(run / "episodes" / f"{ep:03d}" / "trials.jsonl"))
    assert not (run / "episodes" / "000" / "evaluation.json").exists()
    assert cli("evaluate", run).exit_code == 0                      # the regimen's own
    summary = json.loads((run / "summary.json").read_text())
    assert summary["episodes"][0]["evaluation"]["n"] == 30 and summary["episodes"][0]["evaluation"]["mode"] == "random"

    res = cli("compare-runs", run, run, "--json", "--plot", tmp_path / "cmp.png")
    assert res.exit_code == 0, res.stderr
    cmp = json.loads(res.stdout)
    st = cmp["runs"][0]
    totals = [json.loads((run / "episodes" / f"{e:03d}" / "summary.json").read_text())["trials_total"] for e in (0, 1)]
    assert st["metrics"]["trials_total"]["n"] == 2
    assert st["metrics"]["trials_total"]["mean"] == pytest.approx(sum(totals) / 2)
    assert st["metrics"]["trials_total"]["se"] == pytest.approx(abs(totals[0] - totals[1]) / 2)
    assert cmp["tests"][0]["trials_total"]["p"] == pytest.approx(1.0)  # a run against itself
    fig = drawn.check(tmp_path / "cmp.png")
    assert [ax.get_title() for ax in fig.axes][2] == "learning curves"
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["s", "s"]   # the run against itself
    text = cli("compare-runs", run).stdout
    assert "trials to learn" in text and "Mann-Whitney" not in text.split("\n")[0]


def test_train_evaluate_compare_end_to_end_rolling(tmp_path, rolling_reference):
    res = cli("train", DATA / "rolling-analytic.yaml", "--out", tmp_path, "--name", "zb", "--seed", 11,
              "--set", "stages.0.strategy=zero-beat", "--set", "budget=300")
    assert res.exit_code == 0, res.stderr
    zb = tmp_path / "zb"
    recs = read_trials(zb / "episodes" / "000" / "trials.jsonl")
    assert len(recs) <= 300
    assert [r.stage for r in recs] == sorted(r.stage for r in recs)  # stages in order
    for run in (zb, rolling_reference):
        res = cli("evaluate", run, "--conditions", 8, "--grid")
        assert res.exit_code == 0, res.stderr
        assert "mean" in res.stdout and "success" in res.stdout and "grid, n=8" in res.stdout
        assert cli("evaluate", run).exit_code == 0     # the regimen's own, which compare-runs reads (issue 37)
    res = cli("compare-runs", rolling_reference, zb, "--json")
    assert res.exit_code == 0, res.stderr
    cmp = json.loads(res.stdout)
    assert [r["name"] for r in cmp["runs"]] == ["ref", "zb"]
    assert cmp["runs"][0]["metrics"]["mean_error"]["n"] == 2 and cmp["runs"][1]["metrics"]["mean_error"]["n"] == 1
    by_stage = cmp["runs"][0]["trials_by_stage"]
    assert "speed" in by_stage and set(by_stage) <= {"speed", "angle", "height", "width"}
    assert all(d["n"] >= 1 for d in by_stage.values())
    t = cmp["tests"][0]
    assert t["a"] == "ref" and t["b"] == "zb" and 0 <= t["trials_total"]["p"] <= 1


# -- determinism: jobs, kill and resume ------------------------------------------------------

def test_jobs_do_not_change_the_trial_logs(tmp_path, rolling_reference):
    res = cli("train", ROLLING, "--out", tmp_path, "--name", "j2", "--episodes", 2, "--seed", 11, "--jobs", 2,
              "--no-figures")
    assert res.exit_code == 0, res.stderr
    for ep in (0, 1):
        assert trials_bytes(tmp_path / "j2", ep) == trials_bytes(rolling_reference, ep)
    assert trials_bytes(rolling_reference, 0) != trials_bytes(rolling_reference, 1)  # episodes differ


def test_sigkill_mid_stage_then_resume_gives_the_uninterrupted_log(tmp_path, rolling_reference):
    proc = kickctl_proc("train", ROLLING, "--out", tmp_path, "--name", "k", "--episodes", 2, "--seed", 11,
                        "--no-figures")
    log = tmp_path / "k" / "episodes" / "000" / "trials.jsonl"
    wait_for_lines(log, 120, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    run = Run.open(tmp_path / "k")
    assert run.info()["status"] == "running"
    assert run.status() == "crashed"  # the process is gone without a final status
    killed_at = len(read_trials(log))
    ref = read_trials(rolling_reference / "episodes" / "000" / "trials.jsonl")
    assert 120 <= killed_at < len(ref)
    # killed mid-stage: the reference run goes on in the same stage after the last logged trial
    assert ref[killed_at].stage == ref[killed_at - 1].stage
    # a crashed run lists as crashed in compare-runs as well
    assert json.loads(cli("compare-runs", tmp_path / "k", "--json").stdout)["runs"][0]["status"] == "crashed"

    res = cli("train", "--resume", tmp_path / "k", "--no-figures")
    assert res.exit_code == 0, res.stderr
    for ep in (0, 1):
        assert trials_bytes(tmp_path / "k", ep) == trials_bytes(rolling_reference, ep)
    info = run.info()
    assert info["status"] == "completed" and info["resumed"][0]["was"] == "crashed"
    s = json.loads((tmp_path / "k" / "episodes" / "000" / "summary.json").read_text())
    assert s["resumed_after"] == killed_at


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_marks_interrupted_exit_130_and_resume_completes(tmp_path, rolling_reference, sig):
    proc = kickctl_proc("train", ROLLING, "--out", tmp_path, "--name", "t", "--episodes", 2, "--seed", 11,
                        "--jobs", 2, "--no-figures")
    wait_for_lines(tmp_path / "t" / "episodes" / "000" / "trials.jsonl", 80, proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    run = Run.open(tmp_path / "t")
    assert run.status() == "interrupted"
    assert f"kickctl train --resume {tmp_path / 't'}" in out
    eps = [run.episode_summary(i) for i in (0, 1)]
    assert "interrupted" in {e["status"] for e in eps}
    res = cli("train", "--resume", tmp_path / "t", "--no-figures")
    assert res.exit_code == 0, res.stderr
    for ep in (0, 1):
        assert trials_bytes(tmp_path / "t", ep) == trials_bytes(rolling_reference, ep)
    res = cli("train", "--resume", tmp_path / "t")
    assert res.exit_code == 0 and "already completed" in res.stdout


def test_resume_of_a_log_that_does_not_match_fails_with_exit_1(tmp_path):
    res = cli("train", STAND, "--backend", "analytic", "--out", tmp_path, "--name", "m", "--no-figures")
    assert res.exit_code == 0
    log = tmp_path / "m" / "episodes" / "000" / "trials.jsonl"
    recs = read_trials(log)[:6]
    recs[5].h[0] += 1e-3  # not the trial the seed re-derives
    log.write_text("".join(r.line() + "\n" for r in recs))
    (tmp_path / "m" / "episodes" / "000" / "summary.json").unlink()
    Run.open(tmp_path / "m").update_info(status="interrupted")
    res = cli("train", "--resume", tmp_path / "m", "--no-figures")
    assert res.exit_code == 1
    assert "do not match the regimen" in res.stdout
    assert Run.open(tmp_path / "m").status() == "failed"


# -- bad usage and bad input: exit 2 before any trial ---------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["train", DATA / "bad-demo-h-length.yaml"], "demonstrations[0].h: h must have"),
    (["train", DATA / "bad-stage-h-name.yaml"], "bad-stage-h-name.yaml:6:14 stages[0].h[1]: the analytic backend has "
                                                "no h component 'lofty'"),
    (["train", DATA / "bad-negative-tolerance.yaml"], "stages[0].tolerance: must be > 0 (got -0.1)"),
    (["train", STAND, "--backend", "analytic", "--name", "../x"], "invalid run name '../x'"),
    (["train", STAND, "--backend", "analytic", "--name", "a/b"], "invalid run name 'a/b'"),
    (["train", STAND, "--backend", "analytic", "--name", ".."], "invalid run name '..'"),
    (["train", STAND, "--backend", "analytic", "--name", "x..y"], "invalid run name 'x..y'"),
    (["train", STAND, "--backend", "analytic", "--dry-run"], "--dry-run needs a backend with a safety envelope"),
    (["train"], "missing REGIMEN"),
    (["train", STAND, "--backend", "analytic", "--set", "stages.9.tolerance=0.2"],
     "--set stages.9.tolerance: no item 9"),
    (["train", "--resume", "{out}/none"], "no run directory at"),
])
def test_bad_input_exits_2_and_runs_nothing(tmp_path, args, message):
    args = [str(a).replace("{out}", str(tmp_path)) for a in args]
    res = cli(*args, "--out", tmp_path / "runs")
    assert res.exit_code == 2
    assert message in res.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


# -- faults and bad input at the run layer: one line naming the run, exit 2, the run untouched -----

def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` and its bytes (new, removed or changed files all show)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def refused(res, *names) -> str:
    """The one error line of a refused command (exit 2, no traceback), checked to name ``names``."""
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    for name in names:
        assert str(name) in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory):
    """A finished one-episode stand run on the analytic backend (tests copy it before damaging it)."""
    out = tmp_path_factory.mktemp("stand")
    res = cli("train", STAND, "--backend", "analytic", "--out", out, "--name", "s", "--no-figures")
    assert res.exit_code == 0, res.stderr
    return out / "s"


def copy_run(stand_run, tmp_path, name="r") -> Path:
    return Path(shutil.copytree(stand_run, tmp_path / name))


def as_crashed(run: Path) -> None:
    """Make a run read as crashed: run.json says running, its lock names a process that is gone."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    info = json.loads((run / "run.json").read_text())
    info.update(status="running", end=None)
    (run / "run.json").write_text(json.dumps(info))
    (run / "lock").write_text(json.dumps({"pid": p.pid, "host": os.uname().nodename}))
    (run / "episodes" / "000" / "summary.json").unlink()


def test_train_into_an_out_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "afile"
    f.write_bytes(b"not a folder")
    for out in (f, f / "sub"):
        res = cli("train", STAND, "--backend", "analytic", "--out", out, "--no-figures")
        refused(res, f)
    assert snapshot(tmp_path) == {"afile": b"not a folder"}


RUN_COMMANDS = [["evaluate", "{run}"], ["compare-runs", "{run}"], ["replay", "{run}", "--trial", "0"],
                ["train", "--resume", "{run}"]]


def _args(command, run):
    return [str(a).replace("{run}", str(run)) for a in command]


@pytest.mark.parametrize("command", RUN_COMMANDS, ids=lambda c: c[0] + ("-resume" if "--resume" in c else ""))
@pytest.mark.parametrize("damage, message", [
    (lambda t: t[:100], "cannot read"),
    (lambda t: "[1, 2]", "expected a JSON object, got list"),
    (lambda t: json.dumps({k: v for k, v in json.loads(t).items() if k != "episodes"}), "no 'episodes' field"),
    (lambda t: json.dumps({k: v for k, v in json.loads(t).items() if k != "status"}), "no 'status' field"),
    (lambda t: json.dumps({**json.loads(t), "episodes": "1"}), "'episodes' is '1', expected a positive integer"),
], ids=["truncated", "not-an-object", "no-episodes", "no-status", "episodes-not-a-number"])
def test_a_damaged_run_json_is_refused_and_the_run_left_as_it_is(stand_run, tmp_path, command, damage, message):
    run = copy_run(stand_run, tmp_path)
    (run / "run.json").write_text(damage((run / "run.json").read_text()))
    before = snapshot(run)
    line = refused(cli(*_args(command, run)), run / "run.json")
    assert message in line
    assert snapshot(run) == before


@pytest.mark.parametrize("command", RUN_COMMANDS, ids=lambda c: c[0] + ("-resume" if "--resume" in c else ""))
def test_a_folder_that_is_not_a_run_is_refused(stand_run, tmp_path, command):
    run = copy_run(stand_run, tmp_path)
    (run / "run.json").unlink()  # everything else of a run is there
    before = snapshot(run)
    refused(cli(*_args(command, run)), run, "is not a run directory")
    assert snapshot(run) == before


def test_resume_without_a_seed_entropy_is_refused(stand_run, tmp_path):
    run = copy_run(stand_run, tmp_path)
    as_crashed(run)
    info = json.loads((run / "run.json").read_text())
    del info["seed_entropy"]
    (run / "run.json").write_text(json.dumps(info))
    before = snapshot(run)
    refused(cli("train", "--resume", run, "--no-figures"), run / "run.json", "'seed_entropy' is None")
    assert snapshot(run) == before


@pytest.mark.parametrize("command", [["evaluate", "{run}"], ["replay", "{run}", "--trial", "0"],
                                     ["train", "--resume", "{run}", "--no-figures"]],
                         ids=["evaluate", "replay", "train-resume"])
def test_a_trial_log_damaged_mid_file_is_refused_and_left_as_it_is(stand_run, tmp_path, command):
    run = copy_run(stand_run, tmp_path)
    as_crashed(run)  # so that --resume has something to do
    log = run / "episodes" / "000" / "trials.jsonl"
    lines = log.read_bytes().splitlines(keepends=True)
    log.write_bytes(b"".join(lines[:3] + [b'{"trial": 3, "x0": [\n'] + lines[4:]))
    before = snapshot(run)
    refused(cli(*_args(command, run)), f"{log}:4: not a JSON trial record")
    assert snapshot(run) == before


def test_two_resumes_of_one_crashed_run_at_once_let_exactly_one_through(tmp_path, rolling_reference):
    # Kill a run early, then start two resumes of it together: both find the crashed run's stale
    # lock; exactly one takes it over and finishes the run (its logs are the uninterrupted run's),
    # the other is refused, naming the winner, and changes nothing.
    proc = kickctl_proc("train", ROLLING, "--out", tmp_path, "--name", "k", "--episodes", 2, "--seed", 11,
                        "--no-figures")
    wait_for_lines(tmp_path / "k" / "episodes" / "000" / "trials.jsonl", 1, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert Run.open(tmp_path / "k").status() == "crashed"
    procs = [kickctl_proc("train", "--resume", tmp_path / "k", "--no-figures") for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], [o[1] for o in outs]
    winner, loser = (0, 1) if procs[0].returncode == 0 else (1, 0)
    err = outs[loser][1].strip().splitlines()
    assert err[-1] == f"error: run {tmp_path / 'k'} is in use by process {procs[winner].pid} on {os.uname().nodename}"
    assert "Traceback" not in outs[loser][1]
    info = Run.open(tmp_path / "k").info()
    assert info["status"] == "completed" and len(info["resumed"]) == 1 and info["pid"] == procs[winner].pid
    for ep in (0, 1):
        assert trials_bytes(tmp_path / "k", ep) == trials_bytes(rolling_reference, ep)
    assert not (tmp_path / "k" / "lock").exists() and not (tmp_path / "k" / "lock.takeover").exists()


def test_bad_backend_option_is_usage_error(tmp_path):
    res = cli("train", STAND, "--backend", "warp", "--out", tmp_path)
    assert res.exit_code == 2
    assert "--backend must be one of pybullet, analytic, hardware (got 'warp')" in res.stderr


def test_resume_refuses_changes(tmp_path):
    res = cli("train", STAND, "--backend", "analytic", "--out", tmp_path, "--name", "r", "--no-figures")
    assert res.exit_code == 0
    res = cli("train", "--resume", tmp_path / "r", "--set", "budget=5")
    assert res.exit_code == 2 and "--set cannot change a run being resumed" in res.stderr
    res = cli("train", "--resume", tmp_path / "r", "--seed", "0")  # 0 is a seed too
    assert res.exit_code == 2 and "--seed cannot change a run being resumed" in res.stderr
    res = cli("train", "--resume", tmp_path / "r")
    assert res.exit_code == 0 and "already completed" in res.stdout


# -- replay --------------------------------------------------------------------------------------

def test_replay_of_logged_analytic_trials_is_identical(tmp_path):
    res = cli("train", STAND, "--backend", "analytic", "--out", tmp_path, "--name", "p", "--no-figures")
    assert res.exit_code == 0
    recs = read_trials(tmp_path / "p" / "episodes" / "000" / "trials.jsonl")
    for t in (0, len(recs) // 2, len(recs) - 1):
        res = cli("replay", tmp_path / "p", "--trial", t, "--json")
        assert res.exit_code == 0, res.stderr
        out = json.loads(res.stdout)
        assert out["identical"] is True and out["logged"] == recs[t].outcome == out["replayed"]
    res = cli("replay", tmp_path / "p", "--trial", 0)
    assert res.exit_code == 0 and "identical: yes" in res.stdout
    res = cli("replay", tmp_path / "p", "--trial", 10_000)
    assert res.exit_code == 2 and f"has trials 0..{len(recs) - 1}" in res.stderr
    res = cli("replay", tmp_path / "p", "--trial", 0, "--render", tmp_path / "x.gif")
    assert res.exit_code == 2 and "the analytic backend cannot render" in res.stderr


def test_replay_detects_a_changed_log(tmp_path):
    res = cli("train", STAND, "--backend", "analytic", "--out", tmp_path, "--name", "q", "--no-figures")
    assert res.exit_code == 0
    log = tmp_path / "q" / "episodes" / "000" / "trials.jsonl"
    recs = read_trials(log)
    recs[2].outcome["crossing"][0] += 1e-9
    log.write_text("".join(r.line() + "\n" for r in recs))
    res = cli("replay", tmp_path / "q", "--trial", 2, "--json")
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    assert out["identical"] is False and out["differences"] == ["crossing[0]"]


# -- PyBullet ----------------------------------------------------------------------------------

def _pybullet_ready() -> bool:
    try:
        from kickctl.backends import make_backend

        make_backend("pybullet", "stand").close()
        return True
    except Exception:
        return False


pybullet_only = pytest.mark.skipif(not _pybullet_ready(), reason="the PyBullet backend is not available yet")


@pybullet_only
def test_pybullet_train_evaluate_compare_and_replay(tmp_path):
    res = cli("train", STAND, "--out", tmp_path, "--name", "pb", "--set", "budget=40")
    assert res.exit_code == 0, res.stderr
    run = tmp_path / "pb"
    recs = read_trials(run / "episodes" / "000" / "trials.jsonl")
    assert 0 < len(recs) <= 40
    assert json.loads((run / "run.json").read_text())["backend"] == "pybullet"
    res = cli("evaluate", run, "--conditions", 4, "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["episodes"][0]["n"] == 4
    res = cli("compare-runs", run, "--json")
    assert res.exit_code == 0
    # replay of logged PyBullet trials is bit-identical, in a fresh backend
    for t in sorted({0, len(recs) // 2, len(recs) - 1}):
        res = cli("replay", run, "--trial", t, "--json")
        assert res.exit_code == 0, res.stdout
        out = json.loads(res.stdout)
        assert out["identical"] is True and out["replayed"] == recs[t].outcome
    gif = tmp_path / "kick.gif"
    res = cli("replay", run, "--trial", len(recs) - 1, "--render", gif)
    assert res.exit_code == 0, res.stderr
    assert f"render {gif}" in res.stdout
    from PIL import Image

    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 5


# -- progress display ------------------------------------------------------------------------------

def test_plain_progress_lines_at_stage_changes_and_every_n_trials(capsys):
    from kickctl.cli import Reporter

    rep = Reporter([0, 1], budget=100, tty=False, every=10)
    for t in range(1, 26):
        rep.update(0, "speed" if t <= 12 else "angle", t, 0.5 / t)
    rep.finished(0, {"status": "completed", "trials_total": 25, "demonstrations": 5})
    rep.close()
    out, err = capsys.readouterr()
    assert out == ""  # progress never goes to stdout
    assert err.splitlines() == [
        "episode 000: stage speed, 1 trial, last error 0.5",
        "episode 000: stage speed, 10 trials, last error 0.05",
        "episode 000: stage angle, 13 trials, last error 0.0385",
        "episode 000: stage angle, 20 trials, last error 0.025",
        "episode 000: completed, 25 trials (5 demonstrations)",
    ]


def test_validate_show_prints_the_resolved_regimen():
    res = cli("validate", REGIMENS / "zero-beat.yaml", "--show", "--set", "budget=123")
    assert res.exit_code == 0, res.stderr
    import yaml

    data = yaml.safe_load(res.stdout)
    assert data["budget"] == 123 and "extends" not in data
    assert [s["strategy"] for s in data["stages"]] == ["zero-beat"] * 4
    assert data["stages"][0]["name"] == "speed"  # inherited from paper-4stage.yaml


def test_evaluate_a_crashed_run_warns_and_uses_its_trials(tmp_path):
    res = cli("train", STAND, "--backend", "analytic", "--out", tmp_path, "--name", "c", "--no-figures")
    assert res.exit_code == 0
    Run.open(tmp_path / "c").update_info(status="running")  # as if the process had died
    res = cli("evaluate", tmp_path / "c", "--conditions", 3, "--json")
    assert res.exit_code == 0, res.stderr
    assert "warning: run" in res.stderr and "is crashed" in res.stderr
    assert json.loads(res.stdout)["episodes"][0]["n"] == 3


@pybullet_only
def test_pybullet_logs_do_not_depend_on_jobs(tmp_path):
    for j in (1, 2):
        res = cli("train", STAND, "--out", tmp_path, "--name", f"j{j}", "--episodes", 2, "--jobs", j,
                  "--set", "budget=30", "--no-figures")
        assert res.exit_code == 0, res.stderr
    for ep in (0, 1):
        assert trials_bytes(tmp_path / "j1", ep) == trials_bytes(tmp_path / "j2", ep)
        assert len(read_trials(tmp_path / "j1" / "episodes" / f"{ep:03d}" / "trials.jsonl")) > 5


def test_bridge_bad_input_exits_2_with_one_line(tmp_path):
    token = tmp_path / "token"
    token.write_text("x" * 20)
    token.chmod(0o644)
    cases = [
        ((), "only the emulated cell ships with kickctl"),
        (("--emulate", "--port", 70000), "--port must be between 0 and 65535 (got 70000)"),
        (("--emulate", "--port", -1), "--port must be between 0 and 65535 (got -1)"),
        (("--emulate", "--fault", "boom=1"), "unknown fault 'boom'"),
        (("--emulate", "--host", "192.0.2.7"), "without a token"),
        (("--emulate", "--token-file", tmp_path / "missing"), "cannot read token file"),
        (("--emulate", "--token-file", token), "readable by others"),
        (("--emulate", "--port", 0, "--record", tmp_path / "no" / "such" / "cell.jsonl"), "cannot write the journal"),
    ]
    for args, message in cases:
        res = cli("bridge", *args)
        assert res.exit_code == 2, (args, res.output)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("kickctl bridge: ") and message in lines[0], (args, lines)


@pybullet_only
def test_bridge_exits_1_when_the_cell_crashes():
    """A crash-after fault ends the bridge without replying: a failure (exit 1), not an undocumented code."""
    from kickctl.backends.hardware.client import BridgeClient

    proc = kickctl_proc("bridge", "--emulate", "--port", 0, "--no-tracker-noise", "--fault", "crash-after=1")
    try:
        line = ""
        while "listening on" not in line:
            line = proc.stderr.readline()
            assert line, "the bridge ended before it listened"
        address = line.split("listening on ")[1].split()[0]
        client = BridgeClient(address, timeout=5.0, give_up_after=1.0)
        home = np.asarray(client.status()["q"], float)
        with pytest.raises((ConnectionError, TimeoutError)):
            client.execute("crash-1", np.arange(100) / 1000.0, np.tile(home, (100, 1)), duration=0.1)
        client.close()
        assert proc.wait(timeout=30) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(33)
