"""Run directories: append-only logs, atomic summaries, locks, crashed runs, names, statistics."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from kickctl.comparison import describe, rank_test
from kickctl.record import TrialRecord
from kickctl.runs import Run, RunError, TrialLog, read_trials, validate_name, write_json_atomic
from kickctl.runs import atomic, lock as run_lock


def _rec(i: int, **kw) -> TrialRecord:
    """A small, valid trial record (stand task shapes: no x0, 5 xf components, 3 h components)."""
    f = dict(trial=i, stage=0, stage_name="all", kind="goal", goal=i, x0=np.zeros(0),
             xf_target=np.array([np.nan] * 3 + [0.1 * i, 0.5]), h=np.array([0.5, i, 0.25]),
             h_stage=np.array([0.5, i, 0.25]), xf=np.array([1.0, 0.0, 2.0, 0.1 * i, math.nan]),
             error=np.float64(0.1 * i), success=np.bool_(i % 2), feasible=True, reason=None, walk=None,
             noise_seed=(1, 2, i), outcome={"feasible": True, "info": {}})
    f.update(kw)
    return TrialRecord(**f)


def _run(tmp_path, name="r", episodes=2) -> Run:
    return Run.create(tmp_path, name, regimen_text="task: stand\n", episodes=episodes,
                      info={"task": "stand", "backend": "analytic", "seed_entropy": 3})


def test_trial_log_appends_one_line_per_record(tmp_path):
    p = tmp_path / "trials.jsonl"
    recs = [_rec(i) for i in range(5)]
    with TrialLog(p) as log:
        for r in recs:
            log.append(r)
            # flushed as it happens: a separate reader sees it at once
            assert len(read_trials(p)) == r.trial + 1
    back = read_trials(p)
    assert back == recs
    line = json.loads(p.read_text().splitlines()[3])
    assert line["h"] == [0.5, 3.0, 0.25] and line["error"] == 0.1 * 3 and line["success"] is True
    assert line["xf"][4] is None and math.isnan(back[3].xf[4])  # NaN is null in the log, NaN again read back
    assert p.read_text().count("\n") == 5


def test_truncated_last_line_is_tolerated_and_cut_on_reopen(tmp_path):
    p = tmp_path / "trials.jsonl"
    with TrialLog(p) as log:
        for i in range(3):
            log.append(_rec(i))
    whole = p.read_bytes()
    with open(p, "ab") as f:
        f.write(b'{"trial": 3, "x0": [1.0, ')  # the writer died here
    assert read_trials(p) == [_rec(0), _rec(1), _rec(2)]
    with TrialLog(p) as log:
        assert log.existing == [_rec(0), _rec(1), _rec(2)]
        assert p.read_bytes() == whole  # the partial line is gone before anything is appended
        log.append(_rec(3))
    assert [r.trial for r in read_trials(p)] == [0, 1, 2, 3]


def test_garbage_line_ends_the_readable_prefix(tmp_path):
    p = tmp_path / "trials.jsonl"
    p.write_text(f'{_rec(0).line()}\nnot json\n{_rec(2).line()}\n')
    assert read_trials(p) == [_rec(0)]


def test_atomic_json_leaves_no_temporary_files(tmp_path):
    p = tmp_path / "summary.json"
    write_json_atomic(p, {"a": np.arange(3), "b": float("inf")})
    write_json_atomic(p, {"a": 2})
    assert json.loads(p.read_text()) == {"a": 2}
    assert sorted(x.name for x in tmp_path.iterdir()) == ["summary.json"]


def test_create_writes_the_layout_and_provenance(tmp_path):
    run = _run(tmp_path, episodes=3)
    assert run.path == tmp_path / "r"
    assert sorted(x.name for x in (run.path / "episodes").iterdir()) == ["000", "001", "002"]
    assert run.regimen_yaml.read_text() == "task: stand\n"
    info = run.info()
    assert info["status"] == "running" and info["seed_entropy"] == 3 and info["episodes"] == 3
    assert set(info["versions"]) >= {"kickctl", "numpy", "scipy", "pybullet"}
    assert info["versions"]["numpy"] == np.__version__
    assert set(info["git"]) == {"commit", "dirty"} and info["host"] and info["start"]


def test_names_are_checked_and_never_reused(tmp_path):
    for bad in ("../x", "a/b", "", ".hidden", "a\\b", "x..y"):
        with pytest.raises(RunError):
            validate_name(bad)
    _run(tmp_path, "same")
    with pytest.raises(RunError, match="already exists"):
        _run(tmp_path, "same")
    fresh = {Run.create(tmp_path, None, regimen_text="", episodes=1, info={}).path for _ in range(20)}
    assert len(fresh) == 20 and all(p.parent == tmp_path for p in fresh)


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_run_whose_process_died_reads_as_crashed(tmp_path):
    run = _run(tmp_path)
    assert run.status() == "running"  # the creating process holds the lock
    run.lock_path.unlink()
    assert run.status() == "crashed"  # running but nobody holds the lock
    run.acquire()
    assert run.status() == "running"
    run.lock_path.write_text(json.dumps({"pid": _dead_pid(), "host": os.uname().nodename}))
    assert run.status() == "crashed"
    run.acquire()  # a dead owner's lock can be taken over
    run.finish("interrupted")
    assert run.status() == "interrupted" and not run.lock_path.exists()
    assert run.info()["end"] is not None


def test_a_live_lock_is_refused(tmp_path):
    run = _run(tmp_path)
    run.release()
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        run.lock_path.write_text(json.dumps({"pid": p.pid, "host": os.uname().nodename}))
        assert run.status() == "running"
        with pytest.raises(RunError, match=f"in use by process {p.pid}"):
            run.acquire()
    finally:
        p.kill()
        p.wait()
    assert run.status() == "crashed"


def test_summary_gathers_episodes_and_evaluations(tmp_path):
    run = _run(tmp_path)
    run.write_episode_summary(0, {"status": "completed", "trials_total": 12})
    run.write_evaluation(0, {"mean_error": 0.1, "median_error": 0.05, "worst_error": 0.4, "success_rate": 0.9,
                             "n": 10, "n_infeasible": 1, "tolerance": 0.1, "conditions": [{}] * 10})
    run.finish("interrupted")
    s = run.write_summary()
    assert s == json.loads(run.summary_json.read_text())
    assert s["status"] == "interrupted"
    assert s["episodes"][0]["trials_total"] == 12 and s["episodes"][0]["evaluation"]["n"] == 10
    assert "conditions" not in s["episodes"][0]["evaluation"]  # the small file stays small
    assert s["episodes"][1]["status"] == "not_started"


def test_describe_matches_direct_computation():
    rng = np.random.default_rng(4)
    v = rng.normal(10, 3, size=17)
    d = describe(list(v) + [None, math.nan])  # missing values are not counted
    assert d["n"] == 17
    assert d["mean"] == pytest.approx(sum(v) / 17)
    assert d["se"] == pytest.approx(math.sqrt(sum((x - d["mean"]) ** 2 for x in v) / 16) / math.sqrt(17))
    s = sorted(v)
    assert d["median"] == pytest.approx(s[8])
    # numpy's linear percentile at 25 %: position 0.25 * 16 = 4 exactly
    assert d["q25"] == pytest.approx(s[4]) and d["q75"] == pytest.approx(s[12])
    assert describe([]) == {"n": 0, "mean": None, "se": None, "median": None, "q25": None, "q75": None, "iqr": None}


def test_rank_test_exact_small_samples():
    # completely separated samples of 3 and 3: U = 0, exact two-sided p = 2 / C(6, 3) = 0.1
    r = rank_test([1, 2, 3], [4, 5, 6])
    assert r["U"] == 0 and r["p"] == pytest.approx(0.1)
    # interleaved 1,4 | 2,3: U = 2 of 4, the middle of the distribution, p = 1
    assert rank_test([1, 4], [2, 3])["p"] == pytest.approx(1.0)
    assert rank_test([], [1, 2])["p"] is None


def test_a_damaged_log_is_refused_and_left_as_it_is(tmp_path):
    p = tmp_path / "trials.jsonl"
    text = f'{_rec(0).line()}\nnot json\n{_rec(2).line()}\n'
    p.write_text(text)
    with pytest.raises(RunError, match="trials.jsonl:2: not a JSON trial record"):
        TrialLog(p)
    assert p.read_text() == text  # the valid record after the damage is still there
    p.write_text('{"trial": 0, "kind": "goal"}\n')  # JSON, but not a trial record: damage too, named
    with pytest.raises(RunError, match=r"trials.jsonl:1: not a trial record \(KeyError: 'stage'\)"):
        TrialLog(p)
    p.write_text(f'{_rec(0).line()}\n{{"tri')  # a torn last line: cut away, appending goes on
    with TrialLog(p) as log:
        assert log.existing == [_rec(0)]
        log.append(_rec(1))
    assert p.read_text() == f'{_rec(0).line()}\n{_rec(1).line()}\n'


# -- taking over a stale lock ----------------------------------------------------------------

@pytest.fixture
def live_pid():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield p.pid
    p.kill()
    p.wait()


def _lock_text(pid: int) -> str:
    return json.dumps({"pid": pid, "host": os.uname().nodename, "since": "then"})


def _crashed(tmp_path) -> Run:
    run = _run(tmp_path)
    run.lock_path.write_text(_lock_text(_dead_pid()))
    assert run.status() == "crashed"
    return run


def test_a_stale_lock_is_taken_over_and_nothing_is_left_behind(tmp_path):
    run = _crashed(tmp_path)
    run.acquire()
    assert run.lock_owner() == (os.getpid(), os.uname().nodename) and run.status() == "running"
    assert sorted(p.name for p in run.path.iterdir()) == ["episodes", "lock", "regimen.yaml", "run.json"]


def test_a_takeover_rechecks_the_lock_and_loses_to_a_process_that_took_it_first(tmp_path, monkeypatch, live_pid):
    # Two processes find the same stale lock. This one judges it stale; before it gets to
    # the takeover, the other one has taken the lock over (simulated here by writing the other
    # process's lock the moment the stale owner is judged dead). The takeover re-reads the lock
    # under the takeover file, so this process must now be refused, and the winner's lock stay.
    run = _crashed(tmp_path)
    dead = run.lock_owner()[0]
    real = run_lock.pid_alive

    def alive(pid):
        if pid == dead and not run.takeover_path.exists():
            run.lock_path.write_text(_lock_text(live_pid))  # the other process's completed takeover
            return False
        return real(pid)

    monkeypatch.setattr(run_lock, "pid_alive", alive)
    with pytest.raises(RunError, match=f"in use by process {live_pid}"):
        run.acquire()
    assert run.lock_owner()[0] == live_pid
    assert not run.takeover_path.exists()


def test_a_takeover_in_progress_makes_the_second_taker_wait_and_be_refused(tmp_path, monkeypatch, live_pid):
    # Another process holds lock.takeover; this one waits. When the other finishes (it now
    # holds the lock, its takeover file gone), this one finds the lock live and is refused.
    run = _crashed(tmp_path)
    run.takeover_path.write_text(_lock_text(live_pid))
    waits = []

    def sleep(seconds):
        waits.append(seconds)
        run.lock_path.write_text(_lock_text(live_pid))
        run.takeover_path.unlink()

    monkeypatch.setattr(run_lock.time, "sleep", sleep)
    with pytest.raises(RunError, match=f"in use by process {live_pid}"):
        run.acquire()
    assert len(waits) == 1 and run.lock_owner()[0] == live_pid and not run.takeover_path.exists()


def test_a_takeover_cut_short_is_reported_not_broken(tmp_path, monkeypatch):
    # A takeover file whose process died mid-takeover: removing it automatically could let two
    # processes in, so the run is refused with the file to remove, and nothing is changed.
    run = _crashed(tmp_path)
    run.takeover_path.write_text(_lock_text(_dead_pid()))
    before = {p.name: p.read_bytes() for p in run.path.iterdir() if p.is_file()}
    monkeypatch.setattr(run_lock, "TAKEOVER_WAIT", 0.05)
    with pytest.raises(RunError, match="takeover was cut short: remove .*lock.takeover"):
        run.acquire()
    assert {p.name: p.read_bytes() for p in run.path.iterdir() if p.is_file()} == before


def test_locking_works_without_hard_links(tmp_path, monkeypatch, live_pid):
    def no_links(src, dst):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(atomic.os, "link", no_links)
    run = _run(tmp_path)  # created and locked through the fallback
    assert run.lock_owner() == (os.getpid(), os.uname().nodename)
    run.release()
    run.lock_path.write_text(_lock_text(live_pid))
    with pytest.raises(RunError, match=f"in use by process {live_pid}"):
        run.acquire()
    assert sorted(p.name for p in run.path.iterdir()) == ["episodes", "lock", "regimen.yaml", "run.json"]


# -- damaged records ---------------------------------------------------------------------------

@pytest.mark.parametrize("text, message", [
    ('{"name": "r", "status": "comp', "cannot read .*run.json"),
    ("[1, 2]", "run.json: expected a JSON object, got list"),
    ('{"status": "completed"}', "run.json: no 'episodes' field"),
    ('{"episodes": 2}', "run.json: no 'status' field"),
    ('{"status": "completed", "episodes": "two"}', "run.json: 'episodes' is 'two', expected a positive integer"),
    ('{"status": "done", "episodes": 2}', "run.json: 'status' is 'done', expected one of running, completed"),
])
def test_a_damaged_run_json_is_refused_when_the_run_is_opened(tmp_path, text, message):
    run = _run(tmp_path)
    run.run_json.write_text(text)
    with pytest.raises(RunError, match=message):
        Run.open(run.path)


def test_check_names_the_first_damaged_episode_file(tmp_path):
    run = _run(tmp_path)
    run.check()
    (run.episode_dir(1) / "summary.json").write_text("{")
    with pytest.raises(RunError, match="cannot read .*episodes/001/summary.json"):
        run.check()
    (run.episode_dir(1) / "summary.json").unlink()
    run.trials_path(0).write_text(f'{_rec(0).line()}\n[]\n{_rec(2).line()}\n')
    with pytest.raises(RunError, match="episodes/000/trials.jsonl:2: not a JSON trial record"):
        run.check()
    with pytest.raises(RunError, match="trials.jsonl:2"):
        run.trials(0)
    run.trials_path(0).unlink()
    run.episode_dir(1).rmdir()
    with pytest.raises(RunError, match="episodes/001 is missing"):
        run.check()
