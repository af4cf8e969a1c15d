"""``kickctl train --init-from RUN``: re-learning on another run's model after the goal moved.

Truths used: the other run's model rebuilt on its own (its kick is where an initialised episode
starts), the executed kick as the sum of the base at the achieved outcome and the stored
correction, byte-identical logs (resume, jobs), and the run's record of what it carried.
"""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest

from kickctl.backends import make_backend
from kickctl.evaluation import carried_of, rebuild_model
from kickctl.regimen import load_regimen
from kickctl.runs import Run, read_trials
from kickctl.tasks import task_of
from tests.support.carried import check_a_cut_episode_resumes_to_the_same_log, check_evaluation_records_what_was_carried
from tests.support.clirun import cli
from tests.support.paths import ROOT

STAND = ROOT / "regimens" / "stand-kick.yaml"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A stand run at 3 m (2 episodes) and one initialised from it at 3.6 m (3 episodes)."""
    out = tmp_path_factory.mktemp("init")
    res = cli("train", STAND, "--backend", "analytic", "--episodes", 2, "--seed", 4, "--out", out, "--name", "src",
              "--no-figures")
    assert res.exit_code == 0, res.stderr
    res = cli("train", STAND, "--backend", "analytic", "--episodes", 3, "--seed", 5, "--set", "goal.distance=3.6",
              "--init-from", out / "src", "--out", out, "--name", "moved", "--no-figures")
    assert res.exit_code == 0, res.stderr
    assert f"initialised from {out / 'src'}" in res.stderr
    return out / "src", out / "moved"


def test_carried_trials_are_recorded_in_run_json_and_not_counted(runs):
    src, moved = runs
    init = Run.open(moved).info()["init_from"]
    assert init["run"] == str(src) and init["task"] == "stand" and init["goal"]["distance"] == 3.0
    # episode i starts from the other run's episode i, or its episode 0
    assert [(e["episode"], e["from_episode"]) for e in init["episodes"]] == [(0, 0), (1, 1), (2, 0)]
    for e in init["episodes"]:
        log = (src / "episodes" / f"{e['from_episode']:03d}" / "trials.jsonl").read_bytes()
        copy = Run(moved).carried_trials_path(e["episode"]).read_bytes()
        assert copy == log and e["sha256"] == hashlib.sha256(log).hexdigest()
        assert e["trials"] == len(read_trials(src / "episodes" / f"{e['from_episode']:03d}" / "trials.jsonl"))
    assert Run(moved).carried_regimen_yaml.read_text() == (src / "regimen.yaml").read_text()
    for i in range(3):
        own = read_trials(moved / "episodes" / f"{i:03d}" / "trials.jsonl")
        summary = json.loads((moved / "episodes" / f"{i:03d}" / "summary.json").read_text())
        assert summary["trials_total"] == len(own) and own[0].trial == 0
        # no demonstrations of its own: the other run's kicks are where it starts
        assert summary["demonstrations"] == 0 and own[0].kind == "goal"


def test_an_initialised_episode_starts_from_the_other_runs_kick(runs):
    src, moved = runs
    reg_src = load_regimen(src / "regimen.yaml")
    reg = load_regimen(moved / "regimen.yaml")
    with make_backend("analytic", task_of(reg)) as be:
        for i, j in ((0, 0), (1, 1), (2, 0)):
            other = rebuild_model(reg_src, task_of(reg_src), be.h_space,
                                  read_trials(src / "episodes" / f"{j:03d}" / "trials.jsonl"))
            first = read_trials(moved / "episodes" / f"{i:03d}" / "trials.jsonl")[0]
            target = np.array([np.nan if v is None else v for v in first.xf_target])
            assert first.h == pytest.approx(other.predict(first.x0, target).tolist(), abs=0)
            assert first.h_stage.tolist() == [0.0] * be.h_space.dim
            assert np.array_equal(first.aim, first.xf_target, equal_nan=True)


def test_each_trial_is_the_prior_aimed_where_it_says_and_stores_that_aim_against_the_point_reached(runs):
    _, moved = runs
    run = Run(moved)
    reg = load_regimen(moved / "regimen.yaml")
    with make_backend("analytic", task_of(reg)) as be:
        prior = carried_of(run, 1).model(be.h_space)
        model = rebuild_model(reg, task_of(reg), be.h_space, run.trials(1), prior=prior)
        idx = model.plans[0].xf_idx
        mem = model.stack.memories[0]
        feasible = [r for r in run.trials(1) if r.feasible]
        assert len(mem) == len(feasible) > 5
        for row, rec in enumerate(feasible):
            aim = np.array(rec.aim, float)
            # the kick is the other run's model aimed there, exactly
            assert rec.h.tolist() == be.h_space.clip(prior.predict(rec.x0, aim)).tolist()
            # and the memory maps the point reached to the offset of where it was aimed
            assert np.array_equal(mem._h[row], aim[idx] - np.array(rec.xf, float)[idx])
            assert np.array_equal(mem.input(row), np.array(rec.xf, float)[idx])


def test_evaluation_and_resume_rebuild_the_model_with_what_was_carried(runs, tmp_path):
    src, moved = runs
    check_evaluation_records_what_was_carried(src, moved)
    # cut episode 1 short and resume: the log ends up byte for byte as before
    check_a_cut_episode_resumes_to_the_same_log(moved, tmp_path / "copy")
    # and workers of a pool build the same model from what the job carries
    res = cli("train", STAND, "--backend", "analytic", "--episodes", 3, "--seed", 5, "--set", "goal.distance=3.6",
              "--init-from", src, "--out", tmp_path, "--name", "j2", "--jobs", 2, "--no-figures")
    assert res.exit_code == 0, res.stderr
    for i in range(3):
        assert Run(tmp_path / "j2").trials_path(i).read_bytes() == Run(moved).trials_path(i).read_bytes()


def test_a_run_of_another_task_or_h_space_or_not_finished_is_refused(runs, tmp_path):
    src, moved = runs
    rolling = ROOT / "regimens" / "one-stage-improved.yaml"

    def refused(*args, message):
        res = cli("train", *args, "--out", tmp_path / "out", "--no-figures")
        assert res.exit_code == 2 and message in res.stderr, res.stderr
        assert res.stderr.count("\n") == 1
        assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())

    refused(rolling, "--backend", "analytic", "--init-from", src,
            message="that run learned task 'stand', this regimen's is 'rolling'")
    pytest.importorskip("pybullet")
    refused(STAND, "--init-from", src, message="that run's h space (analytic backend: impact_height, swing_speed, "
                                               "yaw, loft) is not this run's (pybullet backend: yaw, loft, speed, "
                                               "duration)")
    refused(STAND, "--backend", "analytic", "--init-from", moved, message="that run was itself initialised")
    refused(STAND, "--backend", "analytic", "--init-from", tmp_path / "nothing", message="no run directory at")
    running = tmp_path / "running"
    shutil.copytree(src, running)
    Run(running).update_info(status="running")  # no lock, no process: it reads as crashed
    refused(STAND, "--backend", "analytic", "--init-from", running, message="the run is crashed")
    res = cli("train", "--resume", moved, "--init-from", src)
    assert res.exit_code == 2 and "--init-from cannot change a run being resumed" in res.stderr


def test_a_spread_goal_regimen_re_learns_on_its_prior_from_an_empty_correction_memory(tmp_path):
    # spread goals and the directed walk ask the stage's memory, which is empty until the first
    # feasible trial on the prior
    rolling = ROOT / "regimens" / "one-stage-improved.yaml"
    res = cli("train", rolling, "--backend", "analytic", "--seed", 2, "--set", "budget=150", "--out", tmp_path,
              "--name", "nine", "--no-figures")
    assert res.exit_code == 0, res.stderr
    res = cli("train", rolling, "--backend", "analytic", "--seed", 2, "--set", "budget=60", "--set",
              "goal.distance=11", "--init-from", tmp_path / "nine", "--out", tmp_path, "--name", "eleven",
              "--no-figures")
    assert res.exit_code == 0, res.stderr
    summary = json.loads((tmp_path / "eleven" / "episodes" / "000" / "summary.json").read_text())
    assert summary["status"] in ("completed", "not_converged") and summary["trials_total"] > 0
    assert read_trials(tmp_path / "eleven" / "episodes" / "000" / "trials.jsonl")[0].kind == "goal"


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(4)
