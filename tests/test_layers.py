"""The layers: what each imports (kickctl.layers, read from the source) and what each loads (in fresh
interpreters: the learner knows no YAML and no CLI)."""

from __future__ import annotations

import ast
import json
import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import kickctl
import kickctl.learning
import kickctl.regimen
from kickctl import layers
from kickctl.regimen import load, schema

LEARNING = sorted(f"kickctl.learning.{m.name}" for m in pkgutil.iter_modules(kickctl.learning.__path__))
#: the file reader's and the command line's libraries
CLI_ONLY = ("yaml", "typer", "rich", "click")


def _loaded_after(*statements: str) -> dict:
    """Run ``statements`` in a fresh interpreter; which of the watched modules it has loaded then."""
    watched = CLI_ONLY + ("numpy", "scipy", "pydantic", "kickctl.regimen.load")
    code = "; ".join(["import sys, json", *statements,
                      f"print(json.dumps({{m: m in sys.modules for m in {watched!r}}}))"])
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return json.loads(done.stdout.splitlines()[-1])


def test_the_learning_modules_are_the_ones_expected():
    assert {"kickctl.learning.model", "kickctl.learning.lwr", "kickctl.learning.stages"} <= set(LEARNING)
    assert "kickctl.learning.episode" not in LEARNING  # the episode, which drives a backend, is training's


def test_importing_every_learning_module_needs_no_yaml_nor_cli():
    # the CLI's libraries made unimportable: numba tries yaml for its own config file and goes on without
    # it, so "not loaded" is no longer the test; a learning module that imports one of them fails here
    blocked = [f"sys.modules[{m!r}] = None" for m in CLI_ONLY]
    loaded = _loaded_after(*blocked, *(f"import {m}" for m in LEARNING))
    assert not loaded["kickctl.regimen.load"], loaded
    with pytest.raises(subprocess.CalledProcessError) as failed:
        _loaded_after(*blocked, "import kickctl.regimen.load")  # the block bites
    assert "ModuleNotFoundError: import of yaml halted" in failed.value.stderr


def test_importing_the_learning_package_is_light():
    loaded = _loaded_after("import kickctl.learning")
    assert not any(loaded.values()), loaded


def test_the_regimen_package_loads_the_reader_on_first_use_only():
    loaded = _loaded_after("import kickctl.regimen", "from kickctl.regimen import Regimen, StageSpec")
    assert not loaded["yaml"] and not loaded["kickctl.regimen.load"], loaded
    loaded = _loaded_after("from kickctl.regimen import load_regimen")
    assert loaded["yaml"] and loaded["kickctl.regimen.load"]


def test_the_regimen_schema_loads_no_numerics():
    # every command line starts by reading a regimen: the LWR settings it validates must not pull
    # in the regression itself (scipy's k-d tree doubles the start-up time)
    loaded = _loaded_after("import kickctl.regimen.schema", "import kickctl.learning.params")
    assert not loaded["scipy"] and not loaded["yaml"], loaded


def test_the_regimen_package_serves_every_public_name_of_schema_and_load():
    assert set(kickctl.regimen.__all__) == set(schema.__all__) | set(load.__all__)
    for name in kickctl.regimen.__all__:
        assert getattr(kickctl.regimen, name) is getattr(schema if name in schema.__all__ else load, name)


# -- the layer order, enforced on the source (kickctl.layers) ---------------------------------------------------

ROOT = Path(kickctl.__file__).parent


def test_no_module_imports_against_the_layers():
    assert [str(v) for v in layers.violations()] == []


def test_every_module_is_in_a_layer_and_the_named_ones_are_where_the_docs_say():
    for path in ROOT.rglob("*.py"):
        module = ".".join(path.relative_to(ROOT.parent).with_suffix("").parts).removesuffix(".__init__")
        assert module == "kickctl" or layers.component_of(module) is not None, module
    order = [c for layer in layers.LAYERS for c in layer]
    assert {"decompose", "record", "stopping", "learning/features", "regimen/load", "io"} <= set(order)
    at = {c: layers.layer_of(c) for c in order}
    assert at["io"] == at["stopping"] < at["backends"] < at["record"] == at["regimen/schema"] < at["learning"]
    assert at["learning"] == at["runs"] == at["regimen/load"] < at["evaluation"] < at["training"] < at["decompose"]
    assert at["decompose"] < at["cli"]


def test_the_architecture_page_states_the_layers_of_the_module():
    text = (ROOT.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert layers.layers_line() in text.split("\n")


def test_the_regimen_checks_count_terms_without_the_regression():
    loaded = _loaded_after("import kickctl.learning.features")
    assert not loaded["scipy"], loaded


def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / "kickctl" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text), encoding="utf-8")
    return root / "kickctl"


