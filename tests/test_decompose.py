"""kickctl decompose: probes, sensitivities against the analytic backend's own slopes, the stage rule on
constructed couplings, and the written regimen (validates, counts its probes, trains)."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from kickctl.backends import make_backend
from kickctl.cli import app
from kickctl.decompose import (COUPLING, OUTCOMES, Sensitivities, analyse, decompose, default_probes, measure,
                               run_probes, write_regimen)
from kickctl.regimen import load_regimen, regimen_from_text
from kickctl.tasks import get_task
from tests.support.golden import R


@pytest.fixture(scope="module")
def paper_rolling():
    """The paper's four-stage rolling regimen on the analytic backend, with that backend."""
    reg = load_regimen(R / "paper-4stage.yaml", ["backend=analytic"])
    be = make_backend("analytic", "rolling")
    yield reg, be
    be.close()


def test_probes_follow_the_demonstrations_and_are_seeded(paper_rolling):
    reg, be = paper_rolling
    a = run_probes(reg, be, 12, seed=3)
    b = run_probes(reg, be, 12, seed=3)
    demos = be.demonstrations()
    assert [t.kind for t in a] == ["demo"] * len(demos) + ["probe"] * 12
    assert a == b
    assert run_probes(reg, be, 12, seed=4)[len(demos):] != a[len(demos):]
    task = get_task("rolling")
    x0 = np.array([t.x0 for t in a if t.kind == "probe"])
    for k, c in enumerate(task.x0):  # a Latin hypercube: one probe in each twelfth of every x0 range
        slices = np.floor((x0[:, k] - c.low) / c.span * 12).astype(int)
        assert sorted(slices.tolist()) == list(range(12))
    assert default_probes(reg) == 40


def test_forward_slopes_match_the_backends_own_finite_differences(paper_rolling):
    reg, be = paper_rolling
    trials = run_probes(reg, be, 60, seed=1)
    sens = measure(reg, be.h_space, trials, seed=1)
    task, hs = get_task("rolling"), be.h_space
    o_idx = task.xf_index(OUTCOMES)
    ok = [t for t in trials if t.xf is not None]
    truth = []
    for t in ok:  # central differences of the closed-form kick, per full range of each h component
        g = np.zeros((len(OUTCOMES), hs.dim))
        for j in range(hs.dim):
            step = np.zeros(hs.dim)
            step[j] = 1e-4 * (hs.high[j] - hs.low[j])
            up = be.trial(np.array(t.x0), np.array(t.h) + step, np.random.default_rng(0)).xf[o_idx]
            dn = be.trial(np.array(t.x0), np.array(t.h) - step, np.random.default_rng(0)).xf[o_idx]
            g[:, j] = (up - dn) / 2e-4
        truth.append(g)
    truth = np.array(truth)
    whole = np.isfinite(truth).all(axis=(1, 2))  # (a timing step can make a grazing kick miss)
    assert whole.mean() > 0.8
    rms_fit = np.sqrt(np.mean(sens.grad_h[whole] ** 2, axis=0))
    rms_true = np.sqrt(np.mean(truth[whole] ** 2, axis=0))
    big = rms_true > 0.2 * rms_true.max()
    # the fits see 65 kicks in a 6-D input: the strong slopes within 35 %, their ranking kept
    assert np.allclose(rms_fit[big], rms_true[big], rtol=0.35)
    assert np.argmax(rms_fit, axis=1).tolist() == np.argmax(rms_true, axis=1).tolist()


def _sens(M_slopes, x0_slopes, span):
    q = 5
    gh = np.repeat(np.asarray(M_slopes, float)[None], q, axis=0)
    gx = np.repeat(np.asarray(x0_slopes, float).reshape(len(M_slopes), -1)[None], q, axis=0)
    return Sensitivities(("y", "z"), ("a", "b", "c", "d"), ("s", "t")[: gx.shape[2]], gh, gx,
                         np.asarray(span, float), np.zeros(2))


def test_decoupled_outcomes_become_stages_ordered_by_strength():
    # y moved by a (strongly) and by c a little; z by b; d moves nothing
    sens = _sens([[2.0, 0.0, 0.04, 0.0], [0.05, 1.0, 0.0, 0.001]], [[0.5, 0.0], [0.0, 0.01]], [0.5, 0.5, 0.5, 0.5])
    an = analyse(sens, tolerance=0.1)
    stages, dropped = an.stages, an.dropped_h
    assert not an.M_se.any() and not an.X_se.any()  # (no halves: no standard errors)
    assert np.allclose(an.M, [[10.0, 0.0, 0.2, 0.0], [0.25, 5.0, 0.0, 0.005]])
    assert np.allclose(an.singular_values, np.linalg.svd(an.M, compute_uv=False))
    assert [(s.outcomes, s.h, s.x0) for s in stages] == [(("y",), ("a",), ("s",)), (("z",), ("b",), ())]
    assert stages[0].singular_value == pytest.approx(10.0)
    # c and d, corrected by no stage, stay at the nominal kick: only the other stage's h (a on z: 0.25
    # tolerances) is a coupling error, under the tolerance, which is kept
    assert stages[0].coupling_error == 0.0 and stages[1].coupling_error == pytest.approx(0.025)
    assert stages[0].tolerance == stages[1].tolerance == 0.1
    assert dropped == ("c", "d")


