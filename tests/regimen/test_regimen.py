"""Regimen files: the shipped ones validate; broken ones give their own file:line:col message, exit 2."""

from __future__ import annotations

import math
import os

import pytest
import yaml
from typer.testing import CliRunner

from kickctl.cli import app
from kickctl.regimen import (
    LearnerSpec, RegimenError, check_against_backend, dump_regimen, load_regimen, parse_set, regimen_from_text,
    resolve_regimen,
)
from kickctl.tasks import get_task
from tests.support.paths import DATA, ROOT

REGIMENS = ROOT / "regimens"
# the regimens issue 4 asks for; improved variants (docs/results.md) ship beside them
REQUIRED = ["paper-4stage.yaml", "stand-kick.yaml", "no-decomposition.yaml", "zero-beat.yaml", "no-randomness.yaml"]
SHIPPED = sorted(p.name for p in REGIMENS.glob("*.yaml"))


def _validate(*args):
    return CliRunner().invoke(app, ["validate", *map(str, args)])


# -- the shipped regimens ---------------------------------------------------------

@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_regimen_validates(name):
    res = _validate(REGIMENS / name)
    assert res.exit_code == 0, res.stderr
    assert res.stdout.startswith(f"ok {REGIMENS / name}")


def test_the_required_regimens_are_shipped():
    assert set(REQUIRED) <= set(SHIPPED)


def test_paper_regimen_follows_the_paper():
    reg = load_regimen(REGIMENS / "paper-4stage.yaml")
    assert reg.task == "rolling"
    assert [s.name for s in reg.stages] == ["speed", "angle", "height", "width"]
    assert [s.tolerance for s in reg.stages] == [0.05, 0.2, 0.3, 0.4]
    assert [s.prowess for s in reg.stages] == [1, 1, 5, 5]
    assert [s.xf for s in reg.stages] == [("vx", "vy", "vz")] * 2 + [("z",), ("y",)]
    assert reg.stages[0].x0 == ("speed",) and reg.stages[1].x0 == ("angle",)
    assert reg.stages[0].conditions["angle"] == 0.0
    # stages 1 and 2 kick along the launch velocity the demonstrations share, whatever the backend
    assert all(reg.stages[0].conditions[c] == "demonstrated" for c in ("vx", "vy", "vz"))
    assert reg.learner.kernel == "tricube" and reg.learner.neighbors == "press" and reg.learner.max_neighbors == 40
    assert reg.evaluation.conditions == 50 and reg.evaluation.tolerance == 0.4


def test_stand_regimen_is_one_2d_stage():
    reg = load_regimen(REGIMENS / "stand-kick.yaml")
    assert reg.task == "stand" and len(reg.stages) == 1
    st = reg.stages[0]
    assert st.xf == ("y", "z") and st.x0 == ()
    assert st.conditions == {"y": (-0.9, 0.9), "z": (0.1, 0.9)}
    assert st.tolerance == 0.05 and st.prowess == 5 and st.strategy == "directed-random"
    assert reg.evaluation.conditions == 30 and reg.evaluation.tolerance == 0.1


def test_ablations_change_only_what_they_name():
    base = load_regimen(REGIMENS / "paper-4stage.yaml").model_dump()
    zb = load_regimen(REGIMENS / "zero-beat.yaml").model_dump()
    nr = load_regimen(REGIMENS / "no-randomness.yaml").model_dump()
    nd = load_regimen(REGIMENS / "no-decomposition.yaml")
    for variant, changed in ((zb, {"strategy": "zero-beat"}), (nr, {"eta": 0.0, "mu": 0.0})):
        expect = dict(base, description=variant["description"])
        expect["stages"] = tuple(dict(s, **changed) for s in base["stages"])
        assert variant == expect
    assert len(nd.stages) == 1
    st = nd.stages[0]
    assert st.x0 == ("speed", "angle") and st.xf == ("y", "z") and st.tolerance == 0.4 and st.prowess == 5
    assert nd.learner.model_dump() == base["learner"] and nd.evaluation.model_dump() == base["evaluation"]


# -- broken regimens: one specific message each, exit 2, no traceback ----------------

