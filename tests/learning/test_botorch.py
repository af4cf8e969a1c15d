"""learner: {kind: botorch}: contextual Bayesian optimisation in BoTorch, in the same episodes, logs and
evaluation as every learner; rebuilt from its log bit for bit; refused, naming the extra, without BoTorch."""

import sys

import numpy as np
import pytest

from kickctl.evaluation import anytime_models, rebuild_model
from kickctl.learning.learners import BoTorchLearner, check_available
from kickctl.record import read_back
from kickctl.regimen import BoTorchSpec, RegimenError, load_regimen
from kickctl.tasks import STAND
from kickctl.training.episode import train_episode

pytest.importorskip("botorch")

#: small settings, so that an episode of a dozen trials takes seconds (a tight tolerance keeps it learning)
SMALL = ("learner={kind: botorch, acquisition: qlognei, num_restarts: 1, raw_samples: 16, mc_samples: 16, "
         "refit_start: 6, refit_growth: 2.0}")


def _stand(*sets):
    return load_regimen("regimens/stand-kick.yaml", ["backend=analytic", SMALL, "stages.0.tolerance=0.002", *sets])


def _train(reg, backend, seed, **kw):
    recs = []
    res = train_episode(reg, backend, np.random.SeedSequence(seed), on_trial=recs.append, **kw)
    return res, read_back(recs)


def _targets(n, seed=0):
    rng = np.random.default_rng(seed)
    return [{"y": rng.uniform(-0.9, 0.9), "z": rng.uniform(0.1, 0.9)} for _ in range(n)]


@pytest.fixture(scope="module")
def episode(analytic_stand):
    reg = _stand("budget=8")
    res, records = _train(reg, analytic_stand, 3)
    return reg, res, records


@pytest.mark.slow
def test_an_episode_learns_in_the_box_and_is_reproduced_by_its_seed(episode, analytic_stand):
    reg, res, records = episode
    assert isinstance(res.model.stack.learners[0], BoTorchLearner)
    assert res.trials_total == len(records) == 8 and {r.kind for r in records} >= {"demo", "goal"}
    low, high = analytic_stand.h_space.low, analytic_stand.h_space.high
    for r in records:
        assert np.all(r.h >= low) and np.all(r.h <= high)
    # the kicks the learner chose (before the h space's clip) lie in the box: predict(…, box) honours it
    stack = res.model.stack
    for target in _targets(2, seed=5):
        xf = res.model.full_target(target)
        out, info = stack.stage_output(0, (), xf)
        assert np.all(out >= low) and np.all(out <= high)
        assert np.isfinite(info["predicted_error"]) and info["acquisition"] == "qlognei"
    # the same seed gives the same trials, bit for bit (torch seeds are drawn from numpy generators)
    _, again = _train(reg, analytic_stand, 3)
    assert [r.line() for r in again] == [r.line() for r in records]


@pytest.mark.slow
def test_the_model_rebuilt_from_the_first_t_records_is_the_live_model(episode, analytic_stand):
    reg, res, records = episode
    rebuilt = rebuild_model(reg, STAND, analytic_stand.h_space, records)
    for target in _targets(2):
        assert rebuilt.predict((), target).tobytes() == res.model.predict((), target).tobytes()
    # a resumed episode re-derives every trial from the same records: the same log
    k = 6
    _, rest = _train(reg, analytic_stand, 3, replay=records[:k])
    assert rest == records[k:]
    # the live model after t trials is the one rebuilt from the first t records: the kick of trial t
    # (a goal attempt, predicted from the memory of the trials before it) is the rebuilt model's
    for t, model, final in anytime_models(reg, STAND, analytic_stand.h_space, records, [6, 7]):
        rec = records[t]
        assert not final and rec.kind in ("goal", "practice")
        if rec.kind == "goal":
            assert model.predict((), rec.xf_target).tobytes() == rec.h.tobytes()


def test_the_rolling_task_holds_the_context_fixed(analytic_rolling):
    # one goal of the rolling task: the model's x0 columns are fixed features, and the kick lies in the box
    # (the default acquisition, qucb)
    reg = load_regimen("regimens/one-stage-botorch.yaml",
                       ["backend=analytic", SMALL.replace("acquisition: qlognei, ", ""), "budget=6"])
    res, records = _train(reg, analytic_rolling, 1)
    assert len(records) == 6
    stack = res.model.stack
    x0 = np.array([2.0, 0.3])
    xf = res.model.full_target({"y": 0.5, "z": 0.8})
    h, info = stack.stage_output(0, x0, xf)
    low, high = analytic_rolling.h_space.low, analytic_rolling.h_space.high
    assert np.all(h >= low) and np.all(h <= high) and info["starts"] >= 16 and info["acquisition"] == "qucb"


def test_the_schema_bounds_its_settings_with_clear_errors():
    assert BoTorchSpec(kind="botorch").acquisition == "qucb"
    for sets, where, says in [
        ("learner={kind: botorch, acquisition: ei}", "learner.acquisition", "'qlognei', 'qucb' or 'posterior-mean'"),
        ("learner={kind: botorch, acquisition: qlognei, beta: 2.0}", "learner", "beta: is qUCB's exploration weight"),
        ("learner={kind: botorch, raw_samples: 100000}", "learner.raw_samples", "must be <= 4096"),
        ("learner={kind: botorch, num_restarts: 0}", "learner.num_restarts", "must be >= 1"),
        ("learner={kind: botorch, num_restarts: 65}", "learner.num_restarts", "must be <= 64"),
        ("learner={kind: botorch, mc_samples: 8}", "learner.mc_samples", "must be >= 16"),
        ("learner={kind: botorch, starts: 4}", "learner.starts", "does not apply to learner kind 'botorch'"),
        ("learner={kind: botorch, refit_growth: 1.0}", "learner.refit_growth", "must be > 1"),
    ]:
        with pytest.raises(RegimenError) as exc:
            load_regimen("regimens/one-stage-gp.yaml", [sets])
        assert where in str(exc.value) and says in str(exc.value), (sets, str(exc.value))
    reg = load_regimen("regimens/one-stage-gp.yaml", ["learner={kind: botorch, acquisition: qucb, beta: 2.0}"])
    assert reg.learner.beta == 2.0


def test_without_botorch_the_learner_is_refused_naming_the_extra(monkeypatch, tmp_path):
    from typer.testing import CliRunner

    from kickctl.cli import app

    monkeypatch.setitem(sys.modules, "botorch", None)  # import fails as if not installed
    with pytest.raises(ImportError, match=r"the 'bo' extra of kickctl.*pip install 'kickctl\[bo\]'"):
        check_available(load_regimen("regimens/one-stage-botorch.yaml"))
    check_available(load_regimen("regimens/one-stage-gp.yaml"))  # the GP forward model needs no BoTorch
    res = CliRunner().invoke(app, ["train", "regimens/stand-kick-noisy-botorch.yaml", "--backend", "analytic",
                                   "--out", str(tmp_path), "--no-figures"])
    assert res.exit_code == 2 and not list(tmp_path.iterdir())  # a missing extra is bad set-up, as for ray and mlflow
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith("error: learner 'botorch' needs BoTorch and torch, the 'bo' extra") and "CPU-only" in line


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(11)