def test_a_coupling_component_joins_the_outcomes_into_one_stage_and_coupling_sets_the_tolerance():
    strong = COUPLING * 0.1 / 0.5 * 1.01  # moves z by just over COUPLING tolerances
    sens = _sens([[2.0, 0.0, 0.0, 0.0], [strong, 1.0, 0.0, 0.0]], [[0.0], [0.0]], [0.5, 0.5, 0.5, 0.5])
    stages = analyse(sens, tolerance=0.1).stages
    assert [(s.outcomes, s.h) for s in stages] == [(("y", "z"), ("a", "b"))]
    # under the threshold the split stands: the y stage's a and c move z by 0.45 tolerances each, which sum
    # (in quadrature) to a coupling error of 0.64 tolerances: the z stage's tolerance covers twice that
    sens = _sens([[2.0, 0.0, 1.0, 0.0], [0.09, 1.0, 0.09, 0.0]], [[0.0], [0.0]], [0.5, 0.5, 0.5, 0.5])
    stages = analyse(sens, tolerance=0.1).stages
    assert [(s.outcomes, s.h) for s in stages] == [(("y",), ("a", "c")), (("z",), ("b",))]
    assert stages[1].coupling_error == pytest.approx(0.045 * 2 ** 0.5)
    assert stages[1].tolerance == pytest.approx(2 * 0.045 * 2 ** 0.5)


def test_uncertain_numbers_err_on_the_safe_side():
    # with standard errors (random halves), an h component is corrected only where its effect is shown, and
    # outcomes stay together unless their separation is shown
    sens = _sens([[2.0, 0.0, 0.0, 0.16], [0.06, 1.0, 0.0, 0.0]], [[0.0], [0.0]], [0.5, 0.5, 0.5, 0.5])
    base = np.sqrt(np.mean(sens.grad_h ** 2, axis=0))
    spread = np.zeros_like(base)
    spread[0, 3] = 0.06   # d: M 0.8, s.e. 0.3: its effect not shown
    spread[1, 0] = 0.04   # a on z: M 0.3, s.e. 0.2: not shown to be below 0.5
    sens.halves_h = np.stack([base + spread, base - spread])
    an = analyse(sens, tolerance=0.1)
    assert np.allclose(an.M_se[0, 3], 0.3) and np.allclose(an.M_se[1, 0], 0.2)
    assert [(s.outcomes, s.h) for s in an.stages] == [(("y", "z"), ("a", "b"))]
    assert an.dropped_h == ("c", "d")


def test_written_regimen_validates_lists_the_probes_and_carries_its_numbers(paper_rolling, tmp_path):
    reg, be = paper_rolling
    dec = decompose(reg, be, 20, seed=2)
    text = write_regimen(dec, source="regimens/paper-4stage.yaml")
    resolved = regimen_from_text(text, "auto.yaml")
    out = resolved.regimen
    demos = out.stages[0].demonstrations
    assert [(tuple(d.x0), tuple(d.h)) for d in demos] == [(t.x0, t.h) for t in dec.trials]  # bit for bit
    assert out.task == "rolling" and out.backend == "analytic" and out.budget == reg.budget
    assert out.evaluation == reg.evaluation
    for s, choice in zip(out.stages, dec.analysis.stages):
        assert s.xf == choice.outcomes and s.h == choice.h and s.x0 == choice.x0
        assert s.tolerance >= 2 * choice.coupling_error and s.prowess == reg.stages[-1].prowess
    for needle in ("Coupling M[o, j]", "Singular values of M", "x0 coupling", "probe 20:"):
        assert needle in text


def test_a_regimen_of_another_learner_is_probed_and_measured_by_lwrs_defaults_and_keeps_its_learner(paper_rolling):
    """The analysis is a measurement: with a GP learner it is the one the same regimen with LWR's default
    settings gives, bit for bit, and the written regimen learns with the GP."""
    reg, be = paper_rolling
    gp = load_regimen(R / "paper-4stage.yaml", ["backend=analytic", "learner={kind: gp-forward}"])
    lwr = load_regimen(R / "paper-4stage.yaml", ["backend=analytic", "learner={kind: lwr}"])
    a, b = decompose(gp, be, 12, seed=5), decompose(lwr, be, 12, seed=5)
    assert a.trials == b.trials
    np.testing.assert_array_equal(a.sensitivities.grad_h, b.sensitivities.grad_h)
    assert a.analysis.stages == b.analysis.stages
    out = regimen_from_text(write_regimen(a, source="gp.yaml"), "auto.yaml").regimen
    assert out.learner.kind == "gp-forward"


