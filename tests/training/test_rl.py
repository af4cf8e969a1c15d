"""The deep-RL and evolution-strategy peers (issue 34 item 3): ``learner: {kind: sb3 | cmaes}`` in the
same episodes, logs, run directories and evaluations as every learner (kickctl/training/rl.py).

Small: a few hundred kicks on the analytic backend, SB3 with small networks (the mechanics, not the
defaults' learning, are under test here; the study runs the defaults).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")
pytest.importorskip("stable_baselines3")
pytest.importorskip("cma")

from kickctl.backends import make_backend  # noqa: E402
from kickctl.evaluation import evaluate_model  # noqa: E402
from kickctl.learning.learners import check_available  # noqa: E402
from kickctl.regimen import RegimenError, load_regimen  # noqa: E402
from kickctl.tasks import task_of  # noqa: E402
from kickctl.training.episode import train_episode  # noqa: E402
from kickctl.learning.peer_policy import peer_model, policy_checkpoints  # noqa: E402

#: small agents of every kind (networks of 32 x 32, short warm-ups; PPO updates every 40 kicks)
SMALL = {
    "sac": "{kind: sb3, algo: sac, net_arch: [32, 32], batch_size: 32, learning_starts: 20, state_every: 30}",
    "td3": "{kind: sb3, algo: td3, net_arch: [32, 32], batch_size: 32, learning_starts: 20, train_freq: 2, "
           "state_every: 30}",
    "ppo": "{kind: sb3, algo: ppo, net_arch: [32, 32], batch_size: 20, n_steps: 40, n_epochs: 2, state_every: 30}",
    "cmaes": "{kind: cmaes, kicks_per_candidate: 3, state_every: 30}",
}
KINDS = list(SMALL)
REGIMEN = {"sac": "one-stage-sac.yaml", "td3": "one-stage-td3.yaml", "ppo": "one-stage-ppo.yaml",
           "cmaes": "one-stage-cmaes.yaml"}


def _regimen(kind: str, budget: int, extra=()):
    return load_regimen(f"regimens/{REGIMEN[kind]}", ["backend=analytic", f"budget={budget}",
                                                      f"learner={SMALL[kind]}", *extra])


def _train(reg, folder: Path, seed=7, **kw):
    backend = make_backend("analytic", task_of(reg))
    records = []
    result = train_episode(reg, backend, np.random.SeedSequence(seed), on_trial=records.append,
                           episode_dir=folder, **kw)
    return result, records, backend


def _lines(records):
    return [r.line() for r in records]


def _policy_actions(reg, backend, folder, trials, obs):
    model = peer_model(reg, task_of(reg), backend.h_space, folder, trials)
    return model.policy_at, model.act(obs)


OBS = np.random.default_rng(0).uniform(-1, 1, (16, 4)).astype(np.float32)


@pytest.mark.parametrize("kind", KINDS)
def test_each_peer_logs_one_rollout_per_kick_and_reproduces_bit_for_bit(kind, tmp_path):
    reg = _regimen(kind, 90)
    result, records, backend = _train(reg, tmp_path / "a")
    assert result.status == "completed" and result.trials_total == 90 == len(records)
    assert [r.trial for r in records] == list(range(90)) and {r.kind for r in records} == {"rollout"}
    codec_low, codec_high = backend.h_space.low, backend.h_space.high
    for r in records:   # the context and the executed h; h inside the box; outcome is the backend's
        assert r.x0.shape == (2,) and np.isfinite(r.xf_target[task_of(reg).xf_index(("y", "z"))]).all()
        assert np.all(r.h >= codec_low) and np.all(r.h <= codec_high) and np.array_equal(r.h, r.h_stage)
        again = backend.trial(r.x0, r.h, np.random.default_rng(list(r.noise_seed)))
        assert np.array_equal(np.nan_to_num(again.xf, nan=-1), np.nan_to_num(r.xf, nan=-1))
    # the contexts are drawn over the stage's conditions (speed and angle over their ranges)
    X0 = np.array([r.x0 for r in records])
    assert X0[:, 0].min() < 1.5 and X0[:, 0].max() > 3.5
    _, again, _ = _train(reg, tmp_path / "b")
    assert _lines(again) == _lines(records)
    ca, cb = policy_checkpoints(tmp_path / "a"), policy_checkpoints(tmp_path / "b")
    assert list(ca) == list(cb) and 0 in ca and 90 in ca
    for t in ca:
        assert np.array_equal(_policy_actions(reg, backend, tmp_path / "a", t, OBS)[1],
                              _policy_actions(reg, backend, tmp_path / "b", t, OBS)[1])
    _, other, _ = _train(reg, tmp_path / "c", seed=8)
    assert _lines(other) != _lines(records)


@pytest.mark.parametrize("kind", KINDS)
def test_the_model_after_t_trials_is_the_agent_trained_for_t(kind, tmp_path):
    # the checkpoint at t of a longer run is the final policy of a run of budget t (the agent after
    # t kicks does not depend on what comes later), and evaluate --at t kicks with it
    long, short = _regimen(kind, 90), _regimen(kind, 50)
    _, records, backend = _train(long, tmp_path / "long")
    _, short_records, _ = _train(short, tmp_path / "short")
    assert _lines(short_records) == _lines(records[:50])
    at, actions = _policy_actions(long, backend, tmp_path / "long", 50, OBS)
    final_at, final = _policy_actions(short, backend, tmp_path / "short", None, OBS)
    assert final_at == 50 and np.array_equal(actions, final)
    # PPO's policy changes every 40 kicks only: its checkpoint for 50 is the one after 40
    assert at == (40 if kind == "ppo" else 50)
    # between checkpoints: the latest at or below t, which says which
    assert _policy_actions(long, backend, tmp_path / "long", 70, OBS)[0] == at
    task = task_of(long)
    ev_at = evaluate_model(peer_model(long, task, backend.h_space, tmp_path / "long", 50), backend)
    ev_final = evaluate_model(peer_model(short, task, backend.h_space, tmp_path / "short"), backend)
    assert ev_at["mean_error"] == ev_final["mean_error"]


@pytest.mark.parametrize("kind", ["sac", "td3", "ppo"])
def test_sb3_learns_in_chunks_as_in_one_learn_call(kind, tmp_path, monkeypatch):
    # the checkpoints cut SB3's learn() into chunks of whole update periods: the same kicks as one call
    import kickctl.training.rl as rl

    reg = _regimen(kind, 90)
    _, chunked, _ = _train(reg, tmp_path / "chunked")
    monkeypatch.setattr(rl, "POLICY_SCHEDULE", ())
    _, whole, _ = _train(_regimen(kind, 90, ["learner.state_every=1000"]), tmp_path / "whole")
    assert sorted(policy_checkpoints(tmp_path / "whole")) == [0, 90]
    assert _lines(whole) == _lines(chunked)


@pytest.mark.parametrize("kind", KINDS)
def test_a_stopped_episode_resumes_with_no_trial_lost(kind, tmp_path):
    reg = _regimen(kind, 90)
    _, whole, _ = _train(reg, tmp_path / "whole")
    for stop_after, keep_state in ((47, True), (47, False), (10, True)):
        folder = tmp_path / f"stopped-{stop_after}-{keep_state}"
        records: list = []
        backend = make_backend("analytic", task_of(reg))
        result = train_episode(reg, backend, np.random.SeedSequence(7), on_trial=records.append, episode_dir=folder,
                               should_stop=lambda: len(records) >= stop_after)
        assert result.status == "interrupted" and len(records) == stop_after
        if not keep_state:
            (folder / "agent.pkl").unlink(missing_ok=True)   # no full state: every logged trial is replayed
        else:
            assert (folder / "agent.pkl").exists() == (stop_after > 30)
        more: list = []
        result = train_episode(reg, backend, np.random.SeedSequence(7), on_trial=more.append, episode_dir=folder,
                               replay=records)
        assert result.status == "completed"
        assert _lines(records + more) == _lines(whole)   # none lost, none twice, the same as uninterrupted
        for t in policy_checkpoints(tmp_path / "whole"):
            assert np.array_equal(_policy_actions(reg, backend, folder, t, OBS)[1],
                                  _policy_actions(reg, backend, tmp_path / "whole", t, OBS)[1])


@pytest.mark.parametrize("kind", ["sac", "cmaes"])
def test_a_stopped_run_resumes_through_its_run_directory(kind, tmp_path):
    import kickctl

    sets = ["budget=90", f"learner={SMALL[kind]}"]
    whole = kickctl.train(f"regimens/{REGIMEN[kind]}", backend="analytic", sets=sets, out=tmp_path, name="whole")
    started = []

    def stop():   # after 47 logged trials, as a signal would
        log = Path(started[0].path) / "episodes" / "000" / "trials.jsonl"
        return log.exists() and log.read_text().count("\n") >= 47

    cut = kickctl.train(f"regimens/{REGIMEN[kind]}", backend="analytic", sets=sets, out=tmp_path, name="cut",
                        should_stop=stop, on_start=lambda run, _: started.append(run))
    assert cut.status == "interrupted"
    assert (tmp_path / "cut" / "episodes" / "000" / "trials.jsonl").read_text().count("\n") == 47
    assert kickctl.resume(tmp_path / "cut").status == "completed"
    a, b = (tmp_path / n / "episodes" / "000" for n in ("whole", "cut"))
    assert (a / "trials.jsonl").read_text() == (b / "trials.jsonl").read_text()
    assert whole.status == "completed" and sorted(policy_checkpoints(a)) == sorted(policy_checkpoints(b))


def test_a_resumed_episode_refuses_a_log_it_does_not_reproduce(tmp_path):
    from kickctl.record import ReplayMismatch, TrialRecord

    reg = _regimen("cmaes", 40)
    _, records, backend = _train(reg, tmp_path / "a")
    d = records[5].to_json()
    d["h"] = [v + 0.01 * (hi - lo) for v, lo, hi in zip(d["h"], backend.h_space.low, backend.h_space.high)]
    bad = records[:5] + [TrialRecord.from_json(d)] + records[6:20]
    with pytest.raises(ReplayMismatch, match="trial 5"):
        train_episode(reg, backend, np.random.SeedSequence(7), episode_dir=tmp_path / "b", replay=bad)


def test_cmaes_improves_its_policy_on_the_stand_task():
    # the initial policy (the backend's nominal kick for every goal point) against the one after 600
    # kicks, both measured by the evaluation, over five seeds
    reg = load_regimen("regimens/stand-kick-noisy-cmaes.yaml",
                       ["backend=analytic", "backend_options={}", "budget=600",
                        "learner={kind: cmaes, kicks_per_candidate: 4}"])
    task = task_of(reg)
    backend = make_backend("analytic", task)
    import tempfile

    for seed in range(5):
        folder = Path(tempfile.mkdtemp())
        train_episode(reg, backend, np.random.SeedSequence(seed), episode_dir=folder)
        before = evaluate_model(peer_model(reg, task, backend.h_space, folder, 0), backend)["mean_error"]
        after = evaluate_model(peer_model(reg, task, backend.h_space, folder), backend)["mean_error"]
        assert after < 0.75 * before, (seed, before, after)


# ---------------------------------------------------------------------------
# the command line: runs, evaluate --at, --jobs, bad specs, the extra
# ---------------------------------------------------------------------------

def _cli(args):
    from typer.testing import CliRunner

    from kickctl.cli import app

    return CliRunner().invoke(app, args)


def test_a_run_is_evaluated_and_its_curves_drawn_from_its_checkpoints(tmp_path):
    args = ["train", "regimens/one-stage-cmaes.yaml", "--backend", "analytic", "--set", "budget=60",
            "--set", f"learner={SMALL['cmaes']}", "--out", str(tmp_path), "--no-figures"]
    assert _cli(args + ["--name", "one"]).exit_code == 0
    assert (tmp_path / "one" / "episodes" / "000" / "trials.jsonl").read_text().count("\n") == 60
    res = _cli(["evaluate", str(tmp_path / "one"), "--at", "10,30,60"])
    assert res.exit_code == 0, res.output
    assert "30: " in res.output and "(policy of 25)" in res.output
    curve = json.loads((tmp_path / "one" / "episodes" / "000" / "curve.json").read_text())
    assert [p["policy_at"] for p in curve["points"]] == [10, 25, 60] and curve["points"][-1]["final"]
    assert _cli(["evaluate", str(tmp_path / "one")]).exit_code == 0
    ev = json.loads((tmp_path / "one" / "episodes" / "000" / "evaluation.json").read_text())
    assert ev["policy_at"] == 60 and ev["mean_error"] == curve["points"][-1]["mean_error"]


def test_an_sb3_run_is_the_same_whatever_jobs(tmp_path):
    args = ["train", "regimens/one-stage-sac.yaml", "--backend", "analytic", "--set", "budget=30",
            "--set", f"learner={SMALL['sac']}", "--episodes", "2", "--out", str(tmp_path), "--no-figures"]
    assert _cli(args + ["--name", "one"]).exit_code == 0
    assert _cli(args + ["--name", "two", "--jobs", "2"]).exit_code == 0
    for ep in ("000", "001"):
        a = (tmp_path / "one" / "episodes" / ep / "trials.jsonl").read_text()
        assert a == (tmp_path / "two" / "episodes" / ep / "trials.jsonl").read_text() and a.count("\n") == 30
        assert (tmp_path / "one" / "episodes" / ep / "policies" / "t000030.zip").exists()
    assert (tmp_path / "one" / "episodes" / "000" / "trials.jsonl").read_text() != \
        (tmp_path / "one" / "episodes" / "001" / "trials.jsonl").read_text()


@pytest.mark.parametrize("cmd, flags, says", [
    ("train", ["--executor", "ray"], "use --executor local (any --jobs), not ray"),
    ("sweep", ["--executor", "ray"], "use --executor local (any --jobs), not ray"),
    ("train", ["--init-from", "runs/none"], "--init-from does not apply"),
])
def test_what_a_peer_cannot_do_is_refused_before_anything_is_made(tmp_path, cmd, flags, says):
    extra = ["--grid", "budget=20,30", "--episodes", "1"] if cmd == "sweep" else ["--no-figures"]
    res = _cli([cmd, "regimens/one-stage-cmaes.yaml", "--backend", "analytic", *extra, *flags,
                "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.stderr.strip().splitlines() if not ln.startswith("pybullet build")]
    assert len(lines) == 1 and says in lines[0], res.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("sets, says", [
    ("learner={kind: sb3, algo: sac, n_steps: 10}", "n_steps: is an option of ppo, not of algo 'sac'"),
    ("learner={kind: sb3, algo: dqn}", "learner.algo"),
    ("learner={kind: sb3, algo: ppo, buffer_size: 10}", "buffer_size: is an option of sac and td3"),
    ("learner={kind: sb3, algo: td3, batch_size: 0}", "learner.batch_size"),
    ("learner={kind: cmaes, popsize: 1}", "learner.popsize"),
    ("learner={kind: cmaes, sigma: 1}", "learner.sigma"),
])
def test_a_bad_peer_spec_is_one_line_exit_2(sets, says):
    res = _cli(["validate", "regimens/one-stage-sac.yaml", "--set", sets])
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.strip().splitlines() if not ln.startswith("pybullet build")]
    assert len(lines) == 1 and says in lines[0], res.stderr


def test_a_peer_learns_the_whole_task_in_one_stage():
    with pytest.raises(RegimenError, match="learns the whole task in one stage"):
        load_regimen("regimens/paper-4stage.yaml", ["learner={kind: cmaes}"])


def test_without_the_rl_extra_the_peers_are_refused_naming_it(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)   # import fails as if not installed
    with pytest.raises(ImportError, match=r"the 'rl' extra of kickctl.*pip install 'kickctl\[rl\]'"):
        check_available(load_regimen("regimens/one-stage-sac.yaml"))
    check_available(load_regimen("regimens/one-stage-gp.yaml"))
    res = _cli(["train", "regimens/stand-kick-noisy-sac.yaml", "--backend", "analytic", "--out", str(tmp_path),
                "--no-figures"])
    assert res.exit_code == 2 and not list(tmp_path.iterdir())   # a missing extra is bad set-up
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith("error: learner 'sb3' needs Stable-Baselines3") and "'rl' extra" in line


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(25)
