"""Projections, condition inheritance and the additive stack."""

import numpy as np
import pytest

from kickctl.backends.contract import ParameterSpace
from kickctl.learning.stages import Condition, StageStack, bind_demonstrated, make_plans, resolve_conditions
from kickctl.regimen import load_regimen
from kickctl.tasks import ROLLING, Component

H4 = ParameterSpace(tuple(Component(n, "1", -1.0, 1.0) for n in ("timing", "speed", "yaw", "loft")), (0.0,) * 4)


def _paper():
    return load_regimen("regimens/paper-4stage.yaml")


def test_conditions_inherit_from_earlier_stages_as_the_paper_decomposes():
    conds = resolve_conditions(_paper(), ROLLING)
    speed, angle, height, width = conds
    assert speed["angle"].fixed and speed["angle"].low == 0.0
    assert speed["speed"] == Condition(1.0, 4.0)
    # stage 2 varies the angle and keeps drawing the speed over its range
    assert angle["angle"] == Condition(-np.pi / 4, np.pi / 4) and angle["speed"] == Condition(1.0, 4.0)
    # stages 3 and 4 keep asking stages 1-2 for the same outbound velocity
    for c in (speed, angle, height, width):
        for v in ("vx", "vy", "vz"):
            assert c[v].demonstrated and c[v].fixed
    assert height["y"].fixed and not height["z"].fixed
    assert not width["y"].fixed and width["z"] == height["z"]


def test_goals_respect_conditions_and_projections_round_trip():
    plans = make_plans(_paper(), ROLLING)
    bind_demonstrated(plans, np.array([[16.0, 0.0, 5.0, 0.0, 1.2]]))
    rng = np.random.default_rng(0)
    for plan in plans:
        for _ in range(50):
            x0, xf = plan.draw_goal(rng)
            for name, v in zip(ROLLING.x0_names + ROLLING.xf_names, np.concatenate([x0, xf])):
                c = plan.conditions.get(name)
                if c is None:
                    assert np.isnan(v)
                else:
                    assert c.low <= v <= c.high
            u = plan.input_of(x0, xf)
            assert u.size == len(plan.spec.x0) + len(plan.spec.xf)
            x0b, xfb = plan.with_input(x0, xf, u)
            np.testing.assert_array_equal(x0b, x0)
            np.testing.assert_array_equal(np.nan_to_num(xfb, nan=-9), np.nan_to_num(xf, nan=-9))
    height = plans[2]
    a, t = np.array([16, 0, 5, 1.0, 2.0]), np.array([0, 0, 0, 0.0, 1.7])
    assert abs(height.error(a, t) - 0.3) < 1e-12  # only z counts: y and the velocities are not the stage's


def test_stack_output_is_the_sum_of_stage_outputs():
    plans = make_plans(_paper(), ROLLING)
    stack = StageStack(plans, H4)
    rng = np.random.default_rng(3)
    for i, plan in enumerate(plans):
        for _ in range(12):
            x0, xf = plan.draw_goal(rng)
            xf = np.where(np.isnan(xf), 0.0, xf) + rng.normal(0, 0.1, xf.size)
            stack.store(i, plan.input_of(x0, xf), rng.normal(size=4))
    x0, xf = plans[3].draw_goal(rng)
    xf = np.nan_to_num(xf)
    parts = [stack.stage_output(i, x0, xf)[0] for i in range(4)]
    np.testing.assert_allclose(stack.base(4, x0, xf), np.sum(parts, axis=0), rtol=1e-12)
    np.testing.assert_allclose(stack.base(2, x0, xf), parts[0] + parts[1], rtol=1e-12)
    # a later stage with an empty memory adds nothing
    empty = StageStack(plans, H4)
    empty.store(0, plans[0].input_of(x0, xf), np.ones(4))
    np.testing.assert_array_equal(empty.base(4, x0, xf), np.ones(4))


def test_demonstrated_conditions_bind_to_the_mean_outcome_of_the_demonstrations():
    plans = make_plans(_paper(), ROLLING)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        bind_demonstrated(plans, np.full((2, 5), np.nan))
    demo_xf = np.array([[15.0, 0.1, 5.0, 0.0, 1.0], [16.0, -0.1, 5.5, 0.2, 1.2], [np.nan] * 5])
    assert bind_demonstrated(plans, demo_xf) == ["vx", "vy", "vz"]
    for plan in plans:
        assert (plan.conditions["vx"].low, plan.conditions["vy"].low, plan.conditions["vz"].low) == (15.5, 0.0, 5.25)
        x0, xf = plan.draw_goal(rng)
        assert xf[:3].tolist() == [15.5, 0.0, 5.25]


