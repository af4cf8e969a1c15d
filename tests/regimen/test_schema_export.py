"""kickctl schema: the JSON Schema editors read, checked against the shipped regimens with jsonschema."""

from __future__ import annotations

import copy
import json

import jsonschema
import pytest
import yaml
from typer.testing import CliRunner

from kickctl.cli import app
from kickctl.regimen import RegimenError, dump_regimen, load_regimen, resolve_regimen
from kickctl.regimen.schema import Regimen, StageSpec
from tests.support.paths import ROOT

REGIMENS = ROOT / "regimens"
SHIPPED = sorted(REGIMENS.glob("*.yaml"))
LINE = "# yaml-language-server: $schema=regimen.schema.json"


def _exported(tmp_path) -> dict:
    out = tmp_path / "regimen.schema.json"
    res = CliRunner().invoke(app, ["schema", "-o", str(out)])
    assert res.exit_code == 0, res.stderr
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def validator(tmp_path_factory):
    schema = _exported(tmp_path_factory.mktemp("schema"))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _resolved(path) -> dict:
    # the resolved regimen as kickctl validate --show prints it, read back as plain YAML
    return yaml.safe_load(dump_regimen(resolve_regimen(path)))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_regimen_resolved_validates_against_the_exported_schema(validator, path):
    errors = [e.message for e in validator.iter_errors(_resolved(path))]
    assert errors == []


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_file_as_written_validates_and_names_the_schema(validator, path):
    text = path.read_text()
    assert text.splitlines()[0] == LINE
    raw = json.loads(json.dumps(yaml.safe_load(text)))  # keys as a language server sees them (strings)
    assert [e.message for e in validator.iter_errors(raw)] == []


@pytest.mark.parametrize("where", ["stage", "top", "learner", "evaluation"])
def test_a_misspelt_field_does_not_validate(validator, where):
    data = _resolved(REGIMENS / "stand-kick.yaml")
    assert validator.is_valid(data)
    bad = copy.deepcopy(data)
    if where == "stage":
        bad["stages"][0]["tolerence"] = bad["stages"][0].pop("tolerance")
    elif where == "top":
        bad["buget"] = bad.pop("budget")
    elif where == "learner":
        bad["learner"]["max_neighbours"] = bad["learner"].pop("max_neighbors")
    else:
        bad["evaluation"]["conditons"] = bad["evaluation"].pop("conditions")
    errors = list(validator.iter_errors(bad))
    assert errors and any("unexpected" in e.message for e in errors), [e.message for e in errors]


def test_wrong_values_do_not_validate_as_the_loader_refuses_them(validator):
    data = _resolved(REGIMENS / "stand-kick.yaml")
    for change in ({"task": "soccer"}, {"backend": "mujoco"}, {"budget": 0}, {"stages": []}):
        assert not validator.is_valid({**data, **change}), change
    neg = copy.deepcopy(data)
    neg["stages"][0]["tolerance"] = -0.1
    assert not validator.is_valid(neg)
    gp = copy.deepcopy(data)
    gp["learner"] = {"kind": "gp-forward", "starts": 4, "kernel": "tricube"}  # an lwr field on a gp learner
    assert not validator.is_valid(gp)
    assert validator.is_valid({**data, "learner": {"kind": "gp-forward", "starts": 4}})


def test_an_extending_file_may_hold_only_what_it_changes_but_no_unknown_key(validator):
    assert validator.is_valid({"extends": "paper-4stage.yaml", "stages": {"2": {"tolerance": 0.2}}})
    assert not validator.is_valid({"extends": "paper-4stage.yaml", "stages": {"two": {"tolerance": 0.2}}})
    assert not validator.is_valid({"extends": "paper-4stage.yaml", "stagez": []})
    assert not validator.is_valid({"task": "stand"})  # without extends: stages are required


def test_descriptions_are_the_fields_docs(validator):
    defs = validator.schema["$defs"]
    # independent truth: the docstrings in the source, as Python's own attribute docs give them
    import ast
    import importlib
    import inspect
    import pkgutil

    import kickctl.regimen.schema as pkg

    docs, classes = {}, {}
    for info in pkgutil.iter_modules(pkg.__path__):   # the schema package's modules
        mod = importlib.import_module(f"{pkg.__name__}.{info.name}")
        for cls in (n for n in ast.parse(inspect.getsource(mod)).body if isinstance(n, ast.ClassDef)):
            classes[cls.name] = getattr(mod, cls.name)
            body = cls.body
            for a, b in zip(body, body[1:]):
                if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
                    docs[(cls.name, a.target.id)] = inspect.cleandoc(b.value.value)
    assert ("StageSpec", "tolerance") in docs
    for (cls, field), doc in docs.items():
        # a base class's fields (not itself in the schema) are documented in each model built on it
        holders = [cls] if cls in defs else [sub.__name__ for sub in classes[cls].__subclasses__()]
        assert holders and all(h in defs for h in holders), cls
        for holder in holders:
            assert defs[holder]["properties"][field]["description"] == doc, (holder, field)
    # every field of every model is documented
    for name in ("Regimen", "StageSpec", "LearnerSpec", "EvaluationSpec", "GoalSpec", "CREPSSpec",
                 "GPInverseSpec", "GPForwardSpec", "BoTorchSpec", "GPREPSSpec", "PerturbDemos", "BackendDemos",
                 "ExplicitDemo"):
        undocumented = [k for k, v in defs[name]["properties"].items() if not v.get("description")]
        assert undocumented == [], (name, undocumented)
    assert set(defs["StageSpec"]["properties"]) == set(StageSpec.model_fields)
    assert set(defs["Regimen"]["properties"]) == set(Regimen.model_fields)


def test_the_shipped_schema_is_what_kickctl_schema_writes(tmp_path):
    _exported(tmp_path)
    assert (REGIMENS / "regimen.schema.json").read_text() == (tmp_path / "regimen.schema.json").read_text(), \
        "regimens/regimen.schema.json is stale: run kickctl schema -o regimens/regimen.schema.json"


def test_schema_to_stdout_and_bad_output_exit_2(tmp_path):
    res = CliRunner().invoke(app, ["schema"])
    assert res.exit_code == 0 and json.loads(res.stdout)["title"] == "kickctl regimen"
    res = CliRunner().invoke(app, ["schema", "-o", str(tmp_path)])
    assert res.exit_code == 2 and "is a folder" in res.stderr and "Traceback" not in res.stderr
    res = CliRunner().invoke(app, ["schema", "-o", str(tmp_path / "no" / "such" / "dir.json")])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1


def test_line_col_errors_still_count_the_schema_line(tmp_path):
    f = tmp_path / "x.yaml"
    f.write_text(LINE + "\ntask: stand\nstages:\n  - name: goal\n    xf: [y, z]\n    tolerence: 0.05\n")
    with pytest.raises(RegimenError) as exc:
        load_regimen(f)
    issue = next(i for i in exc.value.issues if "tolerence" in str(i))
    assert (issue.source.line, issue.source.col) == (6, 5)
    assert f.read_text().splitlines()[issue.source.line - 1][issue.source.col - 1:].startswith("tolerence")
    res = CliRunner().invoke(app, ["validate", str(f)])
    assert res.exit_code == 2 and f"{f}:6:5 stages[0].tolerence" in res.stderr
