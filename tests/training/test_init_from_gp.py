"""``--init-from`` with a first stage learned by a Gaussian process: the carried trials become
experiences of another world in the model (a source input, fitted by the likelihood).

Truths used: a model fitted by hand on the carried trials (the first kick of an initialised
episode is its solve), functions whose two worlds are known to agree or to differ (the fitted
source length scale, and whose data the prediction follows), the refit schedule's definition,
and byte-identical logs (resume, jobs) with the run's record of what it carried.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from kickctl.backends import make_backend
from kickctl.evaluation import carried_of, rebuild_model
from kickctl.learning import gp
from kickctl.learning.stages import CarriedExperiences, StageStack, make_plans
from kickctl.regimen import load_regimen
from kickctl.runs import Run, read_trials
from kickctl.tasks import task_of
from tests.support.carried import check_a_cut_episode_resumes_to_the_same_log, check_evaluation_records_what_was_carried
from tests.support.clirun import cli
from tests.support.paths import ROOT

STAND = ROOT / "regimens" / "stand-kick.yaml"
GP = ("--set", "learner={kind: gp-forward, starts: 4, variance_weight: 1.0}")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A stand run at 3 m (GP forward, 2 episodes) and one initialised from it at 3.6 m (3 episodes)."""
    out = tmp_path_factory.mktemp("init-gp")
    res = cli("train", STAND, "--backend", "analytic", *GP, "--episodes", 2, "--seed", 4, "--out", out,
              "--name", "src", "--no-figures")
    assert res.exit_code == 0, res.stderr
    res = cli("train", STAND, "--backend", "analytic", *GP, "--episodes", 3, "--seed", 5,
              "--set", "goal.distance=3.6", "--init-from", out / "src", "--out", out, "--name", "moved",
              "--no-figures")
    assert res.exit_code == 0, res.stderr
    return out / "src", out / "moved"


# -- the refit schedule ------------------------------------------------------

@pytest.mark.parametrize("n, carried", [(0, 0), (7, 0), (60, 0), (5, 5), (40, 3), (40, 20), (300, 100), (12, 30)])
def test_carried_refit_sizes_are_the_carried_schedule_then_every_early_own_experience(n, carried):
    sizes = gp.carried_refit_sizes(n, carried)
    # brute force from the definition
    own = []
    s = 1
    while carried + s <= n:
        own.append(carried + s)
        s = max(s + 1, math.ceil(1.25 * s))
    first = gp.refit_sizes(min(n, carried))
    if carried and n >= carried and carried not in first:
        first.append(carried)
    assert sizes == (gp.refit_sizes(n) if carried == 0 else first + own)
    assert sizes == sorted(set(sizes)) and all(1 <= x <= n for x in sizes)
    if carried and n >= carried + 5:  # the hyper-parameters are refitted after each of the first five own ones
        assert set(range(carried + 1, carried + 6)) <= set(sizes)


# -- the model: two worlds ---------------------------------------------------

def _f(x0, h):
    return np.sin(3 * h[:, 0]) + 0.5 * x0[:, 0]


def _worlds(shift: float, n_own: int, n_src: int = 40, seed: int = 0):
    """A model of 40 carried experiences of y = sin(3 h) + x0 / 2 and ``n_own`` of the own world, that
    function plus ``shift``; also the model of the own ones alone, and 200 test inputs."""
    rng = np.random.default_rng(seed)
    x0s, hs, x0o, ho = rng.random((n_src, 1)), rng.random((n_src, 1)), rng.random((n_own, 1)), rng.random((n_own, 1))
    X0 = np.concatenate([np.c_[x0s, np.full(n_src, gp.SOURCE_FLAG)], np.c_[x0o, np.zeros(n_own)]])
    Y = np.concatenate([_f(x0s, hs), _f(x0o, ho) + shift])[:, None]
    both = gp.GPForward(seed=1).fit(X0, np.concatenate([hs, ho]), Y, carried=n_src)
    alone = gp.GPForward(seed=1).fit(x0o, ho, (_f(x0o, ho) + shift)[:, None])
    return both, alone, rng.random((200, 1)), rng.random((200, 1))


