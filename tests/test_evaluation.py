"""Frozen-memory evaluation: the arithmetic, models rebuilt from a log or its prefix, whole runs, curves."""

import json
import subprocess
import sys

import numpy as np

from kickctl.record import read_back
import pytest

from kickctl.backends.analytic import AnalyticBackend
from kickctl.backends.contract import TrialOutcome
from kickctl.evaluation import (anytime_models, evaluate_curve, evaluate_model, evaluate_run,
                                evaluation_conditions, rebuild_model)
from kickctl.learning.model import TrainedModel
from kickctl.regimen import load_regimen
from kickctl.runs import Run
from kickctl.tasks import ROLLING, STAND
from kickctl.training.episode import train_episode

# The paper's four stages on the analytic backend, as tests/training/test_episode.py trains them.
STAGED = ["backend=analytic", "stages.2.h=[loft]", "stages.3.h=[yaw]",
          "stages.2.x0=[speed,angle]", "stages.3.x0=[speed,angle]"]


def _paper(*extra):
    return load_regimen("regimens/paper-4stage.yaml", STAGED + list(extra))


class Misses(AnalyticBackend):
    def trial(self, x0, h, rng=None, *, record=False):
        return TrialOutcome(feasible=False, reason="missed")


def test_evaluation_of_the_nominal_kick_is_the_baseline_the_learner_must_beat(analytic_rolling):
    # Independent check of the evaluation's arithmetic: a model that always kicks the
    # nominal h; its error is recomputed here from the backend directly.
    reg = _paper()

    class Nominal(TrainedModel):
        def predict(self, x0, target):
            return np.array(analytic_rolling.h_space.nominal)

    model = Nominal(reg, ROLLING, analytic_rolling.h_space)
    ev = evaluate_model(model, analytic_rolling, conditions=25, seed=3)
    errs = []
    for x0, goal in evaluation_conditions(ROLLING, 25, "random", 3, reg.evaluation.margin):
        out = analytic_rolling.trial(x0, np.array(analytic_rolling.h_space.nominal))
        errs.append(np.hypot(*(out.crossing - goal)))
    assert ev["n_infeasible"] == 0
    np.testing.assert_allclose(ev["mean_error"], np.mean(errs), rtol=1e-12)
    np.testing.assert_allclose(ev["worst_error"], np.max(errs), rtol=1e-12)
    assert ev["mean_error"] > 1.0


def test_infeasible_kicks_count_as_failures_in_evaluation():
    reg = load_regimen("regimens/stand-kick.yaml", ["backend=analytic"])
    b = AnalyticBackend(STAND)
    res = train_episode(reg, b, np.random.SeedSequence(0))
    ev = evaluate_model(res.model, Misses(STAND), conditions=10)
    assert ev["n"] == 10 and ev["n_infeasible"] == 10 and ev["success_rate"] == 0.0
    # a miss scores at least the distance to the farthest corner of the mouth
    assert ev["mean_error"] >= np.hypot(1.0, 0.5)


def test_a_model_rebuilt_from_a_log_prefix_is_the_model_after_those_trials(analytic_rolling):
    # The truth: an episode whose budget is t executes exactly the first t trials of the
    # unlimited episode (the budget only stops it), so its final model is the model as it
    # stood after t trials. Prefixes cut inside the first stage's demonstrations, inside a
    # stage's practice and inside a later stage.
    reg = _paper()
    full = []
    train_episode(reg, analytic_rolling, np.random.SeedSequence(5), on_trial=full.append)
    records = read_back(full)  # as read back from trials.jsonl
    stages = [r.stage for r in records]
    cuts = [2, stages.index(1) - 3, stages.index(1) + 4, len(records) - 2]
    rng = np.random.default_rng(0)
    queries = [(np.array([rng.uniform(1, 4), rng.uniform(-0.7, 0.7)]),
                {"y": rng.uniform(-3, 3), "z": rng.uniform(0.2, 2.2)}) for _ in range(10)]
    for t in cuts:
        live = train_episode(_paper(f"budget={t}"), analytic_rolling, np.random.SeedSequence(5)).model
        rebuilt = rebuild_model(reg, ROLLING, analytic_rolling.h_space, records, trials=t)
        assert [len(m) for m in rebuilt.stack.memories] == [len(m) for m in live.stack.memories], t
        for x0, target in queries:
            np.testing.assert_array_equal(rebuilt.predict(x0, target), live.predict(x0, target))
    whole = rebuild_model(reg, ROLLING, analytic_rolling.h_space, records)
    upto_all = rebuild_model(reg, ROLLING, analytic_rolling.h_space, records, trials=len(records))
    assert [len(m) for m in whole.stack.memories] == [len(m) for m in upto_all.stack.memories]