def test_a_stage_corrects_only_the_h_components_it_names():
    reg = _paper().model_copy()
    spec = reg.stages[2].model_copy(update={"h": ("loft",)})
    reg = reg.model_copy(update={"stages": (reg.stages[0], reg.stages[1], spec, reg.stages[3])})
    plans = make_plans(reg, ROLLING)
    stack = StageStack(plans, H4)
    assert stack.memories[2].h_dim == 1
    rng = np.random.default_rng(1)
    for _ in range(8):
        x0, xf = plans[2].draw_goal(rng)
        xf = np.where(np.isnan(xf), 0.0, xf) + rng.normal(0, 0.2, 5)
        stack.store(2, plans[2].input_of(x0, xf), rng.normal(size=4))
    out, _ = stack.stage_output(2, x0, xf)
    assert out[[0, 1, 2]].tolist() == [0.0, 0.0, 0.0] and out[3] != 0.0
    bad = reg.model_copy(update={"stages": (spec.model_copy(update={"h": ("lofty",)}),)})
    with pytest.raises(ValueError, match="lofty"):
        StageStack(make_plans(bad, ROLLING), H4)


def test_a_first_stage_that_learns_some_components_keeps_the_others_nominal():
    reg = _paper()
    spec = reg.stages[0].model_copy(update={"h": ("speed", "yaw")})
    reg = reg.model_copy(update={"stages": (spec,)})
    space = ParameterSpace(H4.components, (0.1, 0.2, 0.3, 0.4))
    stack = StageStack(make_plans(reg, ROLLING), space)
    plan = stack.plans[0]
    bind_demonstrated(stack.plans, np.array([[16.0, 0.0, 5.0, 0.0, 1.2]]))
    rng = np.random.default_rng(2)
    for _ in range(8):
        x0, xf = plan.draw_goal(rng)
        stack.store(0, plan.input_of(x0, xf + rng.normal(0, 0.1, 5)), rng.normal(size=4))
    out, _ = stack.stage_output(0, x0, xf)
    assert out[0] == 0.1 and out[3] == 0.4 and out[1] != 0.2 and out[2] != 0.3


def test_a_stage_stores_its_correction_relative_to_the_base_where_it_says():
    # a second stage that sees z, which the first stage sees too: its base moves with the outcome
    from kickctl.backends import make_backend
    from kickctl.regimen import regimen_from_text
    from kickctl.training.episode import train_episode

    text = """task: stand
backend: analytic
budget: 300
learner: {kind: lwr}
stages:
  - {name: z, xf: [z], conditions: {y: 0.0, z: [0.2, 0.8]}, tolerance: 0.05, prowess: 2}
  - {name: yz, xf: [y, z], conditions: {y: [-0.8, 0.8]}, tolerance: 0.01, prowess: 5, base_at: %s}
"""
    gaps = {}
    for base_at in ("target", "achieved"):
        reg = regimen_from_text(text % base_at).regimen
        records = []
        with make_backend("analytic", "stand") as be:
            res = train_episode(reg, be, np.random.SeedSequence(3), on_trial=records.append)
        stack, plan = res.model.stack, res.model.plans[1]
        mine = [r for r in records if r.stage == 1 and r.feasible]
        mem = stack.memories[1]
        assert len(mem) == len(mine) > 5
        gap = 0.0
        for row, r in enumerate(mine):
            xf_at = np.array(r.xf_target, float)
            xf_at[plan.xf_idx] = np.array(r.xf, float)[plan.xf_idx]
            kick = stack.base(1, np.array(r.x0, float), xf_at) + mem._h[row]
            gap = max(gap, float(np.abs(kick - np.array(r.h)).max()))
            if base_at == "target":  # the paper's: what was executed on the base at the target
                assert np.array_equal(mem._h[row], np.array(r.h_stage))
        gaps[base_at] = gap
    # stored against the achieved input, only 'achieved' gives back the executed kick there
    assert gaps["achieved"] < 1e-12 < 1e-4 < gaps["target"]
