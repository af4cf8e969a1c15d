"""``stop: {kind: predicted-error}``: a stage learned when its model says so, against independent truth.

The decision is recomputed from the log by another path: the model rebuilt from each logged prefix
(:meth:`TrainedModel.from_records`) and solved one probe at a time (``stage_output``) instead of the
episode's one batched solve. Before every fresh goal the episode attempted, the rebuilt model must not
have been sure (else the stage would have stopped there); after the last trial it must be.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kickctl.learning.design import SUCCESS_DRAWS, predicted_success
from kickctl.learning.model import TrainedModel
from kickctl.record import read_back
from kickctl.regimen import load_regimen
from kickctl.regimen.load import RegimenError
from kickctl.tasks import STAND
from kickctl.training.episode import train_episode
from kickctl.training.stop_rules import PROBE_SEED

pytest.importorskip("sklearn")

SURE = ["learner={kind: gp-forward, starts: 4, variance_weight: 1.0}",
        "stages.0.stop={kind: predicted-error, confidence: 0.9, probes: 16}", "budget=60"]


def _episode(backend, overrides, seed):
    reg = load_regimen("regimens/stand-kick.yaml", overrides)
    records = []
    res = train_episode(reg, backend, np.random.SeedSequence(seed), on_trial=records.append)
    return reg, res, read_back(records)


def _predicted_rate(reg, backend, records, rule, at) -> float:
    """The predicted success rate over the stage's probes by the model rebuilt from ``records``, solved one
    probe at a time."""
    model = TrainedModel.from_records(reg, STAND, backend.h_space, records)
    plan = model.plans[0]
    rng = np.random.default_rng([PROBE_SEED, 0])
    probes = [plan.draw_goal(rng) for _ in range(rule.probes)]
    return float(np.mean([predicted_success(model.stack.stage_output(0, x0, xf)[1], xf[plan.xf_idx], at)
                          for x0, xf in probes]))


@pytest.mark.parametrize("seed", [3, 8])
def test_the_stage_stops_at_the_first_goal_boundary_where_the_rebuilt_model_is_sure(analytic_stand, seed):
    reg, res, records = _episode(analytic_stand, SURE, seed)
    rule, tol = reg.stages[0].stop, reg.stages[0].tolerance
    stage = res.summary()["stages"][0]
    assert res.summary()["converged"] and stage["status"] == "learned"
    # a check before each goal once min_goals (1) were attempted, and the last one, after the last goal
    assert stage["stop"]["checks"] == stage["goals"] - rule.min_goals + 1
    # before every goal after the first, the model of the trials so far was not sure; at the end it is
    starts = [r.trial for prev, r in zip(records, records[1:]) if r.goal != prev.goal]  # each fresh goal's first
    for t in starts[1:]:
        assert _predicted_rate(reg, analytic_stand, records[:t], rule, tol) < rule.confidence, f"sure before trial {t}"
    final = _predicted_rate(reg, analytic_stand, records, rule, tol)
    assert final >= rule.confidence and stage["stop"]["predicted_success"] == pytest.approx(final, abs=1e-12)


def test_the_rule_replays_and_draws_nothing_from_the_episode(analytic_stand):
    reg, res, records = _episode(analytic_stand, SURE, 5)
    again = train_episode(reg, analytic_stand, np.random.SeedSequence(5), replay=records)
    drop = ("wall_time",)
    assert {k: v for k, v in again.summary().items() if k not in drop} == \
        {k: v for k, v in res.summary().items() if k not in drop}
    # the probes come from their own generator: the demonstrations and first goal are prowess's as well
    _, _, prowess = _episode(analytic_stand, SURE[:1] + ["budget=60"], 5)
    first_goal = next(i for i, r in enumerate(records) if r.goal == 1)
    assert [r.line() for r in records[:first_goal + 1]] == [r.line() for r in prowess[:first_goal + 1]]


def test_a_looser_bound_stops_no_later(analytic_stand):
    _, strict, _ = _episode(analytic_stand, SURE + ["stages.0.stop.at=0.03"], 11)
    _, loose, _ = _episode(analytic_stand, SURE + ["stages.0.stop.at=0.2"], 11)
    assert loose.summary()["trials_total"] <= strict.summary()["trials_total"]


GP = "learner={kind: gp-forward}"


@pytest.mark.parametrize("override, message", [
    (["stages.0.stop={kind: predicted-error}"],  # stand-kick.yaml is the paper's: kind lwr
     r"stages\[0\]\.stop\.kind: stop 'predicted-error' needs a learner that predicts outcomes, kind 'gp-forward' "
     r"\(this stage's learner is 'lwr'"),
    ([GP, "stages.0.stop={kind: predicted-error, confidence: 1.0}"],
     r"stages\[0\]\.stop\.confidence: must be < 1 \(got 1\.0\)"),
    ([GP, "stages.0.stop={kind: predicted-error, probes: 2}"], r"stages\[0\]\.stop\.probes: must be >= 8 \(got 2\)"),
    ([GP, "stages.0.stop={kind: sure}"], r"stages\.0\.stop: unknown stop kind \(prowess or predicted-error\)"),
    ([GP, "stages.0.strategy=creps", "stages.0.prowess=1", "stages.0.stop={kind: predicted-error}"],
     r"stages\.0\.stop: does not apply to strategy 'creps'"),
])
def test_a_wrong_stop_rule_is_named_by_its_field(override, message):
    with pytest.raises(RegimenError, match=message):
        load_regimen("regimens/stand-kick.yaml", override)


@pytest.mark.parametrize("r, s, at", [(0.0, 0.02, 0.05), (0.03, 0.02, 0.05), (-0.06, 0.04, 0.05), (0.2, 0.01, 0.05)])
def test_predicted_success_is_the_normal_probability_of_landing_within_the_bound_in_1d(r, s, at):
    from scipy.stats import norm

    # the outcome's variance is the latent's plus the fitted noise's: split s between the two
    info = {"predicted": [1.0 + r], "std": [s * 0.6], "noise_std": [s * 0.8]}
    exact = norm.cdf((at - r) / s) - norm.cdf((-at - r) / s)
    # Monte Carlo with fixed draws: within four binomial standard errors
    assert predicted_success(info, [1.0], at) == pytest.approx(exact, abs=4 * math.sqrt(0.25 / SUCCESS_DRAWS))


@pytest.mark.parametrize("s", [0.01, 0.03, 0.1])
def test_predicted_success_in_2d_is_rayleigh_for_an_unbiased_isotropic_prediction(s):
    at = 0.05
    info = {"predicted": [0.3, 0.4], "std": [s, s]}  # no noise_std: latent uncertainty only
    exact = 1 - math.exp(-at * at / (2 * s * s))
    assert predicted_success(info, [0.3, 0.4], at) == pytest.approx(exact, abs=4 * math.sqrt(0.25 / SUCCESS_DRAWS))
    assert predicted_success({**info, "std": [math.inf, 0.1]}, [0.3, 0.4], at) == 0.0
