"""One conformance suite every learner kind must pass (as tests/backends/test_contract.py does for backends,
and scikit-learn's ``parametrize_with_checks`` for estimators).

The kinds are every ``learner.kind`` the regimen schema knows (:data:`kickctl.regimen.schema.LEARNERS`) but
the RL and ES peers (:data:`~kickctl.regimen.schema.RL_KINDS`, tests/training/test_rl.py), and
the ``strategy: creps`` stages' policy; a kind added to the schema without a case here fails
:func:`test_every_learner_kind_has_a_case`. Each kind is used one-stage (the stand, analytic backend) and
stage-wise (the paper's four rolling stages, analytic backend; for C-REPS its third stage). Each case checks:

* the model rebuilt from the first t records of a log is the live model after t trials (the episode stopped
  there): the same predictions, bit for bit (one machine), at every stage;
* its kicks stay inside the parameter box, and a learner that is given its box (``uses_box``) answers
  inside it before any clipping, for targets inside and far outside the conditions;
* its output is finite on degenerate memories: empty, one record, exact repeats, one input repeated with
  different h, all-identical x0, collinear points, a constant output (zero spread);
* a pickled model predicts, and goes on learning, as the original.

The episodes are short (budgets of 20-30 trials, no optimiser restarts) so that the whole suite stays a few
seconds.
"""

from __future__ import annotations

import functools
import math
import pickle

import numpy as np
import pytest

from kickctl.evaluation import rebuild_model
from kickctl.learning.stages import StageStack, make_plans
from kickctl.record import read_back
from kickctl.regimen import load_regimen
from kickctl.regimen.schema import LEARNERS, RL_KINDS
from kickctl.tasks import ROLLING, STAND
from kickctl.training.episode import train_episode

pytest.importorskip("sklearn")

#: learner kind -> the regimen's learner (small and fast: no optimiser restarts, an early first refit)
LEARNER_SETS = {
    "lwr": ["learner={kind: lwr}"],
    "gp-inverse": ["learner={kind: gp-inverse, n_restarts_optimizer: 0, refit_start: 6}"],
    "gp-forward": ["learner={kind: gp-forward, n_restarts_optimizer: 0, starts: 2, data_starts: 1, refit_start: 6}"],
    # (the bo extra; the smallest acquisition settings and one hyper-parameter fit in a short episode)
    "botorch": ["learner={kind: botorch, num_restarts: 1, raw_samples: 16, mc_samples: 16, refit_start: 6, "
                "refit_growth: 4.0}"],
}
CREPS = "creps"
#: the stage budgets that take a short episode through all four rolling stages
FOUR_STAGES = ["stages.0.stage_budget=8", "stages.1.stage_budget=8", "stages.2.stage_budget=8", "budget=30"]
#: (a batch of 12 over the stand's 6 quadratic value features: with 8 the dual's eta runs to its floor, the KL
#: bound inactive, and each update takes 0.5-0.9 s of L-BFGS-B instead of 10 ms)
CREPS_STAND = ("stages=[{name: goal, xf: [y, z], conditions: {y: [-0.9, 0.9], z: [0.1, 0.9]}, tolerance: 0.05, "
               "strategy: creps, creps: {batch: 12, batches: 2, std: 0.05}}]")
CREPS_THIRD = ("stages.2={name: height, xf: [z], conditions: {z: [0.1, 2.3], y: 0.0}, tolerance: 0.3, "
               "strategy: creps, creps: {batch: 5, batches: 2, std: 0.05}, demonstrations: {perturb: 6, scale: 0.03}}")
USES = ("one-stage", "stage-wise")
KINDS = (*LEARNER_SETS, CREPS)
#: BoTorch stage-wise is left out: its stage-wise path is the forward learners' (gp-forward runs it), and with
#: BoTorch's fits and acquisition it cost 50 s of the suite; BoTorch's own code runs in its one-stage case,
#: whose episode is 16 trials (the others' 25: 62 s of the suite went to BoTorch's one-stage case at 25)
CASES = [f"{kind}/{use}" for kind in KINDS for use in USES if (kind, use) != ("botorch", "stage-wise")]
SEED = 3


