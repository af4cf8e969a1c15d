"""The model kept with the run (issue 36, item 4): each hyper-parameter refit logged with its trial.

A Gaussian-process learner's refits (their log hyper-parameters) go into the trial record of the trial
that led to them (trial record version 2: ``model``); a model rebuilt from a log's prefix takes them
instead of optimising again, and is the live model after that many trials bit for bit. Optimisations
are counted by wrapping the optimiser (no timing here: benchmarks/bench_evaluate.py times it).
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import signal

import numpy as np
import pytest

from tests.support.clirun import cli
from tests.support.processes import kickctl_proc, trials_bytes, wait_for_lines

from kickctl.backends import make_backend
from kickctl.evaluation import anytime_models, evaluation_conditions, rebuild_model
from kickctl.learning.gp import _scheduled, refit_sizes
from kickctl.learning.gp.likelihood import REFITS
from kickctl.record import (TRIAL_RECORD_VERSION, ReplayComparator, ReplayMismatch, TrialRecord,
                            read_back)
from kickctl.regimen import load_regimen
from kickctl.runs import Run, read_log, read_trials
from kickctl.tasks import task_of
from kickctl.training.episode import train_episode
from tests.support.paths import DATA, ROOT

GP = ROOT / "regimens" / "one-stage-gp.yaml"
SETS = ["backend=analytic", "stages.0.prowess=1000"]  # prowess out of reach: every episode runs its budget
CLI_SETS = ["--backend", "analytic", "--set", "stages.0.prowess=1000"]


@pytest.fixture
def optimisations(monkeypatch):
    """The hyper-parameter optimisations run from here on (one entry per GP optimised), the cache emptied."""
    calls = []
    real = _scheduled.optimise_lml
    monkeypatch.setattr(_scheduled, "optimise_lml", lambda *a, **k: calls.append(a[0].shape[0]) or real(*a, **k))
    REFITS.clear()
    return calls


def _train(budget: int, replay=(), check=None):
    reg = load_regimen(GP, SETS + [f"budget={budget}"])
    be = make_backend(reg.backend, reg.task, **reg.backend_options)
    records = []
    res = train_episode(reg, be, np.random.SeedSequence(5), on_trial=records.append, replay=replay,
                        replay_check=check)
    return reg, be, res, read_back(records)


@pytest.fixture(scope="module")
def episode():
    """A 40-trial GP forward episode on the analytic backend, and its log as read back."""
    return _train(40)


def _strip(records):
    """The records as a version-1 log has them: no refits."""
    return [dataclasses.replace(r, model=None) for r in records]


def _predictions(model, reg, n=12):
    return [model.predict(x0, {"y": float(g[0]), "z": float(g[1])})
            for x0, g in evaluation_conditions(task_of(reg), n, "random", 17)]


def test_the_format_moves_and_a_version_1_log_still_reads():
    assert TRIAL_RECORD_VERSION == 2
    # a GP episode recorded before the version moved (the golden case analytic-one-stage-gp as it was recorded
    # then, kept here when the case was re-recorded for issue 36's default regimen)
    with gzip.open(DATA / "logs" / "gp-episode-v1.json.gz", "rt") as f:
        rec = json.load(f)
    assert rec["trial_record_version"] == 1
    lines = rec["episodes"][0]["lines"]
    for version in (1, 2):  # as the run's own version says, and as today's (a resumed old run)
        records = [TrialRecord.from_json(json.loads(line), version=version) for line in lines]
        assert all(r.model is None for r in records) and [r.line() for r in records] == lines
    with pytest.raises(ValueError, match="version 3 is not known"):
        TrialRecord.from_json(json.loads(lines[0]), version=3)
    bad = dict(json.loads(lines[0]), model=[{"stage": 0, "n": 8}])
    with pytest.raises(ValueError, match="not a trial record.*stage, n, theta"):
        TrialRecord.from_json(bad)


def test_each_refit_is_logged_with_the_trial_that_made_its_data_size(episode):
    reg, be, res, records = episode
    logged = [(r.trial, e["stage"], e["n"]) for r in records if r.model for e in r.model]
    memory = res.model.stack.memories[0]
    assert [n for _, _, n in logged] == refit_sizes(len(memory)) and {s for _, s, _ in logged} == {0}
    for t, _, n in logged:  # trial t's experience is the n-th of the memory
        assert records[t].feasible and sum(r.feasible for r in records[:t + 1]) == n
    # the last refit logged is the one the final model's kernels have
    gp = res.model.stack.learners[0].model._gp
    last = next(r for r in reversed(records) if r.model).model[-1]
    assert gp.fitted_at == last["n"]
    assert [np.array(t).tobytes() for t in last["theta"]] == [np.asarray(t, float).tobytes() for t in gp.thetas]


def test_the_model_rebuilt_from_a_prefix_is_the_live_one_bit_for_bit_without_optimising(episode, optimisations):
    reg, be, res, records = episode
    t = 25
    _, _, live, prefix = _train(t)
    assert [r.line() for r in prefix] == [r.line() for r in records[:t]]
    for trials, model in ((t, live.model), (None, res.model)):
        optimisations.clear()
        REFITS.clear()
        rebuilt = rebuild_model(reg, task_of(reg), be.h_space, records, trials=trials)
        got = _predictions(rebuilt, reg)
        assert optimisations == []
        assert [h.tobytes() for h in got] == [h.tobytes() for h in _predictions(model, reg)]
        # a log without the refits (version 1) optimises them again, to the same model (this machine)
        again = rebuild_model(reg, task_of(reg), be.h_space, _strip(records), trials=trials)
        assert [h.tobytes() for h in _predictions(again, reg)] == [h.tobytes() for h in got]
        assert len(optimisations) == 2 * len(refit_sizes(len(rebuilt.stack.memories[0])))  # two outputs each
    # anytime curves' models too
    optimisations.clear()
    REFITS.clear()
    for t_, model, _ in anytime_models(reg, task_of(reg), be.h_space, records, [t, 40]):
        want = live.model if t_ == t else res.model
        assert [h.tobytes() for h in _predictions(model, reg)] == [h.tobytes() for h in _predictions(want, reg)]
    assert optimisations == []


def test_evaluate_and_its_curve_rebuild_the_model_without_optimising(tmp_path, optimisations):
    res = cli("train", GP, *CLI_SETS, "--set", "budget=30", "--seed", 3, "--out", tmp_path, "--name", "gp",
              "--no-figures")
    assert res.exit_code == 0, res.output
    run = Run.open(tmp_path / "gp")
    assert run.record_version() == TRIAL_RECORD_VERSION
    optimisations.clear()
    REFITS.clear()
    res = cli("evaluate", tmp_path / "gp", "--json")
    assert res.exit_code == 0, res.output
    kept = run.evaluation(0)
    res = cli("evaluate", tmp_path / "gp", "--at", "10,20,30", "--json")
    assert res.exit_code == 0, res.output
    assert optimisations == []
    assert run.curve(0)["points"][-1]["mean_error"] == kept["mean_error"]
    # the same run logged as version 1 (no refits): evaluated as before, optimising, to the same numbers
    log = run.trials_path(0)
    log.write_text("".join(dataclasses.replace(r, model=None).line() + "\n" for r in run.trials(0)))
    run.update_info(trial_record_version=1)
    REFITS.clear()
    assert cli("evaluate", tmp_path / "gp", "--json").exit_code == 0
    assert len(optimisations) > 0
    old = run.evaluation(0)
    assert [c["h"] for c in old["conditions"]] == [c["h"] for c in kept["conditions"]]
    assert old["mean_error"] == kept["mean_error"]


def test_a_killed_gp_run_resumes_to_the_uninterrupted_log(tmp_path):
    args = ["train", GP, *CLI_SETS, "--set", "budget=45", "--seed", 4, "--out", tmp_path, "--no-figures"]
    assert cli(*args, "--name", "ref").exit_code == 0
    ref = read_trials(tmp_path / "ref" / "episodes" / "000" / "trials.jsonl")
    assert sum(r.model is not None for r in ref) >= 5
    proc = kickctl_proc(*args, "--name", "k")
    log = tmp_path / "k" / "episodes" / "000" / "trials.jsonl"
    wait_for_lines(log, 20, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = len(read_trials(log))   # (the log's other lines are goals found out of reach: no trials)
    assert 20 <= log.read_bytes().count(b"\n") and killed_at < len(ref)
    res = cli("train", "--resume", tmp_path / "k", "--no-figures")
    assert res.exit_code == 0, res.output
    assert trials_bytes(tmp_path / "k") == trials_bytes(tmp_path / "ref")
    # a run logged in version 1, killed: resumed in today's format, its older lines read as they are
    old = Run.open(tmp_path / "k")
    entries, kept = read_log(tmp_path / "ref" / "episodes" / "000" / "trials.jsonl"), []
    for e in entries:   # the first killed_at trials, and the goals found out of reach between them, as they were
        if isinstance(e, TrialRecord):
            if e.trial >= killed_at:
                break
            e = dataclasses.replace(e, model=None)
        kept.append(e.line())
    old.trials_path(0).write_text("".join(line + "\n" for line in kept))
    old.update_info(status="running", trial_record_version=1)
    (old.episode_dir(0) / "summary.json").unlink()
    res = cli("train", "--resume", tmp_path / "k", "--no-figures")
    assert res.exit_code == 0, res.output
    again = old.trials(0)
    assert old.record_version() == TRIAL_RECORD_VERSION and old.info()["resumed"][-1]["trial_record_version"] == 1
    assert [r.line() for r in again[killed_at:]] == [r.line() for r in ref[killed_at:]]
    assert [r.line() for r in again[:killed_at]] == [r.line() for r in _strip(ref[:killed_at])]


def test_a_replay_takes_the_logged_refits_and_checks_them_when_asked(episode, optimisations):
    reg, be, res, records = episode
    cmp = ReplayComparator.of(task_of(reg), be.h_space)
    optimisations.clear()
    _, _, again, new = _train(40, replay=records)
    assert new == [] and again.trials_total == 40 and optimisations == []  # nothing optimised again
    _train(40, replay=records, check=dataclasses.replace(cmp, models=True))
    assert len(optimisations) > 0  # each refit optimised again, and found the logged one
    # the refit at 28 moved in the log: the replay that checks names it; the one that does not uses it,
    # and the kicks after it are no longer the logged ones
    at = next(r.trial for r in records if r.model and r.model[0]["n"] == 28)
    theta = [list(t) for t in records[at].model[0]["theta"]]
    j = 1 + int(np.argmin(theta[0][1:-1]))   # the shortest length scale: the one the kicks move with most
    theta[0][j] += 1e-3
    moved = list(records)
    moved[at] = dataclasses.replace(records[at], model=({**records[at].model[0], "theta": theta},))
    with pytest.raises(ReplayMismatch, match=rf"logged trial {at}: model\[stage 0, n 28\]\.theta\[0\]\[{j}\]"):
        _train(40, replay=moved, check=dataclasses.replace(cmp, models=True))
    with pytest.raises(ReplayMismatch, match=r"logged trial \d+: (h|h_stage|xf)\["):
        _train(40, replay=moved, check=cmp)


@pytest.mark.parametrize("d", [1, 2, 5])
def test_kernel_values_are_scikit_learns_bit_for_bit(d):
    # the models no longer import scikit-learn to read a kernel; what they read is what its kernel holds
    from kickctl.learning.gp.kernel import initial_kernel, kernel_values, log_bounds

    def sklearn_values(k):
        return (float(k.k1.k1.constant_value), np.broadcast_to(np.asarray(k.k1.k2.length_scale, float), (d,)),
                float(k.k2.noise_level))

    lo, hi = log_bounds(d)
    rng = np.random.default_rng(d)
    for theta in [rng.uniform(lo, hi) for _ in range(20)] + [None]:
        k = initial_kernel(d) if theta is None else initial_kernel(d).clone_with_theta(theta)
        c, length, noise = kernel_values(theta, d)
        want = sklearn_values(k)
        assert (c, noise) == (want[0], want[2]) and length.tobytes() == np.ascontiguousarray(want[1]).tobytes()


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(7)
