"""The learning loops on worlds with known truth and on the analytic backend."""

import functools

import numpy as np
import pytest

from kickctl.backends.analytic import AnalyticBackend
from kickctl.regimen import Regimen
from kickctl.tasks import STAND
from kickctl.training.episode import train_episode
from tests.support.worlds import LinearWorld


def _stand_regimen(strategy, conditions, *, tolerance=0.01, prowess=1, goal_budget=60, stage_budget=400,
                   demonstrations=None, eta=0.02, mu=0.02, ridge=0.0, walk_step=0.0):
    return Regimen.model_validate({
        "task": "stand", "backend": "analytic", "budget": 2000,
        "learner": {"kind": "lwr", "ridge": ridge},
        "demonstrations": demonstrations or {"source": "backend"},
        "stages": [{"name": "goal", "xf": ["y", "z"], "conditions": conditions, "tolerance": tolerance,
                    "prowess": prowess, "strategy": strategy, "goal_budget": goal_budget,
                    "stage_budget": stage_budget, "eta": eta, "mu": mu,
                    "walk_step": walk_step}],
    })


@pytest.mark.parametrize("strategy", ["zero-beat", "stochastic", "directed-random"])
def test_on_an_affine_world_every_goal_is_hit_at_the_first_attempt(strategy):
    # Least squares of h on xf inverts xf = M h + c exactly (see tests/support/worlds.py), so
    # after the 6 demonstrations every fresh goal must succeed at once: 6 + prowess trials.
    world = LinearWorld()
    reg = _stand_regimen(strategy, {"y": [-0.8, 0.8], "z": [0.2, 0.9]}, tolerance=1e-9, prowess=10)
    recs = []
    res = train_episode(reg, world, np.random.SeedSequence(5), on_trial=recs.append)
    assert res.converged and res.trials_total == 6 + 10
    goals = [r for r in recs if r.kind == "goal"]
    assert len(goals) == 10 and all(r.success and r.error < 1e-9 for r in goals)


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
        if r.kind != "demo":
            per_goal.setdefault(r.goal, []).append(r)
    # each goal: one attempt, then the identical prediction is caught before it runs again
    assert all(len(v) == 1 and not v[0].feasible for v in per_goal.values())


PHASES = {"zero-beat": {None}, "stochastic": {"practice", "demonstrate"}, "directed-random": {"walk", "attempt"}}


GOAL = {"y": -0.4, "z": 0.3}  # low and to the right: outside what either set of demonstrations spans
BACKEND_DEMOS = {"source": "backend"}  # four kicks around the goal centre
PERTURBED = {"perturb": 5, "scale": 0.01}  # the nominal kick and four small perturbations


#: How many of 16 seeds must converge after practising, per loop. Measured over 10 sets of 16
#: seeds (0-31, 100-115, 300-315, 500-515 ... 1000-1015): zero-beat 9-14 (mean 12; its perturbed
#: demonstrations sometimes leave it in a limit cycle, and sometimes the first attempt already
#: succeeds, so it never practises), stochastic and directed random 16 every time.
REACHED = {"zero-beat": 8, "stochastic": 14, "directed-random": 14}


@pytest.mark.parametrize("strategy,demos", [("zero-beat", PERTURBED), ("stochastic", BACKEND_DEMOS),
                                            ("directed-random", BACKEND_DEMOS)])
def test_each_loop_reaches_a_reachable_goal_on_the_analytic_backend(strategy, demos):
    # The first attempt usually misses the 1 cm tolerance, so the loop must practise to get there.
    b = AnalyticBackend(STAND)
    reg = _stand_regimen(strategy, GOAL, tolerance=0.01, demonstrations=demos)
    practised = 0
    for seed in range(16):
        recs = []
        res = train_episode(reg, b, np.random.SeedSequence(seed), on_trial=recs.append)
        # whatever the seed: only the loop's own phases, and a converged run ends on the goal, hit
        phases = {(r.walk or {}).get("phase") for r in recs if r.kind != "demo"}
        assert phases <= PHASES[strategy] | {None}, phases
        if res.converged:
            last = recs[-1]
            assert last.success and last.error < 0.01 and last.xf_target[3:].tolist() == [GOAL["y"], GOAL["z"]]
            practised += any(r.kind == "practice" for r in recs)
    assert practised >= REACHED[strategy], (strategy, practised)