def test_evaluate_run_writes_each_usable_episode_and_skips_the_rest(tmp_path):
    reg = load_regimen("regimens/stand-kick.yaml", ["backend=analytic", "evaluation.conditions=6"])
    b = AnalyticBackend(STAND)
    run = Run.create(tmp_path, "r", regimen_text="", episodes=3, info={"task": "stand"})
    good = []
    train_episode(reg, b, np.random.SeedSequence(1), on_trial=good.append)
    misses = []
    train_episode(reg, Misses(STAND), np.random.SeedSequence(1), on_trial=misses.append)
    for i, recs in ((0, good), (2, misses)):
        run.trials_path(i).write_text("".join(r.line() + "\n" for r in recs))
    run.write_episode_summary(0, {"status": "completed"})
    lines = []
    out = evaluate_run(run, reg, b, log=lines.append)
    assert list(out) == [0]
    assert [run.evaluation(i) is None for i in range(3)] == [False, True, True]
    assert "episode 001: no trials logged" in lines[1] and "episode 002: no feasible demonstration" in lines[2]
    ev = run.evaluation(0)
    assert ev["trials_learned_from"] == len(good) and ev["training_status"] == "completed"
    # the written evaluation is evaluate_model's on the model rebuilt from the log
    want = evaluate_model(rebuild_model(reg, STAND, b.h_space, read_back(good)), b)
    assert {k: ev[k] for k in want} == json.loads(json.dumps(want))


