"""Informative goal selection (kickctl.learning.design) against brute force on toy memories."""

import math

import numpy as np
import pytest

from kickctl.learning.design import INFORMATIVE_CANDIDATES, most_informative, predicted_error
from kickctl.learning.features import design_matrix
from kickctl.learning.memory import Memory
from kickctl.learning.params import LWRParams

EXACT = LWRParams(ridge=0.0)


def _grid_memory(noise_of, rng, n=24):
    """A memory on a regular n x n grid of [0, 1]^2 with h = affine + noise of amplitude noise_of(u)."""
    mem = Memory([1.0, 1.0], 2)
    g = (np.arange(n) + 0.5) / n
    for a in g:
        for b in g:
            u = np.array([a, b])
            h = np.array([1.0 + 2.0 * a - b, 0.5 * a + 3.0 * b]) + noise_of(u) * rng.standard_normal(2)
            mem.add(u, h)
    return mem


def _brute_loo(mem, info):
    """Weighted mean squared leave-one-out residual over the fit's neighbourhood, by refitting without
    each point (one weighted least-squares solve per point, the fit's own weights)."""
    rows, w = np.asarray(info["rows"]), np.asarray(info["weights"])
    U = np.array([mem.input(r) for r in rows])
    H = np.array([mem._h[r] for r in rows])
    A = design_matrix(U, U[0], 1)
    total = 0.0
    for i in range(len(rows)):
        keep = np.arange(len(rows)) != i
        sw = np.sqrt(w[keep])[:, None]
        beta = np.linalg.lstsq(sw * A[keep], sw * H[keep], rcond=None)[0]
        r = H[i] - A[i] @ beta
        total += w[i] * float(r @ r)
    return total / w.sum()


def test_a_learner_that_predicts_its_error_is_taken_at_its_word():
    assert predicted_error({"predicted_error": 0.25, "press": 4.0, "query_leverage": 1.0}) == 0.25


def test_lwr_predicted_error_is_the_root_of_press_times_query_leverage():
    assert predicted_error({"press": 0.04, "query_leverage": 0.25}) == pytest.approx(0.1)
    assert predicted_error({"press": math.inf, "query_leverage": 0.1}) == math.inf
    with pytest.raises(ValueError, match="predicted_error"):
        predicted_error({"k": 3})


def test_informative_picks_the_candidate_whose_brute_force_leave_one_out_error_is_largest():
    # four quadrants with different noise; candidates at the same place of the grid in each quadrant,
    # so the geometry (leverage) is alike and the ranking is the neighbourhoods' leave-one-out error
    levels = {(0, 0): 0.01, (0, 1): 0.08, (1, 0): 0.03, (1, 1): 0.002}
    rng = np.random.default_rng(5)
    mem = _grid_memory(lambda u: levels[(int(u[0] > 0.5), int(u[1] > 0.5))], rng)
    candidates = [np.array([0.25 + 0.5 * i, 0.25 + 0.5 * j]) for i in (0, 1) for j in (0, 1)]
    infos = [mem.predict(c, EXACT)[1] for c in candidates]
    brute = [_brute_loo(mem, info) for info in infos]
    for info, b in zip(infos, brute):
        assert info["press"] == pytest.approx(b, rel=1e-8)
    pick = most_informative([predicted_error(i) for i in infos], [True] * 4)
    assert pick == int(np.argmax(brute)) == 1
    assert np.argsort([predicted_error(i) for i in infos]).tolist() == np.argsort(brute).tolist()


def test_query_leverage_is_the_estimates_variance_factor_by_brute_force():
    # the estimate is linear in the outputs, y(q) = sum_i l_i h_i; its smoother weights l_i, found by
    # nudging one output at a time, give the variance of the estimate under outputs of one noise variance,
    # that variance times sum_i l_i^2 (the kernel's weights localise the fit; they are not precisions)
    rng = np.random.default_rng(2)
    U = rng.random((30, 2))
    H = U @ [[1.0], [-2.0]] + 0.1 * rng.standard_normal((30, 1))
    params = LWRParams(neighbors=20, ridge=0.0)
    q = np.array([1.3, 0.4])  # outside the data
    mem = Memory([1.0, 1.0], 1)
    for u, h in zip(U, H):
        mem.add(u, h)
    y0, info = mem.predict(q, params)
    ell = []
    for r in info["rows"]:
        nudged = Memory([1.0, 1.0], 1)
        for j, (u, h) in enumerate(zip(U, H)):
            nudged.add(u, h + (1.0 if j == r else 0.0))
        ell.append(float(nudged.predict(q, params)[0][0] - y0[0]))
    w = np.asarray(info["weights"])
    pos = w > 0
    assert np.allclose(np.asarray(ell)[~pos], 0.0, atol=1e-9)
    assert info["query_leverage"] == pytest.approx(float(np.sum(np.asarray(ell) ** 2)), rel=1e-6)