#: A goal zero-beat stalls at from the backend's demonstrations. (GOAL was one until issue 37: there
#: LWR fitted a plane pinned by three of the four demonstrations, the fourth at the bandwidth with a
#: weight of 2.7e-17, and predicted the same kick for ever; a correct fit reaches it in 8 trials.)
STALL = {"y": -0.6, "z": 0.3}


def test_randomness_reaches_a_goal_that_zero_beat_stalls_at():
    # Same goal and demonstrations for the three loops: zero-beat practises at the goal and
    # stops with a reported reason (budget or limit cycle); drawing around the goal
    # (stochastic) or walking toward it (directed random) gets there.
    b = AnalyticBackend(STAND)
    zb_reg = _stand_regimen("zero-beat", STALL, tolerance=0.01, demonstrations=BACKEND_DEMOS, stage_budget=200)
    stalls = {(r.converged, r.trials_total, r.stages[0]["reason"],
               r.stages[0]["goals_failed"] + r.stages[0]["limit_cycles"])
              for r in (train_episode(zb_reg, b, np.random.SeedSequence(seed)) for seed in range(3))}
    # the backend's demonstrations and a fixed goal leave zero-beat nothing to draw: any seed stalls alike
    assert len(stalls) == 1
    converged, zb_trials, reason, given_up = stalls.pop()
    assert not converged and reason.startswith("stage budget") and given_up >= 1
    # Measured over 40 seeds at STALL: both random loops converged every time, in 8-11 (stochastic) and
    # 11-33 (directed random) trials, against zero-beat's 200; asked here of 7 in 8 seeds, with
    # mean trials under half of zero-beat's.
    for strategy in ("stochastic", "directed-random"):
        runs = [train_episode(_stand_regimen(strategy, STALL, tolerance=0.01, demonstrations=BACKEND_DEMOS),
                              b, np.random.SeedSequence(seed)) for seed in range(8)]
        won = [r.trials_total for r in runs if r.converged]
        assert len(won) >= 7 and np.mean(won) < zb_trials / 2, (strategy, won)


FAR = ({"y": -0.9, "z": 0.15}, {"y": -0.9, "z": 0.9})


@functools.lru_cache(maxsize=None)
def _far_goal_runs(strategy, walk_step):
    """(converged, trials) of 16 seeded episodes at each of the FAR goals (zero-beat: walk_step unused)."""
    b = AnalyticBackend(STAND)
    out = []
    for far in FAR:
        for seed in range(16):
            reg = _stand_regimen(strategy, far, tolerance=0.01, goal_budget=150, stage_budget=150,
                                 demonstrations={"perturb": 4, "scale": 0.01}, walk_step=walk_step)
            res = train_episode(reg, b, np.random.SeedSequence(seed))
            out.append((res.converged, res.trials_total))
    return out


#: walk_step -> (at least this many more goals reached than zero-beat, this many fewer mean trials),
#: over the 32 runs. Measured over 13 sets of 16 seeds (0-47, 100-115, 200-215, 500-515 ... 1200-1215):
#: the paper's walk (walk_step 0) reached 1-8 more goals (mean 4.6), with mean trials from 13 fewer
#: to 12 more (no claim); walk_step 0.05 reached 3-11 more (mean 6.6) with 5.5-35 fewer mean trials
#: (mean 20). Asked: no fewer goals, and for walk_step 0.05 more goals in fewer trials.
FAR_MARGINS = {0.0: (0, None), 0.05: (1, 0.0)}