def test_the_learning_layer_imports_neither_evaluation_nor_runs():
    # evaluation builds on learning and on the run directories, never the reverse
    code = ("import sys, kickctl.learning.model, kickctl.learning.loops, kickctl.learning.stages; "
            "print(sorted(m for m in sys.modules if m in ('kickctl.evaluation', 'kickctl.runs')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# -- anytime evaluation ----------------------------------------------------------------------

def test_anytime_models_are_the_models_rebuilt_from_each_prefix(analytic_rolling):
    reg = _paper()
    full = []
    train_episode(reg, analytic_rolling, np.random.SeedSequence(6), on_trial=full.append)
    records = read_back(full)
    stages = [r.stage for r in records]
    # inside the first stage's demonstrations, at their end, inside stages 0 and 1, past the log
    at = [1, stages.index(0) + 4, 30, stages.index(1) + 5, len(records), len(records) + 100]
    at = sorted(set(at))
    rng = np.random.default_rng(1)
    queries = [(np.array([rng.uniform(1, 4), rng.uniform(-0.7, 0.7)]),
                {"y": rng.uniform(-3, 3), "z": rng.uniform(0.2, 2.2)}) for _ in range(6)]
    seen = []
    for t, model, final in anytime_models(reg, ROLLING, analytic_rolling.h_space, records, at):
        want = rebuild_model(reg, ROLLING, analytic_rolling.h_space, records, trials=t)
        assert [len(m) for m in model.stack.memories] == [len(m) for m in want.stack.memories], t
        for x0, target in queries:
            assert model.predict(x0, target).tobytes() == want.predict(x0, target).tobytes(), t
        seen.append((t, final))
    assert seen == [(t, t >= len(records)) for t in at]


def test_a_curve_point_without_a_usable_model_has_no_errors():
    reg = load_regimen("regimens/stand-kick.yaml", ["backend=analytic", "evaluation.conditions=4"])
    records = []
    train_episode(reg, Misses(STAND), np.random.SeedSequence(1), on_trial=records.append)
    curve = evaluate_curve(reg, AnalyticBackend(STAND), records, [1, 10], episode=0)
    assert [(p["trials"], p["n"], p["mean_error"], p["final"]) for p in curve["points"]] ==\
        [(1, 0, None, False), (10, 0, None, True)]


def _cli(*args):
    from typer.testing import CliRunner

    from kickctl.cli import app

    return CliRunner().invoke(app, [str(a) for a in args])


def test_evaluate_at_writes_each_curve_and_its_final_point_is_the_evaluation(tmp_path, drawn):
    res = _cli("train", "regimens/stand-kick.yaml", "--backend", "analytic", "--episodes", 2, "--seed", 4,
               "--set", "evaluation.conditions=8", "--out", tmp_path, "--name", "r", "--no-figures")
    assert res.exit_code == 0, res.output
    run = Run.open(tmp_path / "r")
    assert _cli("evaluate", run.path).exit_code == 0
    assert run.lacking_curve((3, 10, 25, 400)) == [0, 1]  # no curve.json yet
    res = _cli("evaluate", run.path, "--at", "3,10,25,400", "--json")
    assert res.exit_code == 0, res.output
    assert run.lacking_curve((3, 10, 25, 400)) == [] and run.lacking_curve((3, 10)) == [0, 1]
    printed = json.loads(res.stdout)
    for i in range(2):
        curve, ev, total = run.curve(i), run.evaluation(i), len(run.trials(i))
        assert printed["episodes"][i]["points"] == curve["points"]
        assert [p["trials"] for p in curve["points"]] == [3, 10, 25, 400]
        assert [p["final"] for p in curve["points"]] == [t >= total for t in (3, 10, 25, 400)]
        assert set(curve["points"][0]) == {"trials", "mean_error", "median_error", "worst_error", "success_rate",
                                           "n", "final"}
        last = curve["points"][-1]
        assert {k: last[k] for k in ("mean_error", "median_error", "worst_error", "success_rate", "n")} ==\
            {k: ev[k] for k in ("mean_error", "median_error", "worst_error", "success_rate", "n")}
        assert curve["points"][0]["mean_error"] > last["mean_error"]  # three demonstrations know little
    res = _cli("compare-runs", run.path, "--curves", tmp_path / "curves.png", "--json")
    assert res.exit_code == 0, res.output
    curves = json.loads(res.stdout)["curves"]["r"]
    last = max(len(run.trials(i)) for i in range(2))     # the curves end at the run's last trial (issue 37)
    assert [row["trials"] for row in curves] == [t for t in (3, 10, 25) if t < last] + [last]
    assert all(row["n"] == 2 for row in curves)
    assert curves[-1]["median"] == float(np.median([run.evaluation(i)["mean_error"] for i in range(2)]))
    assert (tmp_path / "curves.png").stat().st_size > 10_000
    # the figure draws those medians against those trial counts, on log axes
    (ax,) = drawn.check(tmp_path / "curves.png").axes
    (line,) = [ln for ln in ax.lines if ln.get_label() == "r (n=2)"]
    np.testing.assert_array_equal(line.get_xdata(), [row["trials"] for row in curves])
    np.testing.assert_array_equal(line.get_ydata(), [row["median"] for row in curves])
    assert ax.get_xscale() == ax.get_yscale() == "log" and ax.get_xlabel() == "trials (demonstrations included)"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["r (n=2)"]


@pytest.mark.parametrize("at", ["10,5", "0,5", "10,10", "ten", ""])
def test_evaluate_at_refuses_what_is_not_ascending_trial_counts(at, tmp_path):
    res = _cli("evaluate", tmp_path, "--at", at)
    assert res.exit_code == 2 and res.stderr.startswith("error: --at: expected") and "Traceback" not in res.output


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(3)
