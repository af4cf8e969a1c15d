"""The learning loops on worlds with known truth and on the analytic backend."""

import numpy as np
import pytest

from kickctl.backends.analytic import AnalyticBackend
from kickctl.learning.episode import train_episode
from kickctl.regimen import Regimen
from kickctl.tasks import STAND
from worlds import LinearWorld


def _stand_regimen(strategy, conditions, *, tolerance=0.01, prowess=1, goal_budget=60, stage_budget=400,
                   demonstrations=None, eta=0.02, mu=0.02, ridge=0.0, walk_step=0.0):
    return Regimen.model_validate({
        "task": "stand", "backend": "analytic", "budget": 2000,
        "learner": {"ridge": ridge},
        "demonstrations": demonstrations or {"source": "backend"},
        "stages": [{"name": "goal", "xf": ["y", "z"], "conditions": conditions, "tolerance": tolerance,
                    "prowess": prowess, "strategy": strategy, "goal_budget": goal_budget,
                    "stage_budget": stage_budget, "eta": eta, "mu": mu,
                    "walk_step": walk_step}],
    })


@pytest.mark.parametrize("strategy", ["zero-beat", "stochastic", "directed-random"])
def test_on_an_affine_world_every_goal_is_hit_at_the_first_attempt(strategy):
    # Least squares of h on xf inverts xf = M h + c exactly (see tests/worlds.py), so
    # after the 6 demonstrations every fresh goal must succeed at once: 6 + prowess trials.
    world = LinearWorld()
    reg = _stand_regimen(strategy, {"y": [-0.8, 0.8], "z": [0.2, 0.9]}, tolerance=1e-9, prowess=10)
    recs = []
    res = train_episode(reg, world, np.random.SeedSequence(5), on_trial=recs.append)
    assert res.converged and res.trials_total == 6 + 10
    goals = [r for r in recs if r["kind"] == "goal"]
    assert len(goals) == 10 and all(r["success"] and r["error"] < 1e-9 for r in goals)


def test_zero_beat_reports_a_limit_cycle_instead_of_repeating_for_ever():
    # The goal needs |h| > fence: every attempt misses, misses are not stored, so the
    # prediction cannot change; the loop must stop after seeing the same trajectory twice.
    world = LinearWorld(fence=0.5)
    reg = _stand_regimen("zero-beat", {"y": 1.5, "z": 1.5}, goal_budget=50, stage_budget=120)
    recs = []
    res = train_episode(reg, world, np.random.SeedSequence(0), on_trial=recs.append)
    assert not res.converged
    stage = res.stages[0]
    assert stage["limit_cycles"] >= 1 and stage["reason"].startswith("stage budget")
    per_goal = {}
    for r in recs:
        if r["kind"] != "demo":
            per_goal.setdefault(r["goal"], []).append(r)
    # each goal: one attempt, then the identical prediction is caught before it runs again
    assert all(len(v) == 1 and not v[0]["feasible"] for v in per_goal.values())


PHASES = {"zero-beat": {None}, "stochastic": {"practice", "demonstrate"}, "directed-random": {"walk", "attempt"}}


GOAL = {"y": -0.4, "z": 0.3}  # low and to the right: outside what either set of demonstrations spans
BACKEND_DEMOS = {"source": "backend"}  # four kicks around the goal centre
PERTURBED = {"perturb": 5, "scale": 0.01}  # the nominal kick and four small perturbations


@pytest.mark.parametrize("strategy,demos", [("zero-beat", PERTURBED), ("stochastic", BACKEND_DEMOS),
                                            ("directed-random", BACKEND_DEMOS)])
def test_each_loop_reaches_a_reachable_goal_on_the_analytic_backend(strategy, demos):
    # The first attempt misses the 1 cm tolerance, so the loop must practise to get there.
    b = AnalyticBackend(STAND)
    reg = _stand_regimen(strategy, GOAL, tolerance=0.01, demonstrations=demos)
    for seed in range(3):
        recs = []
        res = train_episode(reg, b, np.random.SeedSequence(seed), on_trial=recs.append)
        assert res.converged, (strategy, seed, res.stages)
        assert any(r["kind"] == "practice" for r in recs), "the loop never ran"
        phases = {(r["walk"] or {}).get("phase") for r in recs if r["kind"] != "demo"}
        assert phases <= PHASES[strategy] | {None}, phases
        last = recs[-1]
        assert last["success"] and last["error"] < 0.01 and last["xf_target"][3:] == [GOAL["y"], GOAL["z"]]