def test_cli_writes_a_regimen_that_validates_and_trains_with_the_probes_counted(tmp_path):
    out = tmp_path / "auto.yaml"
    runner = CliRunner()
    res = runner.invoke(app, ["decompose", str(R / "stand-kick.yaml"), "--backend", "analytic", "--probes", "8",
                              "--seed", "1", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert summary["probes"] == 8 and summary["out"] == str(out)
    res = runner.invoke(app, ["validate", str(out)])
    assert res.exit_code == 0 and "ok" in res.output
    res = runner.invoke(app, ["train", str(out), "--out", str(tmp_path), "--name", "r", "--no-figures",
                              "--set", "budget=40"])
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in (tmp_path / "r" / "episodes" / "000" / "trials.jsonl").read_text().splitlines()]
    n_demo = summary["demonstrations"] + summary["probes"]
    assert [r["kind"] for r in lines[:n_demo]] == ["demo"] * n_demo
    assert len(lines) > n_demo


def test_a_regimen_written_beside_the_schema_names_it_on_its_first_line(tmp_path):
    (tmp_path / "beside").mkdir()
    (tmp_path / "beside" / "regimen.schema.json").write_text("{}")
    runner = CliRunner()
    for where, first in (("beside", "# yaml-language-server: $schema=regimen.schema.json"),
                         (".", "# Written by kickctl decompose from")):
        out = tmp_path / where / "auto.yaml"
        res = runner.invoke(app, ["decompose", str(R / "stand-kick.yaml"), "--backend", "analytic", "--probes", "4",
                                  "--seed", "1", "-o", str(out)])
        assert res.exit_code == 0, res.output
        assert out.read_text().splitlines()[0].startswith(first)
        assert regimen_from_text(out.read_text(), "auto.yaml").regimen.task == "stand"


def test_cli_refuses_bad_input_in_one_line(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["decompose", str(R / "stand-kick.yaml"), "--probes", "-3", "-o", str(tmp_path / "x")])
    assert res.exit_code == 2 and "--probes must be >= 0" in res.output
    res = runner.invoke(app, ["decompose", str(R / "stand-kick.yaml"), "--backend", "analytic", "-o", str(tmp_path)])
    assert res.exit_code == 2 and "is a folder" in res.output
    res = runner.invoke(app, ["decompose", str(tmp_path / "nope.yaml"), "-o", str(tmp_path / "x.yaml")])
    assert res.exit_code == 2 and "Traceback" not in res.output


#: top-level fields decompose writes anew: its own description, the stages it found, the probes as the first
#: stage's demonstrations, and the source's last stage's learner as the regimen's (each checked below)
REWRITTEN = {"description", "stages", "demonstrations", "learner"}


def test_every_task_level_field_the_probes_ran_under_is_carried_into_the_written_regimen():
    # issue 37, item 2: a moved goal was probed but not written, so the written regimen trained at 9 m.
    # The fields come from the schema, so that a field added to it is carried or fails here.
    from kickctl.regimen.schema import Regimen
    from kickctl.tasks import task_of

    src = load_regimen(R / "paper-4stage.yaml", [
        "backend=analytic", "seed=17", "budget=333", "backend_options={noise: 0.01}", "goal.distance=7.0",
        "ranges={speed: [1.5, 3.0]}", "evaluation={conditions: 7, seed: 99, margin: 0.1, tolerance: 0.25}"])
    carried = set(Regimen.model_fields) - REWRITTEN
    for name in carried - {"task"}:   # each off its default, so that a dropped one shows
        assert getattr(src, name) != Regimen.model_fields[name].get_default(call_default_factory=True), name
    with make_backend("analytic", task_of(src), **src.backend_options) as be:
        dec = decompose(src, be, 12, seed=1)
    text = write_regimen(dec, source="src.yaml")
    out = regimen_from_text(text, "auto.yaml").regimen
    for name in sorted(carried):
        assert getattr(out, name) == getattr(src, name), (name, getattr(out, name))
    assert task_of(out) == task_of(src)
    assert out.learner == src.learner_for(src.stages[-1])
    assert out.description.startswith("Stages found by kickctl decompose from src.yaml")
    assert [(d.x0, d.h) for d in out.stages[0].demonstrations] == [(t.x0, t.h) for t in dec.trials]


def test_cli_decompose_writes_the_goal_a_set_moved(tmp_path):
    out = tmp_path / "auto.yaml"
    res = CliRunner().invoke(app, ["decompose", str(R / "stand-kick.yaml"), "--backend", "analytic", "--probes", "4",
                                   "--set", "goal.distance=3.4", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert load_regimen(out).goal.distance == 3.4
