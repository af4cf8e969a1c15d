"""What a training call trains: a fresh run's plan (the file and its overrides) and a resumed run's
(its own regimen, seed and episodes, whatever the caller's regimen says), read by kickctl.training."""

from __future__ import annotations


import pytest

from kickctl import training
from kickctl.regimen import dump_regimen
from kickctl.runs import RunError
from tests.support.paths import REGIMENS

STAND = REGIMENS / "stand-kick.yaml"


def _made(tmp_path, *, seed=11, episodes=3, status="interrupted"):
    plan = training.plan_new(STAND, ["budget=40"], episodes=episodes, seed=seed, backend="analytic")
    be = training.build_backend(training.BackendSpec.of(plan.regimen))
    try:
        run = training.create_run(plan.resolved, out=tmp_path, name="r", episodes=episodes,
                                  regimen_file=str(STAND), overrides=list(plan.overrides),
                                  backend_description=be.describe())
    finally:
        be.close()
    if status is not None:
        run.finish(status)
    return plan, run


def test_a_fresh_plan_records_the_flags_as_the_overrides_they_name_after_the_sets():
    plan = training.plan_new(STAND, ["budget=40"], episodes=2, seed=5, backend="analytic",
                             bridge="tcp://10.0.0.2:47300")
    assert plan.overrides == ("budget=40", "seed=5", "backend=analytic",
                              'backend_options.bridge="tcp://10.0.0.2:47300"')
    assert (plan.entropy, plan.episodes, plan.resumption) == (5, 2, None)
    assert plan.regimen.budget == 40 and plan.regimen.backend_options["bridge"] == "tcp://10.0.0.2:47300"


def test_a_resumed_plan_is_the_runs_own_regimen_seed_and_episodes(tmp_path):
    made, run = _made(tmp_path)
    plan = training.plan_resume(run.path)
    assert plan.resumption.run.path == run.path and plan.resumption.status == "interrupted"
    assert (plan.entropy, plan.episodes, plan.overrides) == (11, 3, ())
    assert dump_regimen(plan.resolved) == dump_regimen(made.resolved)
    assert [s.entropy for s in training.seeds_for(plan.entropy, plan.episodes)] == [11] * 3


def test_a_completed_run_has_nothing_to_resume_unless_a_dry_run_asks(tmp_path):
    _, run = _made(tmp_path, status="completed")
    plan = training.plan_resume(run.path)
    assert plan.resolved is None and plan.resumption.completed
    plan = training.plan_resume(run.path, completed_too=True)
    assert plan.regimen.budget == 40 and (plan.entropy, plan.episodes) == (11, 3)


def test_a_run_in_use_is_not_planned(tmp_path):
    _, run = _made(tmp_path, status=None)       # still locked by this process: resumable by it only
    (run.path / "lock").write_text('{"pid": 1, "host": "elsewhere"}')
    with pytest.raises(RunError, match="in use"):
        training.plan_resume(run.path)