@pytest.mark.parametrize("kernel", ["tricube", "gaussian"])
def test_a_common_scale_of_the_weights_changes_neither_the_fit_nor_its_predicted_error(monkeypatch, kernel):
    # what a local fit estimates, and how sure it is, depends on the weights' ratios only: scaling every
    # weight by 1e-8 (as the tricube does to points near the bandwidth) must change nothing but rounding
    import kickctl.learning.lwr as lwr

    rng = np.random.default_rng(3)
    X = rng.random((40, 2))
    Y = np.c_[X @ [1.0, -2.0], X @ [0.5, 3.0]] + 0.05 * rng.standard_normal((40, 2))
    q = np.array([0.4, 0.7])
    dist = np.linalg.norm(X - q, axis=1)
    o = np.argsort(dist)
    params = LWRParams(kernel=kernel, ridge=0.0)
    y1, i1 = lwr.local_fit(X[o], Y[o], dist[o], q, params)
    real = lwr.kernel_weights
    monkeypatch.setattr(lwr, "kernel_weights", lambda *a, **k: 1e-8 * real(*a, **k))
    y2, i2 = lwr.local_fit(X[o], Y[o], dist[o], q, params)
    assert i2["k"] == i1["k"]
    assert np.allclose(y2, y1, rtol=1e-9, atol=1e-12)
    assert i2["press"] == pytest.approx(i1["press"], rel=1e-6)
    assert i2["query_leverage"] == pytest.approx(i1["query_leverage"], rel=1e-6)
    assert predicted_error(i2) == pytest.approx(predicted_error(i1), rel=1e-6)


def test_predicted_error_grows_as_the_query_leaves_the_data(global_random_seed):
    rng = np.random.default_rng(global_random_seed)
    mem = _grid_memory(lambda u: 0.02, rng, n=10)

    def err(x):
        return predicted_error(mem.predict(np.array([x, 0.47]), EXACT)[1])

    # (queries off the grid's cell centres: one equidistant from its neighbours is the case of
    # test_the_predicted_error_does_not_depend_on_ties_at_the_bandwidth)
    inside = [err(x) for x in (0.52, 0.81)]
    outside = [err(x) for x in (1.1, 1.5, 2.5)]  # the data end at 0.95
    # Each outside query is less certain than every inside one, and 1.5 data widths out by far. Not "10x"
    # at every outside query, as this test said for one seed: 0.15 beyond the data, where PRESS takes a
    # large neighbourhood, the query's leverage is only 2-10 times an inside one's, and the ratio of the
    # errors was 1.13 at least over seeds 0-99 (median 2.4). At 2.5 it was 7.3 at least (median 19): an
    # affine fit over data of width 0.9 has a variance about 1 + 12 (2 / 0.9)^2 = 60 times larger 2 away from
    # their centre than at it, an error about 8 times (until issue 37 the leverage's 1 / weight made it 31.5).
    assert min(outside) > max(inside)
    assert outside[-1] > 5 * max(inside)


def test_the_predicted_error_does_not_depend_on_ties_at_the_bandwidth():
    # seed 57 of the grid memory: at (0.5, 0.5), the centre of a grid cell, PRESS picked k = 4 before issue
    # 37, the cell's corners, all at the bandwidth: weights 2.7e-17, query leverage 9e15, predicted error
    # 2.3e6; 0.02 away (no tie) it is 0.007.
    mem = _grid_memory(lambda u: 0.02, np.random.default_rng(57), n=10)
    at_tie = predicted_error(mem.predict(np.array([0.5, 0.5]), EXACT)[1])
    beside = predicted_error(mem.predict(np.array([0.52, 0.47]), EXACT)[1])
    assert at_tie < 10 * beside, (at_tie, beside)


def test_a_candidate_beyond_the_parameter_box_ranks_below_every_one_inside():
    assert most_informative([0.1, 5.0, 0.3, math.inf], [True, False, True, False]) == 2
    assert most_informative([0.1, 5.0, 0.3], [False, False, False]) == 1  # none inside: the largest
    assert most_informative([0.2, 0.2], [True, True]) == 0  # the first of equals
    with pytest.raises(ValueError):
        most_informative([0.1], [True, False])


def test_both_rules_draw_the_stages_goal_candidates_default_eight():
    from kickctl.regimen.schema import StageSpec

    assert INFORMATIVE_CANDIDATES == StageSpec.model_fields["goal_candidates"].default == 8