@functools.lru_cache(maxsize=None)
def _regimen(case: str):
    """(regimen, task) of a case (cached: a regimen is immutable, and loading one is 10 ms)."""
    kind, use = case.split("/")
    if use == "one-stage":
        sets = [CREPS_STAND] if kind == CREPS else [*LEARNER_SETS[kind], "stages.0.tolerance=0.002",
                                                    f"budget={16 if kind == 'botorch' else 25}"]
        return load_regimen("regimens/stand-kick.yaml", ["backend=analytic", *sets]), STAND
    # (C-REPS's stage runs all its 16 trials: a budget of 36 leaves the last stage its 6 demonstrations)
    sets = ["learner={kind: lwr}", *FOUR_STAGES, CREPS_THIRD, "budget=36"] if kind == CREPS \
        else [*LEARNER_SETS[kind], *FOUR_STAGES]
    return load_regimen("regimens/paper-4stage.yaml", ["backend=analytic", *sets]), ROLLING


def _train(reg, backend, stop_at=None):
    records = []
    should_stop = None if stop_at is None else (lambda: len(records) >= stop_at)
    res = train_episode(reg, backend, np.random.SeedSequence(SEED), on_trial=records.append, should_stop=should_stop)
    return res, read_back(records)


def _queries(task, n=2, seed=0):
    """(x0, full xf target) pairs: drawn inside the task's ranges, and corners well beyond them."""
    rng = np.random.default_rng(seed)
    xf_lo, xf_hi = np.array([c.low for c in task.xf]), np.array([c.high for c in task.xf])
    x0_lo, x0_hi = np.array([c.low for c in task.x0]), np.array([c.high for c in task.x0])
    out = [(rng.uniform(x0_lo, x0_hi), rng.uniform(xf_lo, xf_hi)) for _ in range(n)]
    span = xf_hi - xf_lo
    out += [(x0_lo, xf_lo - span), (x0_hi, xf_hi + span)]   # extrapolation: a full range beyond each end
    return out


def _answers(model, task) -> list[bytes]:
    """The model's kick (the sum of every stage's output) and the last stage's output and predicted error at
    each query, as bytes."""
    out = []
    stack = model.stack
    last = len(stack.plans) - 1
    for x0, xf in _queries(task):
        out.append(model.predict(x0, xf).tobytes())
        y, info = stack.stage_output(last, x0, xf)
        out += [np.asarray(y, float).tobytes(), np.float64(info["predicted_error"]).tobytes()]
    return out


@pytest.fixture(scope="module", params=CASES)
def episode(request):
    """(case, regimen, task, backend, records, result) of one short episode of the case."""
    reg, task = _regimen(request.param)
    backend = request.getfixturevalue(f"analytic_{task.name}")
    res, records = _train(reg, backend)
    assert len(records) >= 15
    assert {r.stage for r in records} == set(range(len(reg.stages)))   # every stage learned from, in order
    return request.param, reg, task, backend, records, res


def test_every_learner_kind_has_a_case():
    # a new kind in the schema needs a case here; the RL and ES peers, which drive whole episodes and are
    # rebuilt from policy checkpoints, not from the records, have theirs in test_rl_peers.py
    assert set(LEARNER_SETS) == set(LEARNERS) - set(RL_KINDS)
    for case in CASES:
        reg, _ = _regimen(case)
        kind = case.split("/")[0]
        used = {CREPS if st.strategy == "creps" else reg.learner_for(st).kind for st in reg.stages}
        assert kind in used, case
        assert (len(reg.stages) > 1) == case.endswith("stage-wise"), case


def _cut_points(records):
    """Trial counts to stop at: just after the first stage's first practice, and in the middle of the last stage
    (one-stage: in the middle of the episode), when earlier stages are frozen below it."""
    first_practice = next(r.trial for r in records if r.kind != "demo")
    last = [r.trial for r in records if r.stage == records[-1].stage]
    later = (last[0] + len(records)) // 2 if records[-1].stage > 0 else len(records) // 2
    return sorted({first_practice + 1, later} - {len(records)})


def test_the_model_rebuilt_from_the_first_t_records_is_the_live_model_after_t_trials(episode):
    case, reg, task, backend, records, res = episode
    rebuilt = rebuild_model(reg, task, backend.h_space, records)
    assert _answers(rebuilt, task) == _answers(res.model, task), case
    for t in _cut_points(records):
        live, prefix = _train(reg, backend, stop_at=t)
        assert live.status == "interrupted" and prefix == records[:t], (case, t)
        rebuilt = rebuild_model(reg, task, backend.h_space, records, trials=t)
        assert _answers(rebuilt, task) == _answers(live.model, task), (case, t)


