"""``stop: {kind: predicted-error, calibrate: ...}``: the model's predictive spread widened by its misses on its
own recent kicks, against independent truth.

* the conformal quantile against a brute-force count, and its coverage against the exact
  ``ceil((k + 1) level) / (k + 1)`` of continuous exchangeable scores;
* the scale of a synthetic predictor overconfident by a known factor is that factor, and a perfectly
  calibrated one is left unchanged;
* the rule on a synthetic unbiased isotropic predictor whose spread shrinks as ``1 / sqrt(n)``: its
  success is Rayleigh, so it stops at the closed-form ``n``, and calibrated against misses ``f`` times
  wider it stops at the closed-form ``n`` for ``f sigma``; calibrated against misses that match it, where
  it stopped before;
* in an episode, the scores are recomputed from the log by another path (the model rebuilt from each
  logged prefix, asked directly), and the stop's scale is theirs; the rule replays.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import chi

from kickctl.learning.calibration import calibration_scale, conformal_quantile, miss_score, widened
from kickctl.learning.model import TrainedModel
from kickctl.record import read_back
from kickctl.regimen import load_regimen
from kickctl.regimen.load import RegimenError
from kickctl.regimen.schema import PredictedErrorStop, StopCalibration
from kickctl.tasks import STAND
from kickctl.training.episode import train_episode
from kickctl.training.stop_rules import model_sure


@pytest.mark.parametrize("k, level", [(1, 0.5), (8, 0.5), (9, 0.5), (8, 0.8), (19, 0.95), (30, 0.9), (7, 0.3)])
def test_the_conformal_quantile_is_the_smallest_score_with_enough_scores_at_or_below_it(k, level):
    scores = np.random.default_rng([k, int(level * 100)]).exponential(size=k)
    # brute force: the smallest score s with #{scores <= s} >= (k + 1) level; none (inf) if no score has it
    enough = [s for s in scores if np.sum(scores <= s) >= (k + 1) * level - 1e-12]
    assert conformal_quantile(scores, level) == (min(enough) if enough else math.inf)


@pytest.mark.parametrize("k, level", [(8, 0.5), (4, 0.8), (19, 0.95)])
def test_the_conformal_quantile_covers_a_fresh_score_at_its_exact_rate(k, level):
    rng = np.random.default_rng(k)
    reps = 20000
    draws = rng.standard_normal((reps, k + 1, 2))
    scores = np.linalg.norm(draws, axis=2)
    covered = np.mean([scores[i, -1] <= conformal_quantile(scores[i, :-1], level) for i in range(reps)])
    exact = math.ceil((k + 1) * level) / (k + 1)  # continuous exchangeable scores: the rank of the fresh one is uniform
    assert covered == pytest.approx(exact, abs=4 * math.sqrt(exact * (1 - exact) / reps))


def test_a_miss_score_is_the_length_of_the_miss_in_predictive_standard_deviations():
    pred = {"predicted": [1.0, 2.0], "std": [0.3, 0.4], "noise_std": [0.4, 0.3]}   # 0.5 each, together
    assert miss_score(pred, [1.3, 1.6]) == pytest.approx(math.hypot(0.3 / 0.5, 0.4 / 0.5))
    assert miss_score({"predicted": [0.0], "std": [0.2]}, [0.5]) == pytest.approx(2.5)   # no noise_std: latent only
    assert miss_score(pred, [math.nan, 2.0]) == math.inf
    assert widened(pred, 2.0)["std"].tolist() == [0.6, 0.8] and widened(pred, 2.0)["predicted"] == [1.0, 2.0]


def _exact_scores(k: int, p: int, factor: float) -> np.ndarray:
    """``k`` scores at the ``j / (k + 1)`` quantiles of the score of a predictor ``factor`` times too narrow."""
    return factor * chi.ppf(np.arange(1, k + 1) / (k + 1), p)


@pytest.mark.parametrize("p", [1, 2, 3])
@pytest.mark.parametrize("factor", [1.0, 1.5, 3.0])
def test_the_scale_of_a_predictor_too_narrow_by_a_known_factor_is_that_factor(factor, p):
    # 9 scores at level 0.5: the 5th smallest, the 5/10 quantile exactly
    assert calibration_scale(_exact_scores(9, p, factor), 0.5, p) == pytest.approx(factor, rel=1e-12)
    assert calibration_scale(_exact_scores(19, p, factor), 0.8, p) == pytest.approx(factor, rel=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_the_scale_of_drawn_misses_converges_to_the_factor_and_is_never_below_one(seed):
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((4001, 2))
    assert calibration_scale(np.linalg.norm(2.0 * z, axis=1), 0.5, 2) == pytest.approx(2.0, rel=0.05)
    assert calibration_scale(np.linalg.norm(z, axis=1), 0.5, 2) == pytest.approx(1.0, abs=0.05)
    assert calibration_scale(np.linalg.norm(0.5 * z, axis=1), 0.5, 2) == 1.0     # too wide: never narrowed
    assert calibration_scale(np.linalg.norm(z[:3], axis=1), 0.8, 2) == math.inf  # 3 scores cannot bound 80%


class _Shrinking:
    """A stage's model whose prediction at every probe is unbiased (the target) and isotropic, with
    standard deviation ``sigma0 / sqrt(n)``."""

    def __init__(self, sigma0: float):
        self.sigma0, self.n = sigma0, 1

    def stage_predictions(self, i, goals):
        s = self.sigma0 / math.sqrt(self.n)
        return [{"predicted": np.asarray(xf, float), "std": np.array([s * 0.6, s * 0.6]),
                 "noise_std": np.array([s * 0.8, s * 0.8]), "predicted_error": s * 0.6 * math.sqrt(2)} for _, xf in goals]


def _stop_n(rule, sigma0: float, scores) -> int:
    plan = SimpleNamespace(index=0, spec=SimpleNamespace(tolerance=0.05), xf_idx=np.array([0, 1]),
                           draw_goal=lambda rng: (np.zeros(0), rng.uniform(-1, 1, size=2)))
    stack = _Shrinking(sigma0)
    for n in range(1, 200):
        stack.n = n
        if model_sure(plan, stack, rule, {}, {}, scores):
            return n
    raise AssertionError("never sure")


@pytest.mark.parametrize("confidence, sigma0, factor", [(0.8, 0.044, 1.5), (0.9, 0.03, 2.0), (0.8, 0.06, 1.2)])
def test_the_rule_stops_where_the_rayleigh_success_of_the_widened_spread_reaches_the_confidence(confidence, sigma0,
                                                                                                factor):
    at = 0.05

    def closed(sigma: float) -> int:
        # 1 - exp(-at^2 n / (2 sigma^2)) >= confidence
        return math.ceil(-2 * sigma * sigma * math.log(1 - confidence) / (at * at))

    def rayleigh(sigma: float, n: int) -> float:
        return 1 - math.exp(-at * at * n / (2 * sigma * sigma))

    for sigma in (sigma0, factor * sigma0):   # the cases are far enough from the boundary for the Monte Carlo
        n = closed(sigma)
        assert rayleigh(sigma, n) - confidence > 0.01 and confidence - rayleigh(sigma, n - 1) > 0.01
    plain = PredictedErrorStop(confidence=confidence, probes=8)
    calibrated = plain.model_copy(update={"calibrate": StopCalibration(kicks=9, level=0.5)})
    assert _stop_n(plain, sigma0, ()) == closed(sigma0)
    # overconfident by the factor: it stops where the factor times wider spread is sure
    assert _stop_n(calibrated, sigma0, _exact_scores(9, 2, factor)) == closed(factor * sigma0) > closed(sigma0)
    # perfectly calibrated (its misses are its own spread): unchanged
    assert _stop_n(calibrated, sigma0, _exact_scores(9, 2, 1.0)) == closed(sigma0)
    # underconfident: not made surer than it says
    assert _stop_n(calibrated, sigma0, _exact_scores(9, 2, 0.5)) == closed(sigma0)
    # only the last `kicks` scores count; with fewer than that it is never sure
    older = np.concatenate([_exact_scores(9, 2, 10.0), _exact_scores(9, 2, factor)])
    assert _stop_n(calibrated, sigma0, older) == closed(factor * sigma0)
    info = {}
    assert not model_sure(SimpleNamespace(index=0, spec=SimpleNamespace(tolerance=0.05), xf_idx=np.array([0, 1])),
                          None, calibrated, info, {}, _exact_scores(8, 2, 1.0))
    assert info["stop"]["scale"] is None and info["stop"]["scored"] == 8


CALIBRATED = ["learner={kind: gp-forward, starts: 4, variance_weight: 1.0}",
              "stages.0.stop={kind: predicted-error, confidence: 0.9, probes: 16, calibrate: {kicks: 4}}",
              "budget=60"]


def _episode(backend, overrides, seed):
    reg = load_regimen("regimens/stand-kick.yaml", overrides)
    records = []
    res = train_episode(reg, backend, np.random.SeedSequence(seed), on_trial=records.append)
    return reg, res, read_back(records)


def _scores_from_the_log(reg, backend, records) -> list[float]:
    """Each kick after the demonstrations, predicted by the model rebuilt from the trials before it (not the
    episode's, grown one trial at a time), scored against the logged outcome."""
    scores = []
    for t, r in enumerate(records):
        if r.kind == "demo" or not r.feasible:
            continue
        model = TrainedModel.from_records(reg, STAND, backend.h_space, records[:t])
        plan, mem, learner = model.plans[0], model.stack.memories[0], model.stack.learners[0]
        xf = np.asarray(r.xf, float)
        prediction = learner.outcome(mem, plan.input_of(r.x0, xf), np.asarray(r.h, float)[model.stack.h_idx[0]])
        scores.append(miss_score(prediction, xf[plan.xf_idx]))
    return scores


@pytest.mark.parametrize("seed", [3, 8])
def test_the_stop_scale_is_that_of_the_kicks_predicted_from_the_log(analytic_stand, seed):
    reg, res, records = _episode(analytic_stand, CALIBRATED, seed)
    stage = res.summary()["stages"][0]
    assert res.summary()["converged"] and stage["status"] == "learned"
    scores = _scores_from_the_log(reg, analytic_stand, records)
    cal = reg.stages[0].stop.calibrate
    assert stage["stop"]["scored"] == len(scores) >= cal.kicks
    assert stage["stop"]["scale"] == pytest.approx(calibration_scale(scores[-cal.kicks:], cal.level, 2), rel=1e-9)
    # it waited for its kicks: at least `kicks` trials after the demonstrations
    assert res.summary()["trials_total"] >= stage["demonstrations"] + cal.kicks


def test_the_calibrated_rule_replays(analytic_stand):
    reg, res, records = _episode(analytic_stand, CALIBRATED, 5)
    again = train_episode(reg, analytic_stand, np.random.SeedSequence(5), replay=records)
    drop = ("wall_time",)
    assert {k: v for k, v in again.summary().items() if k not in drop} == \
        {k: v for k, v in res.summary().items() if k not in drop}


@pytest.mark.parametrize("override, message", [
    ("stages.0.stop={kind: predicted-error, calibrate: {kicks: 8, level: 0.95}}",
     r"stages\[0\]\.stop\.calibrate\.kicks: 8 kicks are too few for a conformal quantile at level 0\.95: it needs "
     r"at least 19"),
    ("stages.0.stop={kind: predicted-error, calibrate: {kicks: 1}}",
     r"stages\[0\]\.stop\.calibrate\.kicks: must be >= 2 \(got 1\)"),
    ("stages.0.stop={kind: prowess, calibrate: {kicks: 8}}", r"stages\[0\]\.stop\.calibrate: unknown field"),
])
def test_a_wrong_calibration_is_named_by_its_field(override, message):
    with pytest.raises(RegimenError, match=message):
        load_regimen("regimens/stand-kick.yaml", ["learner={kind: gp-forward}", override])