def test_randomness_reaches_a_goal_that_zero_beat_stalls_at():
    # Same goal and demonstrations for the three loops: zero-beat practises at the goal and
    # stops with a reported reason (budget or limit cycle); drawing around the goal
    # (stochastic) or walking toward it (directed random) gets there, every seed.
    b = AnalyticBackend(STAND)
    for seed in range(3):
        zb = train_episode(_stand_regimen("zero-beat", GOAL, tolerance=0.01, demonstrations=BACKEND_DEMOS,
                                          stage_budget=200), b, np.random.SeedSequence(seed))
        assert not zb.converged and zb.stages[0]["reason"].startswith("stage budget")
        assert zb.stages[0]["goals_failed"] + zb.stages[0]["limit_cycles"] >= 1
        for strategy in ("stochastic", "directed-random"):
            res = train_episode(_stand_regimen(strategy, GOAL, tolerance=0.01, demonstrations=BACKEND_DEMOS),
                                b, np.random.SeedSequence(seed))
            assert res.converged and res.trials_total < zb.trials_total


@pytest.mark.parametrize("walk_step", [0.0, 0.05])
def test_directed_random_reaches_far_goals_where_zero_beat_fails(walk_step):
    # Demonstrations: small seeded perturbations of the nominal kick at the goal centre.
    # The goals are near the left corners, far outside what they span, where the kick is
    # strongly nonlinear (low: the ball skims the ground; high: loft saturates): zero-beat's
    # one long extrapolation lands where it cannot recover, the directed walk gets there
    # in steps. Measured over 8 seeded (deterministic) runs per goal; walk_step 0 is the
    # paper's walk, 0.05 the walk that steps toward the goal.
    b = AnalyticBackend(STAND)
    out = {}
    for strategy in ("zero-beat", "directed-random"):
        wins, trials = 0, []
        for far in ({"y": -0.9, "z": 0.15}, {"y": -0.9, "z": 0.9}):
            for seed in range(8):
                reg = _stand_regimen(strategy, far, tolerance=0.01, goal_budget=150, stage_budget=150,
                                     demonstrations={"perturb": 4, "scale": 0.01}, walk_step=walk_step)
                res = train_episode(reg, b, np.random.SeedSequence(seed))
                wins += res.converged
                trials.append(res.trials_total)
        out[strategy] = (wins, float(np.mean(trials)))
    zb, dr = out["zero-beat"], out["directed-random"]
    assert dr[0] >= zb[0] + 4, out
    assert dr[1] < zb[1] - 20, out


def test_the_paper_walk_without_randomness_stays_where_it_started():
    # walk_step = 0 is the paper's walk: draws centred on the walk point. With eta = mu = 0
    # every draw is the walk point itself, so it only creeps (by what re-fitting the same
    # point changes) and never gets near a far goal: randomness is what moves it.
    b = AnalyticBackend(STAND)
    reg = _stand_regimen("directed-random", {"y": -0.9, "z": 0.1}, tolerance=0.01, eta=0.0, mu=0.0,
                         demonstrations={"perturb": 4, "scale": 0.01}, goal_budget=30, stage_budget=30)
    recs = []
    res = train_episode(reg, b, np.random.SeedSequence(0), on_trial=recs.append)
    assert not res.converged
    d = [r["walk"]["distance"] for r in recs if r["kind"] == "practice"]
    assert len(d) > 10 and d[-1] > 0.95 * d[0] > 0.3


def test_spread_goals_land_where_the_memory_is_thinnest():
    # 'spread' picks, of 8 uniform candidates, the one farthest from every stored experience.
    # Measured from the log: the distance from each fresh goal to the nearest experience
    # before it must be larger, on average, than for uniform goals (same seeds and world).
    from kickctl.learning.memory import Memory

    b = AnalyticBackend(STAND)
    gaps = {}
    for sampling in ("uniform", "spread"):
        g = []
        for seed in range(3):
            d = _stand_regimen("directed-random", {"y": [-0.9, 0.9], "z": [0.15, 0.9]}, tolerance=0.03,
                               prowess=8).model_dump()
            d["stages"][0]["goal_sampling"] = sampling
            recs = []
            train_episode(Regimen.model_validate(d), b, np.random.SeedSequence(seed), on_trial=recs.append)
            mem, seen = Memory([2.0, 1.0], 4), set()
            for r in recs:
                if r["kind"] == "goal" and r["goal"] not in seen and len(mem):
                    seen.add(r["goal"])
                    g.append(mem.nearest(r["xf_target"][3:], 1)[0][0])
                if r["feasible"]:
                    mem.add(r["xf"][3:], r["h"])
        gaps[sampling] = float(np.mean(g))
    assert gaps["spread"] > 1.2 * gaps["uniform"], gaps  # measured: 0.240 against 0.183