BROKEN = {
    "bad-unknown-key.yaml": "bad-unknown-key.yaml:6:5 stages[0].tolerence: unknown field; did you mean 'tolerance'?",
    "bad-negative-tolerance.yaml": "bad-negative-tolerance.yaml:6:16 stages[0].tolerance: must be > 0 (got -0.1)",
    "bad-xf-component.yaml": "bad-xf-component.yaml:4:13 stages[0].xf[1]: task 'stand' has no xf component 'w' "
                             "(its xf components: vx, vy, vz, y, z)",
    "bad-x0-for-stand.yaml": "bad-x0-for-stand.yaml:4:10 stages[0].x0[0]: task 'stand' has no x0 component 'speed' "
                             "(its x0 components: none)",
    "bad-interval-outside.yaml": "bad-interval-outside.yaml:6:10 stages[0].conditions.y: interval must lie inside "
                                 "y's range [-1, 1] m (got [-2, 0.5])",
    "bad-condition-value.yaml": "bad-condition-value.yaml:7:10 stages[0].conditions.z: expected a number (fixed), "
                                "[low, high] (uniform), 'range' (the task's range) or 'demonstrated' (fixed at the "
                                "mean outcome of the first stage's demonstrations) (got 'rnge')",
    "bad-interval-reversed.yaml": "bad-interval-reversed.yaml:6:10 stages[0].conditions.y: interval must have "
                                  "low <= high (got [0.9, -0.9])",
    "bad-first-stage-x0.yaml": "bad-first-stage-x0.yaml:7:7 stages[0].conditions: the first stage must set every x0 "
                               "component; missing: angle",
    "bad-unset-xf.yaml": "bad-unset-xf.yaml:4:13 stages[0].xf[1]: stage sees xf component 'z' but neither it nor an "
                         "earlier stage sets it in conditions",
    "bad-strategy.yaml": "bad-strategy.yaml:7:15 stages[0].strategy: expected 'zero-beat', 'stochastic', "
                         "'directed-random', 'creps' or 'gpreps' (got 'zero_beat')",
    "bad-missing-tolerance.yaml": "bad-missing-tolerance.yaml:3:5 stages[0]: required field 'tolerance' is missing",
    "bad-yaml-syntax.yaml": "bad-yaml-syntax.yaml:5:14: not valid YAML: expected ',' or ']', but got ':'",
    "bad-duplicate-key.yaml": "bad-duplicate-key.yaml:7:5 stages[0].tolerance: duplicate key (first given at line 6)",
    "bad-demo-x0-length.yaml": "bad-demo-x0-length.yaml:3:9 demonstrations[0].x0: x0 must have 2 component(s) "
                               "(speed, angle) for task 'rolling' (got 1)",
    "bad-task.yaml": "bad-task.yaml:1:7 task: expected 'rolling', 'stand', 'rolling-5d' or 'rolling-6d' (got 'soccer')",
    "bad-duplicate-stage.yaml": "bad-duplicate-stage.yaml:7:11 stages[1].name: stage name 'goal' is already used by "
                                "stages[0]",
    "bad-tolerance-too-large.yaml": "bad-tolerance-too-large.yaml:6:16 stages[0].tolerance: must be smaller than the "
                                    "extent of the stage's xf space (2.24 m)",
    "bad-mixed-units.yaml": "bad-mixed-units.yaml:4:9 stages[0].xf: a stage's xf components must share one unit",
    "bad-later-backend-demos.yaml": "bad-later-backend-demos.yaml:10:30 stages[1].demonstrations.source: the "
                                    "backend's demonstrations are absolute kicks",
    "bad-extends-missing.yaml": "bad-extends-missing.yaml:2:10 extends: regimen file not found: "
                                "{DATA}/no-such-parent.yaml",
    # an error inside a parent is reported at the parent's file and line
    "bad-extends-parent-error.yaml": "bad-parent.yaml:8:14 stages[0].prowess: must be >= 1 (got 0)",
    "bad-extends-cycle.yaml": "bad-extends-cycle.yaml:1:10 extends: extends cycle",
    "bad-empty.yaml": "bad-empty.yaml:1:1: the file is empty",
    # each learner is valid alone; the stage's merged over the regimen's is not
    "bad-stage-learner.yaml": "bad-stage-learner.yaml:9:14 stages[0].learner: min_neighbors (30) must be <= "
                              "max_neighbors (20) (with the regimen's learner settings)",
    "bad-not-mapping.yaml": "bad-not-mapping.yaml:1:1: a regimen must be a mapping (got [{task: stand}])",
    "bad-learner-kind.yaml": "bad-learner-kind.yaml:4:9 learner.kind: expected 'lwr', 'gp-inverse', 'gp-forward', "
                             "'botorch', 'sb3' or 'cmaes' (got 'gaussian-process')",
    "bad-learner-option.yaml": "bad-learner-option.yaml:5:3 learner.max_neighbors: does not apply to learner kind "
                               "'gp-inverse' (its options: kind, n_restarts_optimizer,",
    "bad-creps-options.yaml": "bad-creps-options.yaml:9:12 stages[0].creps: its options are for strategy 'creps' "
                              "(this stage's strategy is 'directed-random')",
    "bad-creps-loop-field.yaml": "bad-creps-loop-field.yaml:9:14 stages[0].prowess: does not apply to strategy "
                                 "'creps'",
    "bad-creps-batch.yaml": "bad-creps-batch.yaml:9:20 stages[0].creps.batch: a batch of 6 rollouts is too small for "
                            "a quadratic value baseline over the stage's 2-D input: it needs more than 6 rollouts",
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_regimen_gives_its_message_and_exit_2(name):
    res = _validate(DATA / name)
    assert res.exit_code == 2
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    want = str(DATA) + "/" + BROKEN[name].replace("{DATA}", str(DATA))
    lines = res.stderr.splitlines()
    assert any(line.startswith(want) for line in lines), f"{want!r} not in {lines!r}"
    assert res.stdout == ""


def test_broken_messages_are_distinct():
    firsts = []
    for name in sorted(BROKEN):
        res = _validate(DATA / name)
        firsts.append(res.stderr.splitlines()[-1].split(" ", 2)[-1])
    assert len(set(firsts)) == len(firsts)


def test_error_positions_point_at_the_offending_text():
    # independent truth: the reported line:col is where the offending token starts in the file
    for name, needle in (("bad-negative-tolerance.yaml", "-0.1"), ("bad-strategy.yaml", "zero_beat"),
                         ("bad-unknown-key.yaml", "tolerence"), ("bad-task.yaml", "soccer")):
        with pytest.raises(RegimenError) as exc:
            load_regimen(DATA / name)
        issue = exc.value.issues[-1]
        line = (DATA / name).read_text().splitlines()[issue.source.line - 1]
        assert line[issue.source.col - 1:].startswith(needle), (name, issue)


def test_missing_file_is_named():
    res = _validate(DATA / "no-such-regimen.yaml")
    assert res.exit_code == 2
    assert res.stderr.strip() == f"{DATA}/no-such-regimen.yaml: regimen file not found: {DATA}/no-such-regimen.yaml"


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file_is_named(tmp_path):
    p = tmp_path / "secret.yaml"
    p.write_text((REGIMENS / "stand-kick.yaml").read_text())
    p.chmod(0)
    res = _validate(p)
    assert res.exit_code == 2
    assert res.stderr.strip().startswith(f"{p}: cannot read regimen file {p}: Permission denied")


# -- extends and --set --------------------------------------------------------------

def test_set_overrides_by_dotted_path_and_flow_yaml():
    reg = load_regimen(REGIMENS / "paper-4stage.yaml",
                       ["stages.2.tolerance=0.2", "stages.0.conditions.speed=[1, 2]", "budget=500",
                        "stages.1.learner.kernel=gaussian", "evaluation.mode=grid"])
    assert reg.stages[2].tolerance == 0.2
    assert reg.stages[0].conditions["speed"] == (1.0, 2.0)
    assert reg.budget == 500 and reg.evaluation.mode == "grid"
    assert reg.learner_for(reg.stages[1]).kernel == "gaussian"
    assert reg.learner_for(reg.stages[1]).max_neighbors == 40  # only the field given is overridden
    assert reg.stages[3].tolerance == 0.4  # other stages untouched


@pytest.mark.parametrize("item, message", [
    ("stages.9.tolerance=0.2", "--set stages.9.tolerance: no item 9 in stages (it has 4 items, 0..3)"),
    ("stages.2.tolerance=-0.1", "--set stages.2.tolerance: must be > 0 (got -0.1)"),
    ("stages.0.tolerence=0.1", "--set stages.0.tolerence: unknown field; did you mean 'tolerance'?"),
    ("budget.x=1", "--set budget.x: budget is a single value (2000), it has no field 'x'"),
    ("stages.two.tolerance=1", "--set stages.two.tolerance: stages is a list: expected an index, got 'two'"),
    ("stages.0.conditions.speed=[1,", "--set stages.0.conditions.speed: value is not valid YAML"),
    ("budget", "--set budget: expected KEY=VALUE"),
])
def test_bad_set_names_the_override(item, message):
    res = _validate(REGIMENS / "paper-4stage.yaml", "--set", item)
    assert res.exit_code == 2
    assert res.stderr.splitlines()[0].startswith(message), res.stderr


def test_parse_set_reads_yaml_values():
    assert parse_set("a.b=0.5") == ("a.b", 0.5)
    assert parse_set("a=[1, 2]") == ("a", [1, 2])
    assert parse_set("a=range") == ("a", "range")
    assert parse_set("a={x: 1}") == ("a", {"x": 1})
    assert parse_set("a=1e-3") == ("a", 0.001)  # YAML 1.2 float, not the string '1e-3'


def test_extends_merges_mappings_and_replaces_lists(tmp_path):
    parent = tmp_path / "p.yaml"
    parent.write_text(yaml.safe_dump({
        "task": "stand", "budget": 300, "learner": {"kind": "lwr", "kernel": "gaussian", "max_neighbors": 30},
        "stages": [{"name": "a", "xf": ["y", "z"], "conditions": {"y": [-0.5, 0.5], "z": [0.2, 0.8]},
                    "tolerance": 0.1},
                   {"name": "b", "xf": ["y", "z"], "tolerance": 0.05,
                    "demonstrations": {"perturb": 3}}],
    }))
    (tmp_path / "sub").mkdir()
    child = tmp_path / "sub" / "c.yaml"
    child.write_text("extends: ../p.yaml\nlearner: {max_neighbors: 20}\nstages:\n  1: {tolerance: 0.02}\n")
    reg = load_regimen(child)
    assert reg.budget == 300
    assert reg.learner.kernel == "gaussian" and reg.learner.max_neighbors == 20  # recursive mapping merge
    assert [s.tolerance for s in reg.stages] == [0.1, 0.02]  # index-keyed merge into the parent's list
    assert reg.stages[1].demonstrations.perturb == 3
    replace = tmp_path / "sub" / "r.yaml"
    replace.write_text("extends: ../p.yaml\n"
                       "stages:\n  - {name: only, xf: [z], conditions: {z: range}, tolerance: 0.1}\n")
    reg = load_regimen(replace)
    assert [s.name for s in reg.stages] == ["only"]  # a list replaces the parent's whole
    bad = tmp_path / "sub" / "bad.yaml"
    bad.write_text("extends: ../p.yaml\nstages:\n  5: {tolerance: 0.02}\n")
    with pytest.raises(RegimenError, match=r"bad.yaml:3:3: no item 5 to override in the parent's list"):
        load_regimen(bad)


def test_a_learner_of_another_kind_replaces_the_parents_and_a_stage_learner_inherits_the_kind(tmp_path):
    parent = tmp_path / "p.yaml"
    parent.write_text(yaml.safe_dump({
        "task": "stand", "learner": {"kind": "lwr", "kernel": "gaussian", "max_neighbors": 30},
        "stages": [{"name": "a", "xf": ["y", "z"], "conditions": {"y": [-0.5, 0.5], "z": [0.2, 0.8]},
                    "tolerance": 0.1, "learner": {"min_neighbors": 12}}]}))
    child = tmp_path / "c.yaml"
    child.write_text("extends: p.yaml\nlearner: {kind: gp-inverse, refit_start: 5}\n"
                     "stages: {0: {learner: {kind: gp-inverse, n_restarts_optimizer: 0}}}\n")
    reg = load_regimen(child)  # the parent's LWR fields would not apply: the learner is replaced whole
    assert reg.learner.model_dump() == {"kind": "gp-inverse", "n_restarts_optimizer": 1, "refit_start": 5,
                                        "refit_growth": 1.25, "outputs": "separate", "length_prior": "none"}
    assert reg.learner_for(reg.stages[0]).model_dump() == {**reg.learner.model_dump(), "n_restarts_optimizer": 0}
    # a stage's learner that names no kind changes fields of the regimen's, of the regimen's kind
    reg = load_regimen(parent, ["learner={kind: gp-forward, starts: 4}", "stages.0.learner={refit_growth: 2.0}"])
    assert reg.learner_for(reg.stages[0]).model_dump()["starts"] == 4
    assert reg.learner_for(reg.stages[0]).refit_growth == 2.0
    # so the parent's stage learner (LWR fields, no kind) no longer fits a regimen learner of another kind
    with pytest.raises(RegimenError, match=r"p.yaml:\d+:\d+ stages\[0\].learner.min_neighbors: does not apply to "
                                           r"learner kind 'gp-forward'"):
        load_regimen(parent, ["learner={kind: gp-forward}"])
    # one that names another kind replaces it for that stage only
    reg = load_regimen(parent, ["learner={kind: gp-forward}", "stages.0.learner={kind: lwr}"])
    assert reg.learner_for(reg.stages[0]).params() == LearnerSpec().params() and reg.learner.kind == "gp-forward"
    # a regimen of every kind and a creps stage round-trips through its resolved text
    for sets in (["learner={kind: gp-inverse}", "stages.0.learner=null"],
                 ["learner={kind: gp-forward, data_starts: 2}", "stages.0.learner={kind: gp-forward, starts: 3}"],
                 ["stages.0={name: a, xf: [y, z], conditions: {y: range, z: range}, tolerance: 0.1, "
                  "strategy: creps, creps: {batch: 20}}"]):
        resolved = resolve_regimen(parent, sets)
        assert regimen_from_text(dump_regimen(resolved)).regimen == resolved.regimen


def test_resolved_regimen_round_trips():
    for name in SHIPPED:
        resolved = resolve_regimen(REGIMENS / name, ["seed=7"])
        again = regimen_from_text(dump_regimen(resolved, header=f"from {name}"))
        assert again.regimen == resolved.regimen
        assert again.regimen.seed == 7


def test_intervals_inside_every_task_range_pass_and_edges_count():
    # boundaries are inside (closed ranges); a hair outside is not
    task = get_task("rolling")
    c = task.component("angle")
    text = (REGIMENS / "paper-4stage.yaml").read_text()
    ok = regimen_from_text(text.replace("angle: range", f"angle: [{c.low!r}, {c.high!r}]"))
    assert ok.regimen.stages[1].conditions["angle"] == (c.low, c.high)
    with pytest.raises(RegimenError, match="interval must lie inside angle's range"):
        regimen_from_text(text.replace("angle: range", f"angle: [{c.low!r}, {math.nextafter(c.high, 9)!r}]"))


def test_demonstration_h_length_is_checked_against_the_backend():
    from kickctl.backends import make_backend

    resolved = resolve_regimen(DATA / "bad-demo-h-length.yaml")
    with make_backend("analytic", "stand") as be:
        with pytest.raises(RegimenError) as exc:
            check_against_backend(resolved, be)
    msg = str(exc.value)
    assert msg.startswith(f"{DATA}/bad-demo-h-length.yaml:4:8 demonstrations[0].h: h must have {be.h_space.dim} "
                          f"component(s)")
    assert "(got 2)" in msg


# -- tasks and backends come from their registries ------------------------------------

def test_a_task_or_backend_added_to_its_registry_is_all_a_regimen_needs(monkeypatch):
    import dataclasses

    from kickctl.backends import BACKENDS
    from kickctl.tasks import TASKS

    text = (REGIMENS / "stand-kick.yaml").read_text()
    with pytest.raises(RegimenError, match=r"task: expected 'rolling', 'stand', 'rolling-5d' or 'rolling-6d' "
                                           r"\(got 'penalty'\)"):
        regimen_from_text(text.replace("task: stand", "task: penalty"))
    monkeypatch.setitem(TASKS, "penalty", dataclasses.replace(TASKS["stand"], name="penalty"))
    monkeypatch.setitem(BACKENDS, "replica", BACKENDS["analytic"])
    reg = regimen_from_text(text.replace("task: stand", "task: penalty").replace("backend: pybullet",
                                                                                 "backend: replica")).regimen
    assert (reg.task, reg.backend) == ("penalty", "replica")
    # the expected names are the registries', the default backend first
    with pytest.raises(RegimenError) as exc:
        regimen_from_text(text.replace("task: stand", "task: soccer").replace("backend: pybullet", "backend: warp"))
    assert [str(i).split(" ", 1)[1] for i in exc.value.issues] == [
        "task: expected 'rolling', 'stand', 'rolling-5d', 'rolling-6d' or 'penalty' (got 'soccer')",
        "backend: expected 'pybullet', 'analytic', 'hardware' or 'replica' (got 'warp')",
    ]


@pytest.mark.parametrize("value", ["5", "[stand]", "{name: stand}", "null", "true"])
def test_a_task_that_is_not_a_name_is_refused_like_a_wrong_name(value):
    text = (REGIMENS / "stand-kick.yaml").read_text().replace("task: stand", f"task: {value}")
    with pytest.raises(RegimenError, match=r"<regimen>:\d+:7 task: expected 'rolling', 'stand', 'rolling-5d' or "
                                           r"'rolling-6d' \(got "):
        regimen_from_text(text)


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(5)