@pytest.mark.parametrize("k", [2, 20])
def test_a_forward_model_ranks_reachable_candidates_by_its_outcome_uncertainty(monkeypatch, k):
    # gp-forward: each of the goal_candidates candidates is scored by the norm of the latent std of the
    # outcome of the kick it would send, among those it predicts within the tolerance; checked against the
    # candidates' own one-at-a-time predictions (stage_output) of the live model at that moment
    pytest.importorskip("sklearn")
    import kickctl.training.episode as episode
    import kickctl.training.goals as goals
    from kickctl.backends.analytic import AnalyticBackend
    from kickctl.regimen import load_regimen
    from kickctl.tasks import STAND

    seen = []
    real_draw = goals.draw_goal

    def draw(plan, stack, rng):
        state = rng.bit_generator.state
        calls = []
        monkeypatch.setattr(goals, "most_informative", lambda e, i: calls.append((list(e), list(i))) or
                            most_informative(e, i))
        goal = real_draw(plan, stack, rng)
        after = rng.bit_generator.state
        rng.bit_generator.state = state
        cands = [plan.draw_goal(rng) for _ in range(plan.spec.goal_candidates)]
        assert rng.bit_generator.state == after  # the rule drew exactly the candidates
        infos = [stack.stage_output(plan.index, x0, xf)[1] for x0, xf in cands]
        (errors, inside), = calls
        np.testing.assert_allclose(errors, [np.linalg.norm(i["std"]) for i in infos], rtol=1e-6, atol=1e-12)
        assert inside == [i["residual"] < plan.spec.tolerance for i in infos]
        seen.append(len(errors))
        return goal

    monkeypatch.setattr(episode, "draw_goal", draw)
    reg = load_regimen("regimens/stand-kick.yaml", ["backend=analytic", "stages.0.goal_sampling=informative",
                                                    f"stages.0.goal_candidates={k}", "budget=40",
                                                    "learner={kind: gp-forward, starts: 2}"])
    episode.train_episode(reg, AnalyticBackend(STAND), np.random.SeedSequence(6))
    assert len(seen) >= 2 and set(seen) == {k}


def test_an_informative_episode_asks_the_rule_once_per_fresh_goal_with_every_candidate(monkeypatch):
    # once per goal trial, with the 8 candidates' predicted errors and box flags; the pick is the
    # largest predicted error inside the box
    import kickctl.training.episode as episode
    import kickctl.training.goals as goals
    from kickctl.backends.analytic import AnalyticBackend
    from kickctl.regimen import load_regimen
    from kickctl.tasks import STAND

    calls = []
    real = goals.most_informative

    def spy(errors, inside):
        pick = real(errors, inside)
        calls.append((list(errors), list(inside), pick))
        return pick

    monkeypatch.setattr(goals, "most_informative", spy)
    reg = load_regimen("regimens/stand-kick.yaml", ["backend=analytic", "stages.0.goal_sampling=informative",
                                                    "budget=60"])
    recs = []
    episode.train_episode(reg, AnalyticBackend(STAND), np.random.SeedSequence(4), on_trial=recs.append)
    goals = [r for r in recs if r.kind == "goal"]
    assert len(calls) == len(goals) > 3
    for errors, inside, pick in calls:
        assert len(errors) == INFORMATIVE_CANDIDATES and all(e >= 0 for e in errors)
        assert inside[pick] or not any(inside)
        assert errors[pick] == max(e for e, i in zip(errors, inside) if i == inside[pick])


@pytest.mark.parametrize("seed", [2, 11, 23])
def test_informative_goals_with_a_gp_learner_rank_candidates_by_its_posterior_uncertainty(monkeypatch, seed):
    # the peers' GP inverse model says how wrong it expects to be (its posterior std over the prior's,
    # root-sum-square over the h components): the rule ranks the candidates by that number
    pytest.importorskip("sklearn")
    import kickctl.training.episode as episode
    import kickctl.training.goals as goals
    from kickctl.backends.analytic import AnalyticBackend
    from kickctl.regimen import load_regimen
    from kickctl.tasks import STAND

    seen = []
    real = goals.most_informative
    monkeypatch.setattr(goals, "most_informative", lambda e, i: seen.append(list(e)) or real(e, i))
    reg = load_regimen("regimens/stand-kick.yaml", ["backend=analytic", "stages.0.goal_sampling=informative",
                                                    "learner={kind: gp-inverse, n_restarts_optimizer: 0}",
                                                    "budget=60"])
    recs = []
    res = episode.train_episode(reg, AnalyticBackend(STAND), np.random.SeedSequence(seed), on_trial=recs.append)
    assert len(seen) > 3 and all(len(e) == INFORMATIVE_CANDIDATES for e in seen)
    n_h = len(res.model.stack.h_idx[0])
    assert all(0 <= x <= math.sqrt(n_h) + 1e-9 for e in seen for x in e)  # knowing nothing: sqrt(n_h)
    assert len({round(x, 12) for x in seen[-1]}) > 1  # it tells candidates apart
    # the same numbers come out of the finished model's learner at fresh points: far from every trial
    # it is less certain than at a trained goal
    stack = res.model.stack
    trained = next(r for r in reversed(recs) if r.kind == "goal" and r.feasible)
    at_trial = stack.stage_output(0, (), trained.xf)[1]["predicted_error"]
    far = stack.stage_output(0, (), res.model.full_target({"y": 3.0, "z": 2.5}))[1]["predicted_error"]
    assert far > at_trial