def test_where_the_worlds_agree_the_carried_experiences_count_as_the_own_worlds():
    both, alone, x0, h = _worlds(shift=0.0, n_own=6)
    length = both.kernels[0].k1.k2.length_scale[1]  # the source input's
    assert math.exp(-gp.SOURCE_FLAG**2 / (2 * length**2)) > 0.99  # outcomes correlated across the worlds
    # six own experiences alone cannot know sin(3h) over [0, 1]; with the forty carried ones it is learned
    err = np.abs(both.predict_many(np.c_[x0, np.zeros(len(x0))], h)[0][:, 0] - _f(x0, h)).mean()
    err_alone = np.abs(alone.predict_many(x0, h)[0][:, 0] - _f(x0, h)).mean()
    assert err < 0.02 and err < err_alone / 5


def test_where_the_worlds_differ_the_prediction_follows_the_own_world():
    both, _, x0, h = _worlds(shift=0.8, n_own=12)
    mean = both.predict_many(np.c_[x0, np.zeros(len(x0))], h)[0][:, 0]
    # an offset the source does not have: the prediction is the own world's, not the carried one's
    assert np.abs(mean - (_f(x0, h) + 0.8)).mean() < 0.1 < 0.8 - 0.1 < np.abs(mean - _f(x0, h)).mean()
    source = both.predict_many(np.c_[x0, np.full(len(x0), gp.SOURCE_FLAG)], h)[0][:, 0]
    assert np.abs(source - _f(x0, h)).mean() < 0.05  # asked at the source flag, it is still the carried world


# -- episodes ----------------------------------------------------------------

def test_an_initialised_gp_episode_runs_no_demonstrations_and_records_what_it_carried(runs):
    src, moved = runs
    init = Run.open(moved).info()["init_from"]
    assert [(e["episode"], e["from_episode"]) for e in init["episodes"]] == [(0, 0), (1, 1), (2, 0)]
    for i in range(3):
        own = read_trials(moved / "episodes" / f"{i:03d}" / "trials.jsonl")
        summary = json.loads((moved / "episodes" / f"{i:03d}" / "summary.json").read_text())
        assert summary["demonstrations"] == 0 and own[0].kind == "goal" and own[0].aim is None
        assert summary["trials_total"] == len(own)


def test_the_first_kick_is_the_solve_of_a_model_fitted_by_hand_on_the_carried_trials(runs):
    src, moved = runs
    reg = load_regimen(moved / "regimen.yaml")
    task = task_of(reg)
    with make_backend("analytic", task) as be:
        hs = be.h_space
        for i, j in ((0, 0), (1, 1), (2, 0)):
            carried = [r for r in read_trials(src / "episodes" / f"{j:03d}" / "trials.jsonl") if r.feasible]
            first = read_trials(moved / "episodes" / f"{i:03d}" / "trials.jsonl")[0]
            plan = make_plans(reg, task)[0]
            U = np.array([plan.input_of(r.x0, r.xf) for r in carried])
            low, high = np.asarray(hs.low, float), np.asarray(hs.high, float)
            n = plan.n_x0
            X0 = np.c_[U[:, :n] / plan.scale[:n], np.full(len(U), gp.SOURCE_FLAG)]
            H = (np.array([r.h for r in carried]) - low) / (high - low)
            spec = reg.learner_for(reg.stages[0])
            model = gp.GPForward(**spec.gp_options(), seed=0).fit(X0, H, U[:, n:], carried=len(U))
            u = plan.input_of(first.x0, first.xf_target)
            h, _ = model.solve(np.r_[u[:n] / plan.scale[:n], gp.SOURCE_FLAG], u[n:], np.zeros(hs.dim),
                               np.ones(hs.dim), rng=np.random.default_rng([0, 0]), starts=spec.starts,
                               data_starts=spec.data_starts, variance_weight=spec.variance_weight)
            assert first.h == pytest.approx(hs.clip(low + h * (high - low)).tolist(), abs=1e-12)


