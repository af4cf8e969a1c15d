"""The reach rules of a goal (issue 36, the corners): a goal the h box cannot reach is left once the forward
model is sure of it, with no trial spent on the verdict; the length-scale priors of the refits."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from kickctl.backends.analytic import AnalyticBackend
from kickctl.backends.contract import ParameterSpace
from kickctl.learning.gp import GPForward
from kickctl.record import TrialRecord, UnreachableGoal
from kickctl.regimen import Regimen
from kickctl.tasks import STAND, Component
from kickctl.training.episode import train_episode
from kickctl.training.reach import EVIDENCE, SURE, held_by_limits, sure_miss

# -- the verdict on a prediction ----------------------------------------------------------------------

SPREAD = {"std": [0.03, 0.04], "noise_std": [0.0, 0.0]}   # a predictive standard deviation of 0.05
EDGE = 0.3 + SURE * 0.05                                  # the residual above which a miss is sure at tolerance 0.3


def _never():
    raise AssertionError("the mean's own optimum is asked only of a sure miss held by the box")


def test_a_sure_miss_is_a_residual_beyond_the_tolerance_by_sure_standard_deviations():
    assert sure_miss({**SPREAD, "residual": EDGE + 1e-9}, 0.3)
    assert not sure_miss({**SPREAD, "residual": EDGE - 1e-9}, 0.3)
    assert not sure_miss({"std": [0.0], "noise_std": [0.0]}, 0.3)   # no residual: no outcome model


def test_the_box_rule_needs_the_box_holding_a_sure_miss_and_the_means_optimum_missing_too():
    held = {**SPREAD, "residual": EDGE + 0.1, "at_bound": True}
    assert held_by_limits(held, 0.3, lambda: held) == "box_kicks_miss"
    assert held_by_limits(held, 0.3, lambda: {"feasible": False}) == "box_kicks_miss"
    # the mean alone reaches the goal (or is unsure), where the variance term kept the kick: go on
    assert held_by_limits(held, 0.3, lambda: {**SPREAD, "residual": 0.0, "at_bound": False}) is None
    assert held_by_limits(held, 0.3, lambda: {**held, "std": [0.5, 0.5]}) is None
    # inside the box, or not sure: the mean's optimum is not even asked
    assert held_by_limits({**held, "at_bound": False}, 0.3, _never) is None
    assert held_by_limits({**held, "residual": EDGE - 1e-9}, 0.3, _never) is None


# -- the solve says when the box holds its answer --------------------------------------------------------

def _linear_model():
    """A GP of xf = 2 h (one h component in [0, 1]) on 30 points: its reach is [0, 2]."""
    H = np.linspace(0.0, 1.0, 30)[:, None]
    return GPForward(seed=0).fit(np.empty((30, 0)), H, 2.0 * H)


@pytest.mark.parametrize("target, bound, h", [(3.0, True, 1.0), (-1.0, True, 0.0), (1.0, False, 0.5)])
def test_the_solve_flags_an_answer_on_an_end_of_the_box(target, bound, h):
    got, info = _linear_model().solve([], [target], [0.0], [1.0], rng=np.random.default_rng(1))
    assert info["at_bound"] is bound
    assert got[0] == pytest.approx(h, abs=1e-6)
    assert info["residual"] == pytest.approx(max(0.0, target - 2.0, -target), abs=1e-3)


def test_a_component_the_box_fixes_never_holds_the_answer():
    H = np.c_[np.linspace(0.0, 1.0, 30), np.full(30, 0.5)]
    model = GPForward(seed=0).fit(np.empty((30, 0)), H, 2.0 * H[:, :1])
    _, info = model.solve([], [1.0], [0.0, 0.5], [1.0, 0.5], rng=np.random.default_rng(1))
    assert info["at_bound"] is False


# -- in an episode ---------------------------------------------------------------------------------------

#: the narrowed world's yaw limit (rad): at 3 m it reaches |y| <= 3 tan(0.1) + what the loft adds, about 0.3 m
YAW = 0.1


class NarrowYaw(AnalyticBackend):
    """The analytic stand with its yaw box narrowed to +-YAW: the goal's sides are beyond every kick in the box
    (and the box is all there is: no kick outside it is sent)."""

    @property
    def h_space(self) -> ParameterSpace:
        sp = super().h_space
        comps = tuple(Component(c.name, c.unit, -YAW, YAW, c.doc) if c.name == "yaw" else c for c in sp.components)
        return ParameterSpace(comps, nominal=sp.nominal)


def test_the_narrowed_world_reaches_no_farther_than_its_yaw_allows_brute_force():
    world = NarrowYaw(STAND)
    sp = world.h_space
    rng = np.random.default_rng(0)
    ys = [abs(o.xf[-2]) for o in (world.trial((), h) for h in rng.uniform(sp.low, sp.high, size=(1500, sp.dim)))
          if o.feasible]
    assert len(ys) > 1000 and max(ys) < REACH_Y


#: no kick of the narrowed world gets the ball this far sideways (brute force, above)
REACH_Y = 0.31


def _regimen(reach: str, goal_budget: int = 40):
    return Regimen.model_validate({
        "task": "stand", "backend": "analytic", "budget": 400,
        "learner": {"kind": "gp-forward"},
        "demonstrations": {"source": "backend"},
        "stages": [{"name": "goal", "xf": ["y", "z"], "conditions": {"y": [0.85, 0.9], "z": [0.4, 0.6]},
                    "tolerance": 0.05, "prowess": 3, "goal_budget": goal_budget, "stage_budget": 200,
                    "walk_step": 0.05, "reach": reach}],
    })


@functools.lru_cache(maxsize=None)
def _episode(reach: str, seed: int):
    log = []
    res = train_episode(_regimen(reach), NarrowYaw(STAND), np.random.SeedSequence(seed), on_trial=log.append)
    return res, [e for e in log if isinstance(e, TrialRecord)], [e for e in log if isinstance(e, UnreachableGoal)]


@pytest.mark.parametrize("seed", [1, 2])
def test_goals_beyond_the_box_are_left_once_the_model_is_sure_and_kicked_at_for_the_budget_otherwise(seed):
    res, trials, events = _episode("limits", seed)
    goal_trials = [t for t in trials if t.kind != "demo"]
    assert events and all(e.why == "box_kicks_miss" for e in events)
    assert all(abs(t.h[2]) <= YAW + 1e-12 for t in trials)          # nothing outside the box was sent
    per_goal = {}
    for t in goal_trials:
        per_goal[t.goal] = per_goal.get(t.goal, 0) + 1
    left = {e.goal for e in events}
    # the verdict comes from EVIDENCE kicks at the goal on, well before its budget; no success was possible
    assert all(EVIDENCE <= per_goal.get(g, 0) < 40 for g in left if per_goal.get(g, 0))
    # brute force: no kick in the box gets the ball past |y| = 0.31 m, so every goal (y >= 0.85) is beyond it
    assert max(abs(t.xf[-2]) for t in trials if t.feasible) < REACH_Y
    assert not any(t.success for t in goal_trials if t.kind == "goal")
    # the same goals under the feasibility rule alone: the first goal takes its whole budget
    _, old_trials, old_events = _episode("feasibility", seed)
    assert old_events == []
    first = [t for t in old_trials if t.kind != "demo" and t.goal == 1]
    assert len(first) == 40
    mine = [t for t in goal_trials if t.goal == 1]
    assert len(mine) < len(first) and [t.line() for t in mine] == [t.line() for t in first[:len(mine)]]


def test_the_box_rule_is_never_asked_before_a_goals_first_kick():
    res, trials, events = _episode("limits", 1)
    assert events
    for e in events:
        assert any(t.goal == e.goal and t.kind != "demo" for t in trials)


# -- the length-scale priors ---------------------------------------------------------------------------

@pytest.mark.parametrize("prior", ["gamma", "lognormal"])
def test_a_length_prior_is_a_density_of_the_log_length_scales_with_its_exact_gradient(prior):
    from kickctl.learning.gp.likelihood import LENGTH_GAMMA, length_prior

    d = 3
    theta = np.array([0.3, -1.2, 0.4, 2.0, -4.0])
    f, g = length_prior(theta, d, prior)
    t = theta[1:d + 1]
    if prior == "gamma":   # Gamma(a, b) on l, as a density of log l: l^a exp(-b l)
        a, b = LENGTH_GAMMA
        assert f == pytest.approx(float(np.sum(-a * t + b * np.exp(t))), rel=1e-12)
    else:                  # log l ~ Normal(sqrt(2) + log(d)/2, sqrt(3))
        mu = math.sqrt(2) + 0.5 * math.log(d)
        assert f == pytest.approx(float(np.sum((t - mu) ** 2) / 6.0), rel=1e-12)
    step = 1e-6
    fd = [(length_prior(theta + step * e, d, prior)[0] - length_prior(theta - step * e, d, prior)[0]) / (2 * step)
          for e in np.eye(len(theta))]
    np.testing.assert_allclose(g, fd, atol=1e-6)
    assert g[0] == 0.0 and g[-1] == 0.0   # the signal and noise variances carry no prior


def test_the_gamma_prior_shortens_what_maximum_likelihood_fits_long_on_few_data():
    from kickctl.learning.gp.likelihood import optimise_lml

    rng = np.random.default_rng(4)
    Z = rng.random((8, 2))
    y = np.sin(3 * Z[:, :1]) + 0.01 * rng.standard_normal((8, 1))  # the second input does nothing
    ml = optimise_lml(Z, y, [], None)
    gamma = optimise_lml(Z, y, [], None, prior="gamma")
    # maximum likelihood lets the idle input's length scale run to its bound; the prior holds it near 1/2
    assert np.exp(ml[2]) > 50 and np.exp(gamma[2]) < 2.0


def test_models_with_another_prior_do_not_share_a_cached_refit():
    from kickctl.learning.gp.likelihood import RefitCache

    rng = np.random.default_rng(5)
    X0, H = rng.random((12, 1)), rng.random((12, 2))
    XF = np.c_[np.sin(3 * H[:, 0]), H[:, 1] * X0[:, 0]]
    cache = RefitCache()
    a = GPForward(seed=1, cache=cache).fit(X0, H, XF)
    b = GPForward(seed=1, cache=cache, length_prior="lognormal").fit(X0, H, XF)
    assert a.optimisations > 0 and b.optimisations > 0   # the second ran its own refits
    assert not all(np.array_equal(s, t) for s, t in zip(a._gp.thetas, b._gp.thetas))
    with pytest.raises(ValueError, match="length_prior"):
        GPForward(length_prior="flat")


# -- runs made before the rule ---------------------------------------------------------------------------

def test_a_run_stored_before_the_reach_field_resumes_with_the_rule_it_was_made_with(tmp_path):
    import yaml

    from kickctl.training.lifecycle import resolve_stored_regimen

    tree = _regimen("limits").model_dump(mode="json")   # what a run stores: every field filled in
    assert tree["stages"][0]["reach"] == "limits"
    path = tmp_path / "regimen.yaml"
    path.write_text(yaml.safe_dump(tree))
    assert resolve_stored_regimen(path).regimen.stages[0].reach == "limits"      # stored: kept
    del tree["stages"][0]["reach"]
    path.write_text(yaml.safe_dump(tree))
    assert resolve_stored_regimen(path).regimen.stages[0].reach == "feasibility"  # older: what it meant then


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(8)