def test_kicks_stay_inside_the_parameter_box(episode):
    case, reg, task, backend, records, res = episode
    space = backend.h_space
    low, high = np.asarray(space.low, float), np.asarray(space.high, float)
    model = res.model
    stack = model.stack
    for x0, xf in _queries(task, n=4, seed=1):
        h = model.predict(x0, xf)
        assert np.all(np.isfinite(h)) and np.all(h >= low) and np.all(h <= high), (case, h)
        for i, learner in enumerate(stack.learners):
            if len(stack.memories[i]) == 0 and learner.uses_memory:
                continue
            out, _ = stack.stage_output(i, x0, xf)
            kick, _ = stack.kick(i, x0, xf, out)
            assert np.all(kick >= low) and np.all(kick <= high), (case, i)
            if learner.uses_box:  # answered inside its box, before any clipping
                total = stack.base(i, x0, xf) + out
                tol = 1e-12 * (high - low)
                assert np.all(total >= low - tol) and np.all(total <= high + tol), (case, i, total)


def test_a_pickled_model_predicts_and_learns_as_the_original(episode):
    case, reg, task, backend, records, res = episode
    full = _answers(res.model, task)
    assert _answers(pickle.loads(pickle.dumps(res.model)), task) == full, case
    t = len(records) // 2
    half = rebuild_model(reg, task, backend.h_space, records, trials=t)
    half.predict(*_queries(task)[0])  # queried before pickling: what it holds then (fits, caches) is carried too
    copy = pickle.loads(pickle.dumps(half))
    for model in (half, copy):
        model.extend(records[t:])
    assert _answers(copy, task) == _answers(half, task) == full, case


# ----------------------------------------------------------------- degenerate memories
DEGENERATE = ("empty", "one record", "exact repeats", "one input, several h", "identical x0", "collinear",
              "zero spread")
N_RECORDS = 10   # past the GP's first hyper-parameter optimisation (refit_start 6)
N_DEMOS = 3      # the first records are demonstrations (C-REPS's initial policy); then, for C-REPS, one batch


def _degenerate(case: str, plan, low, high, n: int = N_RECORDS):
    """``n`` (u, h, error) records of the kind ``case`` names, in the stage's input ranges and h box."""
    rng = np.random.default_rng(7)
    d, p = plan.input_low.size, low.size
    U = rng.uniform(plan.input_low, plan.input_high, (n, d))
    H = rng.uniform(low, high, (n, p))
    if case == "empty":
        U, H = U[:0], H[:0]
    elif case == "one record":
        U, H = U[:1], H[:1]
    elif case == "exact repeats":
        U, H = np.repeat(U[:1], n, 0), np.repeat(H[:1], n, 0)
    elif case == "one input, several h":
        U = np.repeat(U[:1], n, 0)
    elif case == "identical x0":
        U[:, : max(plan.n_x0, 1)] = U[0, : max(plan.n_x0, 1)]   # (the stand has no x0: its first input)
    elif case == "collinear":
        s = np.linspace(0.0, 1.0, n)[:, None]
        U = plan.input_low + s * (plan.input_high - plan.input_low)
        H = low + s * (high - low)
    elif case == "zero spread":
        H = np.repeat(H[:1], n, 0)
    errors = np.full(len(U), 0.1) if case in ("exact repeats", "zero spread") else rng.uniform(0.01, 0.5, len(U))
    return U, H, errors


def _degenerate_stage(kind: str, use: str):
    """(regimen, task, stage index) whose learner is of ``kind``: the stand's stage, or a later rolling stage
    (a correction, with an x0 component in its input: the angle stage; C-REPS: its third stage)."""
    reg, task = _regimen(f"{kind}/{use}")
    if use == "one-stage":
        return reg, task, 0
    return reg, task, (2 if kind == CREPS else 1)


#: (kind, use) pairs of the degenerate-memory checks: every case's but BoTorch stage-wise, left out as its
#: episode case is (its fit is the one-stage case's BoTorch code, on one more input), where its seven fits
#: cost 15 s of the suite
DEGENERATE_USES = [(kind, use) for kind in KINDS for use in USES if (kind, use) != ("botorch", "stage-wise")]