def test_evaluation_resume_and_jobs_rebuild_the_gp_model_with_what_was_carried(runs, tmp_path):
    src, moved = runs
    check_evaluation_records_what_was_carried(src, moved)
    # the model rebuilt from the log and what was carried is the model the episode learned: it asks the
    # kick the log executed next, trial after trial
    run = Run(moved)
    reg = load_regimen(moved / "regimen.yaml")
    task = task_of(reg)
    with make_backend("analytic", task) as be:
        records = run.trials(0)
        prior = carried_of(run, 0).prior(reg, be.h_space)
        assert isinstance(prior, CarriedExperiences)
        checked = 0
        for t, rec in enumerate(records):
            if rec.kind == "goal" and not rec.walk:  # a fresh goal's kick is the model's prediction
                model = rebuild_model(reg, task, be.h_space, records, trials=t, prior=prior)
                target = np.array([np.nan if v is None else v for v in rec.xf_target])
                assert rec.h == pytest.approx(model.predict(rec.x0, target).tolist(), abs=1e-12)
                checked += 1
        assert checked >= 3
    # cut episode 1 short and resume: the log ends up byte for byte as before
    check_a_cut_episode_resumes_to_the_same_log(moved, tmp_path / "copy", keep=2)
    res = cli("train", STAND, "--backend", "analytic", *GP, "--episodes", 2, "--seed", 5,
              "--set", "goal.distance=3.6", "--init-from", src, "--out", tmp_path, "--name", "j2", "--jobs", 2,
              "--no-figures")
    assert res.exit_code == 0, res.stderr
    for i in range(2):
        assert Run(tmp_path / "j2").trials_path(i).read_bytes() == Run(moved).trials_path(i).read_bytes()


def test_a_gp_inverse_first_stage_also_starts_from_the_carried_trials(runs, tmp_path):
    src, _ = runs
    res = cli("train", STAND, "--backend", "analytic", "--set", "learner={kind: gp-inverse}", "--set", "budget=20",
              "--seed", 5, "--init-from", src, "--out", tmp_path, "--name", "inv", "--no-figures")
    assert res.exit_code == 0, res.stderr
    own = read_trials(tmp_path / "inv" / "episodes" / "000" / "trials.jsonl")
    assert own[0].kind == "goal" and len(own) >= 1
    res = cli("evaluate", tmp_path / "inv", "--json")
    assert res.exit_code == 0, res.stderr


def test_a_first_stage_that_cannot_take_carried_trials_is_refused(runs, tmp_path):
    # (the library call the CLI makes, which turns its RunError into one line and exit 2 as for every refusal
    # of tests/training/test_init_from.py; here without importing BoTorch)
    from kickctl.regimen import resolve_regimen
    from kickctl.runs import RunError
    from kickctl.training import prepare_init

    src, _ = runs
    res = resolve_regimen(STAND, ["backend=analytic", "learner={kind: botorch}"])
    with make_backend("analytic", task_of(res.regimen)) as be, pytest.raises(RunError) as e:
        prepare_init(src, res, be, episodes=1)
    assert "learns by botorch, which cannot start from another run" in str(e.value)
    assert "gp-forward, gp-inverse" in str(e.value)


def test_a_stack_refuses_carried_trials_none_of_which_is_its_first_stages(runs):
    reg = load_regimen(STAND)
    reg = reg.model_copy(update={"learner": load_regimen(ROOT / "regimens" / "stand-kick-noisy-gp.yaml").learner})
    task = task_of(reg)
    with make_backend("analytic", task) as be:
        none = CarriedExperiences.of([r for r in read_trials(runs[0] / "episodes" / "000" / "trials.jsonl")
                                      if not r.feasible])
        with pytest.raises(ValueError, match="none of the carried trials is an experience of stage"):
            StageStack(make_plans(reg, task), be.h_space, none)


def test_a_reports_initialised_run_is_made_then_reused_and_another_regimen_is_refused(runs, tmp_path):
    from kickctl.study import Cell, FingerprintMismatch, run_initialised

    src, _ = runs
    cell = Cell(str(STAND), (("backend", "analytic"), ("learner", GP[1].split("=", 1)[1]), ("budget", "30")), "i")
    run = run_initialised(tmp_path, "i", cell, source=src, seed=5, episodes=2)
    assert run.status() == "completed" and all(run.evaluation(i) is not None for i in range(2))
    before = {p: p.read_bytes() for p in sorted((tmp_path / "i").rglob("*.jsonl"))}
    assert run_initialised(tmp_path, "i", cell, source=src, seed=5, episodes=2).path == run.path
    assert {p: p.read_bytes() for p in sorted((tmp_path / "i").rglob("*.jsonl"))} == before  # reused as it was
    other = Cell(cell.regimen, cell.overrides[:-1] + (("budget", "31"),), "i")
    with pytest.raises(FingerprintMismatch, match="budget"):
        run_initialised(tmp_path, "i", other, source=src, seed=5, episodes=2)
    assert {p: p.read_bytes() for p in sorted((tmp_path / "i").rglob("*.jsonl"))} == before


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(8)