@pytest.mark.parametrize("walk_step", [0.0, 0.05])
def test_directed_random_reaches_far_goals_where_zero_beat_fails(walk_step):
    # Demonstrations: small seeded perturbations of the nominal kick at the goal centre.
    # The goals are near the left corners, far outside what they span, where the kick is
    # strongly nonlinear (low: the ball skims the ground; high: loft saturates): zero-beat's
    # one long extrapolation lands where it cannot recover, the directed walk gets there
    # in steps. walk_step 0 is the paper's walk, 0.05 the walk that steps toward the goal.
    zb, dr = _far_goal_runs("zero-beat", 0.0), _far_goal_runs("directed-random", walk_step)
    more, fewer = FAR_MARGINS[walk_step]
    wins = {k: sum(c for c, _ in runs) for k, runs in (("zb", zb), ("dr", dr))}
    trials = {k: float(np.mean([t for _, t in runs])) for k, runs in (("zb", zb), ("dr", dr))}
    assert wins["dr"] >= wins["zb"] + more, (wins, trials)
    if fewer is not None:
        assert trials["dr"] < trials["zb"] - fewer, (wins, trials)


def test_the_paper_walk_without_randomness_stays_where_it_started():
    # walk_step = 0 is the paper's walk: draws centred on the walk point. With eta = mu = 0
    # every draw is the walk point itself, so it only creeps (by what re-fitting the same
    # point changes) and never gets near a far goal: randomness is what moves it. With the
    # backend's (fixed) demonstrations nothing is left to draw, so the seed changes nothing.
    b = AnalyticBackend(STAND)
    reg = _stand_regimen("directed-random", {"y": -0.9, "z": 0.1}, tolerance=0.01, eta=0.0, mu=0.0,
                         demonstrations=BACKEND_DEMOS, goal_budget=30, stage_budget=30)
    walks = set()
    for seed in range(3):
        recs = []
        res = train_episode(reg, b, np.random.SeedSequence(seed), on_trial=recs.append)
        assert not res.converged
        walks.add(tuple(r.walk["distance"] for r in recs if r.kind == "practice"))
    assert len(walks) == 1
    d = walks.pop()
    assert len(d) > 10 and d[-1] > 0.95 * d[0] > 0.3


def test_spread_goals_land_where_the_memory_is_thinnest():
    # 'spread' picks, of 8 uniform candidates, the one farthest from every stored experience.
    # Measured from the log: the distance from each fresh goal to the nearest experience
    # before it must be larger, on average, than for uniform goals (same seeds and world).
    # Over 8 seeds the ratio measured 1.42-1.70 on 8 sets of seeds (0-23, 100-107, 500-507 ...
    # 800-807; spread's mean gap was the larger in 63 of their 64 seeds); asked here: 1.2.
    from kickctl.learning.memory import Memory

    b = AnalyticBackend(STAND)
    gaps = {}
    for sampling in ("uniform", "spread"):
        g = []
        for seed in range(8):
            d = _stand_regimen("directed-random", {"y": [-0.9, 0.9], "z": [0.15, 0.9]}, tolerance=0.03,
                               prowess=8).model_dump()
            d["stages"][0]["goal_sampling"] = sampling
            recs = []
            train_episode(Regimen.model_validate(d), b, np.random.SeedSequence(seed), on_trial=recs.append)
            mem, seen = Memory([2.0, 1.0], 4), set()
            for r in recs:
                if r.kind == "goal" and r.goal not in seen and len(mem):
                    seen.add(r.goal)
                    g.append(mem.nearest(r.xf_target[3:], 1)[0][0])
                if r.feasible:
                    mem.add(r.xf[3:], r.h)
        gaps[sampling] = float(np.mean(g))
    assert gaps["spread"] > 1.2 * gaps["uniform"], gaps


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(9)