def test_the_check_finds_a_deliberate_violation_of_each_kind(tmp_path):
    package = _tree(tmp_path, {
        "__init__.py": "",
        "tasks.py": """
            from typing import TYPE_CHECKING
            if TYPE_CHECKING:
                from kickctl.cli import main      # exempt: never runs
            def late():
                from kickctl import cli           # a function-local import of the top layer
            """,
        "cli.py": "import kickctl.tasks\nfrom kickctl.backends import make_backend\n",
        "runs.py": "from .training import x\n",            # a relative import of a higher layer
        "training.py": "from kickctl.runs import y\n",     # fine: runs is below training
        "regimen/__init__.py": "",
        "regimen/load.py": "from kickctl.learning.lwr import n_terms\n",   # a layer's neighbour
        "learning/__init__.py": "",
        "learning/lwr.py": "from kickctl.learning.params import P\n",   # fine: below
        "learning/params.py": "",
        "backends/__init__.py": "",
        "backends/contract.py": "from kickctl.backends.analytic import A\n",   # shared code importing a backend
        "backends/analytic.py": "import kickctl.backends.contract\nimport kickctl.tasks\n",   # fine
        "backends/pybullet/__init__.py": "from kickctl.backends.pybullet.scene import S\n",   # fine: its own
        "backends/pybullet/scene.py": "from kickctl.backends import analytic\n",   # a sibling backend
        "backends/hardware/__init__.py": "from kickctl.backends import make_backend\n",   # fine: the registry
        "stray.py": "",                                    # in no layer
    })
    found = {(Path(v.file).relative_to(package).as_posix(), v.line, v.target): v.why
             for v in layers.violations(package)}
    assert set(found) == {
        ("tasks.py", 6, "kickctl.cli"),
        ("runs.py", 1, "kickctl.training"),
        ("regimen/load.py", 1, "kickctl.learning.lwr"),
        ("backends/contract.py", 1, "kickctl.backends.analytic"),
        ("backends/pybullet/scene.py", 1, "kickctl.backends.analytic"),
        ("stray.py", 1, "-"),
    }, found
    assert found[("tasks.py", 6, "kickctl.cli")] == "cli is above tasks"
    assert found[("regimen/load.py", 1, "kickctl.learning.lwr")] == \
        "learning and regimen/load share a layer and are independent"
    assert found[("backends/pybullet/scene.py", 1, "kickctl.backends.analytic")].startswith(
        "a backend imports only its own modules and kickctl.backends, kickctl.backends.contract, "
        "kickctl.backends.registry")
    assert found[("backends/contract.py", 1, "kickctl.backends.analytic")] == \
        "the shared backend modules import no backend"


def test_the_check_exempts_only_what_is_under_if_type_checking():
    source = "import typing\nif typing.TYPE_CHECKING:\n    import kickctl.cli\nelse:\n    import kickctl.sweeps\n"
    assert layers.imports_of(source, "kickctl.tasks", False, set()) == [(5, "kickctl.sweeps")]


# -- the rules stated on their own, read from the source independently of the check ----------------------------

def _all_imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import of kickctl in a file, wherever it stands, ``if TYPE_CHECKING:`` included;
    ``from a import b`` as ``a.b``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            raise AssertionError(f"{path}:{node.lineno}: a relative import; the checks below read absolute ones")
    return [(line, name) for line, name in found if name == "kickctl" or name.startswith("kickctl.")]