@pytest.mark.parametrize("case", DEGENERATE)
@pytest.mark.parametrize("kind, use", DEGENERATE_USES)
def test_the_output_is_finite_on_degenerate_memories(kind, use, case, request):
    reg, task, i = _degenerate_stage(kind, use)
    backend = request.getfixturevalue(f"analytic_{task.name}")
    space = backend.h_space
    plans = make_plans(reg, task)
    for plan in plans:   # 'demonstrated' conditions at the middle of their ranges
        for name, c in list(plan.conditions.items()):
            if c.demonstrated:
                mid = task.component(name)
                plan.conditions[name] = type(c)(0.5 * (mid.low + mid.high), 0.5 * (mid.low + mid.high))
    stack = StageStack(plans, space)
    plan = plans[i]
    idx = stack.h_idx[i]
    nominal = np.asarray(space.nominal, float)
    # a later stage's h is a correction: its box is the h box less the nominal kick
    low, high = ((np.asarray(space.low, float) - (0 if i == 0 else nominal))[idx],
                 (np.asarray(space.high, float) - (0 if i == 0 else nominal))[idx])
    for j in range(i):   # the stages below: a handful of ordinary records, so that they have a base to give
        U, H, _ = _degenerate("collinear", plans[j], *(b[stack.h_idx[j]] for b in (space.low, space.high)))
        for u, h in zip(U, H):
            full = stack.stage_vector(j, h) if j == 0 else stack.stage_vector(j, 0 * h)
            stack.store(j, u, full)
    creps = plan.spec.strategy == "creps"
    U, H, errors = _degenerate(case, plan, low, high, N_DEMOS + plan.spec.creps.batch if creps else N_RECORDS)
    learner = stack.learners[i]
    for r, (u, h, e) in enumerate(zip(U, H, errors)):
        kind_r = "demo" if r < N_DEMOS else ("rollout" if creps else "goal")
        full = stack.stage_vector(i, h)
        stack.store(i, u, full)
        stack.observe(i, kind_r, u, u, full, float(e))
    if creps:   # the policy was updated from the degenerate batch (when there was one)
        assert learner.updates == (1 if len(U) == N_DEMOS + plan.spec.creps.batch else 0), (case, learner.updates)
    x0s = [np.array([c.low for c in task.x0]), np.array([c.high for c in task.x0])]
    for x0, xf in _queries(task, n=2, seed=2) + [(x0s[0], np.full(len(task.xf), np.nan))]:
        xf = np.where(np.isnan(xf), plan.default_target(), xf)
        if i == 0 and len(U) == 0 and learner.uses_memory:
            with pytest.raises(ValueError, match="demonstrations"):   # the first stage's one refusal
                stack.stage_output(i, x0, xf)
            continue
        out, info = stack.stage_output(i, x0, xf)
        assert np.all(np.isfinite(out)), (kind, case, out)
        pe = float(info["predicted_error"])
        assert not math.isnan(pe) and pe >= 0, (kind, case, pe)
        if learner.uses_box and len(U):
            lo, hi = stack.box(i, x0, xf)
            y = np.asarray(out, float)[idx]
            tol = 1e-12 * (hi - lo)
            assert np.all(y >= lo - tol) and np.all(y <= hi + tol), (kind, case, y, lo, hi)
        h, _ = stack.kick(i, x0, xf, out)
        assert np.all(np.isfinite(h)) and np.all(h >= space.low) and np.all(h <= space.high)
    # and the learner's own answer, asked directly of the memory (the stack skips an empty one)
    if len(U) and learner.uses_memory:
        box = (low, high) if learner.uses_box else None
        y, info = learner.predict(stack.memories[i], U[0], box)
        assert np.all(np.isfinite(y)) and not math.isnan(float(info["predicted_error"])), (kind, case)
    # a degenerate model pickles too
    copy = pickle.loads(pickle.dumps(stack))
    x0, xf = _queries(task, n=1, seed=3)[0]
    if not (i == 0 and len(U) == 0 and learner.uses_memory):
        a, b = stack.stage_output(i, x0, xf)[0], copy.stage_output(i, x0, xf)[0]
        assert a.tobytes() == b.tobytes()


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of the way of
#: the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(23)