def _under(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def test_the_learner_imports_no_backend_record_run_nor_signal():
    banned = ("kickctl.backends", "kickctl.record", "kickctl.runs", "kickctl.stopping")
    files = sorted((ROOT / "learning").rglob("*.py"))
    assert len(files) >= 10
    bad = [f"{path.relative_to(ROOT)}:{line}: {name}" for path in files for line, name in _all_imports(path)
           if any(_under(name, b) for b in banned)]
    assert bad == []
    # and the check says so too: learning may not import them although they are below it
    assert {c for c in layers.FORBIDDEN["learning"]} == {"backends", "record", "runs", "stopping"}
    for dest in ("backends", "record", "runs", "stopping"):
        assert layers.forbidden("learning", dest) is not None
        assert layers.forbidden("learning/params", dest) is not None
    assert layers.forbidden("learning", "regimen/schema") is None and layers.forbidden("training", "backends") is None


def test_no_backend_imports_a_sibling_backend():
    backends = [b.removeprefix("kickctl.backends.") for b in layers.BACKENDS]
    seen = set()
    for path in sorted((ROOT / "backends").rglob("*.py")):
        rel = path.relative_to(ROOT / "backends")
        mine = next((b for b in backends if rel.parts[0] in (b, b + ".py")), None)
        if mine is None:   # a shared module: it imports no backend at all
            assert not [n for _, n in _all_imports(path)
                        if any(_under(n, f"kickctl.backends.{b}") for b in backends)], rel
            continue
        seen.add(mine)
        for line, name in _all_imports(path):
            if _under(name, "kickctl.backends") and not _under(name, f"kickctl.backends.{mine}"):
                assert any(name == s or name.rpartition(".")[0] == s for s in layers.BACKEND_SHARED), \
                    f"{rel}:{line}: {name}"
    assert seen == set(backends)


def _copy_of_the_package(tmp_path: Path) -> Path:
    for path in ROOT.rglob("*.py"):
        dest = tmp_path / "kickctl" / path.relative_to(ROOT)
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(path.read_text(encoding="utf-8"), encoding="utf-8")
    return tmp_path / "kickctl"


def test_a_violation_planted_in_a_copy_of_the_package_fails_the_check(tmp_path):
    package = _copy_of_the_package(tmp_path)
    assert layers.violations(package) == []      # the copy is the package
    plants = {
        "learning/memory.py": "\ndef _planted():\n    from kickctl.record import TrialRecord\n    return TrialRecord\n",
        "learning/stages.py": "\nimport kickctl.stopping\n",
        "learning/params.py": "\nfrom kickctl.backends.contract import ParameterSpace\n",
        "backends/analytic/backend.py": "\nfrom kickctl.backends.pybullet import scene\n",
    }
    for name, text in plants.items():
        path = package / name
        path.write_text(path.read_text(encoding="utf-8") + text, encoding="utf-8")
    found = {(Path(v.file).relative_to(package).as_posix(), v.target): v.why for v in layers.violations(package)}
    assert set(found) == {("learning/memory.py", "kickctl.record"), ("learning/stages.py", "kickctl.stopping"),
                          ("learning/params.py", "kickctl.backends.contract"),
                          ("backends/analytic/backend.py", "kickctl.backends.pybullet.scene")}, found
    assert found[("learning/memory.py", "kickctl.record")].startswith("learning may not import record")
    assert found[("learning/stages.py", "kickctl.stopping")].startswith("learning may not import stopping")
    assert found[("learning/params.py", "kickctl.backends.contract")] == "backends is above learning/params"
    assert found[("backends/analytic/backend.py", "kickctl.backends.pybullet.scene")].startswith("a backend imports only")


# -- the backends from outside: the contract and the registry, a concrete backend only where allowed -----------

def test_outside_the_backends_no_module_imports_a_concrete_backend_but_the_allowed():
    concrete = layers.BACKENDS
    bad, used = [], set()
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if rel.parts[0] == "backends":
            continue
        module = ".".join(("kickctl", *rel.with_suffix("").parts)).removesuffix(".__init__")
        for line, name in _all_imports(path):
            hit = next((b for b in concrete if _under(name, b)), None)
            if hit is None:
                continue
            key = next((k for k in layers.CONCRETE_ALLOWED if _under(module, k[0]) and k[1] == hit), None)
            (used.add(key) if key else bad.append(f"{rel}:{line}: {name}"))
    assert bad == []
    assert used == set(layers.CONCRETE_ALLOWED)      # every allowance is needed
    # the hardware world reaches PyBullet by name, through the contract: no import of it at all
    world = ROOT / "backends" / "hardware" / "world.py"
    assert not [n for _, n in _all_imports(world) if _under(n, "kickctl.backends.pybullet")]
    assert ("kickctl.training", "kickctl.backends.pybullet") not in layers.CONCRETE_ALLOWED   # it uses the registry


def test_the_check_finds_a_concrete_backend_imported_from_outside(tmp_path):
    package = _tree(tmp_path, {
        "__init__.py": "",
        "tasks.py": "",
        "backends/__init__.py": "from kickctl.backends.registry import make_backend\n",
        "backends/contract.py": "import kickctl.tasks\n",
        "backends/registry.py": "from kickctl.backends.contract import Backend\n",
        "backends/analytic.py": "from kickctl.backends.contract import Backend\n",
        "backends/hardware/__init__.py": "",
        "backends/hardware/emulator.py": "",
        "evaluation.py": "from kickctl.backends import make_backend\nfrom kickctl.backends.contract import Backend\n",
        "gym/__init__.py": "from kickctl.backends import analytic\n",            # a concrete backend
        "training/__init__.py": "from kickctl.backends.analytic import AnalyticBackend\n",   # not allowed either
        "cli/__init__.py": "",
        "cli/bridge.py": "from kickctl.backends.hardware.emulator import serve_cli\n",   # allowed
        "cli/train.py": "import kickctl.backends.hardware\n",     # the allowance is cli.bridge's only
        "studies/__init__.py": "",
        "studies/transfer.py": "",                     # allowed, and no longer used: reported
        "backends/scratch.py": "",
        "runs.py": "import kickctl.backends.scratch\n",    # a backends module that is not a shared one
    })
    found = {(Path(v.file).relative_to(package).as_posix(), v.target): v.why for v in layers.violations(package)}
    assert set(found) == {("gym/__init__.py", "kickctl.backends.analytic"),
                          ("training/__init__.py", "kickctl.backends.analytic"),
                          ("cli/train.py", "kickctl.backends.hardware"),
                          ("studies/transfer.py", "kickctl.backends.hardware"),
                          ("runs.py", "kickctl.backends.scratch")}, found
    assert found[("runs.py", "kickctl.backends.scratch")].startswith(
        "kickctl.backends.scratch is no shared backend module: outside the backends import ")
    assert found[("gym/__init__.py", "kickctl.backends.analytic")].startswith(
        "kickctl.backends.analytic is a concrete backend: outside the backends import kickctl.backends, ")
    assert found[("studies/transfer.py", "kickctl.backends.hardware")] == \
        "CONCRETE_ALLOWED names an import no longer made"


# -- the tests: public names, a private one only where TEST_PRIVATE says why -----------------------------------

def test_no_test_reaches_a_private_name_unless_allowed():
    assert [str(v) for v in layers.violations_in_tests()] == []
    assert layers.TEST_PRIVATE and all(why.strip() for why in layers.TEST_PRIVATE.values())


def test_a_private_reach_planted_in_a_test_fails_the_check(tmp_path):
    tests = tmp_path / "tests"
    tests.mkdir()
    (tests / "test_ok.py").write_text(textwrap.dedent("""
        import kickctl.evaluation as ev
        from kickctl import layers
        from kickctl.learning.creps import _dual, reps_weights        # _dual is allowed (TEST_PRIVATE)
        from test_helpers import _local                                # a test module's own: not kickctl's
        ev.evaluate_model, layers.LAYERS, _dual, reps_weights, _local
        class Fake:
            def _trial(self):
                return self._h                                         # an object's own attribute
        """), encoding="utf-8")
    deep = tests / "learning" / "gp"                                    # the folders that mirror the package
    deep.mkdir(parents=True)
    (tests / "support").mkdir()
    (tests / "support" / "fakes.py").write_text("from kickctl.evaluation import _peer_model\n", encoding="utf-8")
    (deep / "test_planted.py").write_text(textwrap.dedent("""
        import kickctl.evaluation
        import kickctl.executors._planted                              # a private module
        from kickctl import evaluation as ev
        from kickctl.evaluation import _predict_all
        def test_x(monkeypatch):
            kickctl.evaluation._predict_all
            monkeypatch.setattr(ev, "_predict_all", None)
            monkeypatch.setattr("kickctl.evaluation._predict_all", None)
        """), encoding="utf-8")
    found = layers.violations_in_tests(tests)
    planted = sorted((v.source, v.line, v.target) for v in found if v.file != str(tests))
    assert planted == [("tests.learning.gp.test_planted", 3, "kickctl.executors._planted"),
                       ("tests.learning.gp.test_planted", 5, "kickctl.evaluation._predict_all"),
                       ("tests.learning.gp.test_planted", 7, "kickctl.evaluation._predict_all"),
                       ("tests.learning.gp.test_planted", 8, "kickctl.evaluation._predict_all"),
                       ("tests.learning.gp.test_planted", 9, "kickctl.evaluation._predict_all"),
                       ("tests.support.fakes", 1, "kickctl.evaluation._peer_model")], planted
    assert {Path(v.file) for v in found if v.file != str(tests)} == {deep / "test_planted.py",
                                                                      tests / "support" / "fakes.py"}
    # the allowances these two files do not use are reported: an allowance is for a test that needs it
    unused = {v.target for v in found if v.file == str(tests)}
    assert unused == {f"{m}.{n}" for m, n in layers.TEST_PRIVATE} - {"kickctl.learning.creps._dual"}


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(12)
