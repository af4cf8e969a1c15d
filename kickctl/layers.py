"""The layers of kickctl, in one place, and the check that the imports keep to them.

:data:`LAYERS` lists the package's components from the bottom up. A module may
import a module of its own component and of any component in a lower layer;
components that share a layer are independent of each other. Imports are read
from the source with :mod:`ast`, wherever they stand (a function-local import
counts like one at the top of the file); only imports under ``if TYPE_CHECKING:``
are exempt, since they never run (annotations only).

Some imports the order allows are forbidden all the same (:data:`FORBIDDEN`):
the learner (``learning`` and its sub-components) imports no backend, no trial
record, no run directory and no stop signal, so its models can be used and
tested without any of them.

Backends obey two more rules. A backend (``analytic``, ``pybullet/``, ``hardware/``) imports
its own modules, the shared backend modules (:data:`BACKEND_SHARED`: the package, the contract,
the registry, ``physics``, ``tracking``, ``limits``) and the layers below the backends, never a
sibling backend: a backend that needs another one's world asks the registry for it by name
(:func:`kickctl.backends.make_backend`) and uses it through the contract
(:mod:`kickctl.backends.contract`). And a module outside the backends imports those shared
modules only, never a concrete backend, unless :data:`CONCRETE_ALLOWED` names the pair with
its reason.

The tests (every ``.py`` file under ``tests/``, its support package included:
:func:`violations_in_tests`) may import any public name of kickctl; a
private one (``from kickctl.x import _y``, ``kickctl.x._y``, ``monkeypatch.setattr(x, "_y",
...)``, a private module such as ``kickctl.x._y``) only where :data:`TEST_PRIVATE` names the
(module, name) with its reason. An allowance that nothing uses any more is reported too, so
the lists stay the truth.

The studies (``kickctl/studies/``, the reports' code) are a component like any other: above the
study library, below the command line, with no allowance of their own but those listed here.

docs/architecture.md's "Layers" line is :func:`layers_line` (a test compares
them). ``python -m kickctl.layers`` prints the violations of the installed tree and of the
checkout's ``tests/`` beside it (if there is one).

This module imports nothing of kickctl, so it sits in the lowest layer itself.
"""

from __future__ import annotations

import ast
import functools
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["LAYERS", "FORBIDDEN", "BACKENDS", "BACKEND_SHARED", "CONCRETE_ALLOWED", "TEST_PRIVATE", "ALIASES",
           "Violation", "component_of", "layer_of", "imports_of", "private_reaches", "forbidden", "violations",
           "violations_in_tests", "layers_line"]

#: The components, bottom layer first; a component is a module or a package, named by its path
#: under kickctl/ without ``.py`` (``regimen/schema`` is kickctl.regimen.schema).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("layers", "io", "address", "stopping", "tasks", "learning/params", "learning/features", "flatten", "stats"),
    ("backends", "format"),
    ("record", "regimen/schema"),
    ("learning", "runs", "regimen/load", "regimen/editor_schema"),
    ("evaluation", "gym"),
    ("training",),
    ("executors", "decompose"),
    ("sweeps", "comparison"),
    ("plots",),
    ("api",),
    ("study",),
    ("studies", "report", "export_mlflow"),
    ("cli",),
)

#: Lower components a component may not import all the same (nor may its sub-components, such as
#: ``learning/params``): the learner knows nothing of robots, runs or signals. It sits above the
#: backends only because its settings (``regimen/schema``) name the registered backends.
FORBIDDEN: dict[str, tuple[str, ...]] = {"learning": ("backends", "record", "runs", "stopping")}

#: Modules that belong to another component than their path says: the regimen package's
#: ``__init__`` serves the reader's names (it loads the reader on first use).
ALIASES: dict[str, str] = {"kickctl.regimen": "regimen/load"}

#: The backends, each a module or package under kickctl/backends/.
BACKENDS: tuple[str, ...] = ("kickctl.backends.analytic", "kickctl.backends.pybullet", "kickctl.backends.hardware")
#: What every backend, and every module outside the backends, may import of the backends component:
#: the package (the contract's core names and the registry's), the contract, the registry and the
#: physics, tracker and joint-limit records the backends share.
BACKEND_SHARED: tuple[str, ...] = ("kickctl.backends", "kickctl.backends.contract", "kickctl.backends.registry",
                                   "kickctl.backends.physics", "kickctl.backends.tracking", "kickctl.backends.limits")

#: (module outside the backends, concrete backend) -> why it imports that backend itself rather
#: than asking the registry (a module is named with its sub-modules: ``kickctl.cli`` would be
#: every command). Each entry must be used: an unused one is a violation.
CONCRETE_ALLOWED: dict[tuple[str, str], str] = {
    ("kickctl.cli.bridge", "kickctl.backends.hardware"):
        "`kickctl bridge` serves the bridge protocol (hardware.emulator.serve_cli), the server side of the "
        "hardware backend, not a backend the registry makes",
    ("kickctl.studies.transfer", "kickctl.backends.hardware"):
        "the transfer study serves the emulated cell on loopback (EmulatedCell, PyBulletWorld) for its "
        "hardware runs, as `kickctl bridge --emulate` does",
    ("kickctl.studies.dimension", "kickctl.backends.pybullet"):
        "mass_effect re-weighs the PyBullet scene's ball (its ball record and the physics client), "
        "which no backend option offers",
}

#: (module, private name) -> why a test reaches it; the tests reach no other private name of
#: kickctl (:func:`violations_in_tests`). Each entry must be used: an unused one is a violation.
TEST_PRIVATE: dict[tuple[str, str], str] = {
    # numerics checked against independent truth below the public models
    ("kickctl.learning.creps", "_dual"): "the REPS dual's gradient against finite differences",
    ("kickctl.learning.gp.posterior", "_Posterior"): "the posterior and its derivatives against scikit-learn's "
                                                     "fit and finite differences",
    ("kickctl.learning.gp.posterior", "_Factor"): "the factor grown a row at a time against the kernel "
                                                  "matrix's Cholesky factor",
    ("kickctl.learning.gp.likelihood", "_neg_lml"): "the compiled likelihood against the numpy reference",
    ("kickctl.learning.gp.likelihood", "_neg_lml_numpy"): "the numpy reference the compiled likelihood is held to",
    ("kickctl.learning.gp.compiled", "_eigh"): "the compiled eigen-decomposition against numpy's",
    ("kickctl.regimen.load.source", "_parsed"): "a regimen read by libyaml's parser against PyYAML's own, "
                                                "node by node with its file positions",
    ("kickctl.regimen.load.source", "_Loader"): "PyYAML's own parser, the reference the libyaml path is held to",
    ("kickctl.regimen.load.source", "_CLoader"): "libyaml's parser, the fast path held to PyYAML's own",
    ("kickctl.learning.gp", "_scheduled"): "counts the refits by wrapping the module's optimise_lml "
                                           "(the schedule is a pure function of the data size)",
    # a part of a run's machinery driven on its own
    ("kickctl.executors.ray", "_ray_episode"): "a retried Ray task, run as the task body on a store that "
                                               "holds a dead attempt's trials",
    ("kickctl.executors.ray", "_TrialStore"): "the trial store that retried task replays from",
    ("kickctl.report", "_Job"): "a report page's context as data (its provenance), without rendering GIFs",
    # a study's wording tested on hand-made rows, without the study's runs
    ("kickctl.studies.decomposition", "_method"): "the method section rendered from the code's settings",
    ("kickctl.studies.transfer", "_correlation_lines"): "the template's correlation rows from synthetic episodes",
}

PACKAGE = "kickctl"


@dataclass(frozen=True)
class Violation:
    """One import against the layers: ``file:line: source imports target (why)``."""

    file: str
    line: int
    source: str
    target: str
    why: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.source} imports {self.target} ({self.why})"


def _module_name(component: str) -> str:
    return f"{PACKAGE}." + component.replace("/", ".")


def _within(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def component_of(module: str, layers=LAYERS) -> str | None:
    """The component ``module`` belongs to (the longest matching one), None if it is in none."""
    if module in ALIASES:
        return ALIASES[module]
    best = None
    for layer in layers:
        for component in layer:
            if _within(module, _module_name(component)) and (best is None or len(component) > len(best)):
                best = component
    return best


def layer_of(component: str, layers=LAYERS) -> int:
    """The index of the layer holding ``component`` (0 is the bottom)."""
    return next(i for i, layer in enumerate(layers) if component in layer)


def _in_component(component: str, parent: str) -> bool:
    return component == parent or component.startswith(parent + "/")


def forbidden(source: str, dest: str, rules=FORBIDDEN) -> str | None:
    """Why component ``source`` may not import component ``dest`` by :data:`FORBIDDEN`, None if it may."""
    for owner, banned in rules.items():
        if _in_component(source, owner) and not _in_component(dest, owner):
            hit = next((b for b in banned if _in_component(dest, b)), None)
            if hit is not None:
                return f"{owner} may not import {hit}: it knows nothing of {', '.join(banned)}"
    return None


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


@functools.lru_cache(maxsize=1024)
def _parsed(source: str) -> ast.Module:
    """``source`` parsed (the checks read a file several times; none changes a tree)."""
    return ast.parse(source)


def _statements(body: list[ast.stmt]):
    """Every statement in ``body`` and in the statements nested in it (an import is a statement, so no
    expression is visited: a tenth of the nodes), leaving out the body of an ``if TYPE_CHECKING:``."""
    for node in body:
        yield node
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            yield from _statements(node.orelse)
            continue
        for field in ("body", "orelse", "finalbody"):
            nested = getattr(node, field, None)
            if isinstance(nested, list):
                yield from _statements(nested)
        for clause in (*getattr(node, "handlers", ()), *getattr(node, "cases", ())):
            yield from _statements(clause.body)


def imports_of(source: str, module: str, is_package: bool, known: set[str]) -> list[tuple[int, str]]:
    """``(line, imported module)`` for every import of the package in ``source``.

    ``from a import b`` names ``a.b`` when that is a module of ``known``, otherwise ``a``;
    relative imports are resolved against ``module``. Imports under ``if TYPE_CHECKING:`` are
    left out.
    """
    package = module if is_package else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in _statements(_parsed(source).body):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - (node.level - 1)]
                base = ".".join(parts + ([base] if base else []))
            for a in node.names:
                full = f"{base}.{a.name}"
                found.append((node.lineno, full if full in known else base))
    return sorted({(line, name) for line, name in found if _within(name, PACKAGE)})


def _modules(root: Path) -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package) for every .py file under ``root`` (the package folder)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts.pop()
        out[".".join(parts)] = (path, is_package)
    return out


def _backend_of(module: str) -> str | None:
    return next((b for b in BACKENDS if _within(module, b)), None)


def violations(root: str | Path | None = None, layers=LAYERS) -> list[Violation]:
    """Every import under ``root`` (the kickctl package folder; by default this one) against
    ``layers``, :data:`FORBIDDEN` and the backend rule; a module in no component is reported too."""
    root = Path(root) if root is not None else Path(__file__).parent
    modules = _modules(root)
    known = set(modules)
    found, used = [], set()
    for module, (path, is_package) in modules.items():
        display = str(path)
        if module == PACKAGE:   # the package's facade: above every layer, imported by no module
            continue
        source = component_of(module, layers)
        if source is None:
            found.append(Violation(display, 1, module, "-", "the module is in no layer of kickctl.layers.LAYERS"))
            continue
        for line, target in imports_of(path.read_text(encoding="utf-8"), module, is_package, known):
            if target == PACKAGE:
                found.append(Violation(display, line, module, target, "the package facade is for users only"))
                continue
            dest = component_of(target, layers)
            if dest is None:
                found.append(Violation(display, line, module, target, "the imported module is in no layer"))
                continue
            if dest != source:
                src_layer, dest_layer = layer_of(source, layers), layer_of(dest, layers)
                if dest_layer > src_layer:
                    found.append(Violation(display, line, module, target, f"{dest} is above {source}"))
                elif dest_layer == src_layer:
                    found.append(Violation(display, line, module, target,
                                           f"{dest} and {source} share a layer and are independent"))
                elif (why := forbidden(source, dest)) is not None:
                    found.append(Violation(display, line, module, target, why))
            mine, theirs = _backend_of(module), _backend_of(target)
            if not _within(module, f"{PACKAGE}.backends"):
                if _within(target, f"{PACKAGE}.backends") and target not in BACKEND_SHARED:
                    allowed = next((key for key in CONCRETE_ALLOWED
                                    if _within(module, key[0]) and key[1] == theirs), None)
                    if allowed is None:
                        what = f"{theirs} is a concrete backend" if theirs else f"{target} is no shared backend module"
                        found.append(Violation(display, line, module, target,
                                               f"{what}: outside the backends import {', '.join(BACKEND_SHARED)}, "
                                               "or name the pair in CONCRETE_ALLOWED"))
                    used.add(allowed)
            elif _within(target, f"{PACKAGE}.backends") and not _within(target, mine or "\0") \
                    and target not in BACKEND_SHARED and (mine or theirs):
                why = f"a backend imports only its own modules and {', '.join(BACKEND_SHARED)}" if mine else \
                    "the shared backend modules import no backend"
                found.append(Violation(display, line, module, target, why))
    for key in CONCRETE_ALLOWED:
        if key not in used and any(_within(m, key[0]) for m in modules):
            path = modules.get(key[0], (Path(key[0]), False))[0]
            found.append(Violation(str(path), 1, key[0], key[1], "CONCRETE_ALLOWED names an import no longer made"))
    return found


def _dotted(node: ast.expr) -> list[str] | None:
    """``a.b.c`` as ``["a", "b", "c"]``; None if ``node`` is not a chain of names."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return [node.id, *reversed(parts)]


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _reach(parts: list[str], known: set[str]) -> tuple[str, str] | None:
    """The (module, private name) that the dotted path ``parts`` (``kickctl.x._y.z``) reaches,
    None if it reaches none: the first private part after the longest known module prefix."""
    module = parts[0]
    for part in parts[1:]:
        if _private(part):
            return module, part
        if f"{module}.{part}" not in known:
            return None
        module = f"{module}.{part}"
    return None


def private_reaches(source: str, known: set[str]) -> list[tuple[int, str, str]]:
    """``(line, module, name)`` for every private name of the package that ``source`` (a test
    file) reaches: imported (``from kickctl.x import _y``, ``import kickctl.x._y``), read as an
    attribute of a module (``kickctl.x._y``, ``x._y`` after ``from kickctl import x``), named by a
    string (``monkeypatch.setattr("kickctl.x._y", ...)``) or by a module and a string
    (``monkeypatch.setattr(x, "_y", ...)``, ``getattr(x, "_y")``). ``known`` is the package's
    module names. Private attributes of objects are not seen: only names of modules are.
    """
    tree = _parsed(source)
    bound: dict[str, str] = {}     # a local name -> the module of the package it is
    found: set[tuple[int, str, str]] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if not _within(a.name, PACKAGE):
                    continue
                if (hit := _reach(a.name.split("."), known | {a.name})) is not None:
                    found.add((node.lineno, *hit))
                if a.asname:
                    bound[a.asname] = a.name
                else:
                    bound[a.name.split(".")[0]] = a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and _within(node.module or "", PACKAGE):
            base = node.module
            if (hit := _reach(base.split("."), known | {base})) is not None:
                found.add((node.lineno, *hit))
                continue
            for a in node.names:
                if _private(a.name):
                    found.add((node.lineno, base, a.name))
                elif f"{base}.{a.name}" in known:
                    bound[a.asname or a.name] = f"{base}.{a.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and (parts := _dotted(node)) and parts[0] in bound \
                and not isinstance(getattr(node, "ctx", None), ast.Del):
            hit = _reach([*bound[parts[0]].split("."), *parts[1:]], known)
            if hit is not None:
                found.add((node.lineno, *hit))
        elif isinstance(node, ast.Call):
            args = node.args
            for arg in args:
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str) and _within(arg.value, PACKAGE) \
                        and all(p.isidentifier() for p in arg.value.split(".")):
                    if (hit := _reach(arg.value.split("."), known)) is not None:
                        found.add((node.lineno, *hit))
            if len(args) >= 2 and (parts := _dotted(args[0])) and parts[0] in bound \
                    and isinstance(args[1], ast.Constant) and isinstance(args[1].value, str):
                module = ".".join([*bound[parts[0]].split("."), *parts[1:]])
                if module in known and _private(args[1].value):
                    found.add((node.lineno, module, args[1].value))
    return sorted(found)


def violations_in_tests(tests: str | Path | None = None, root: str | Path | None = None) -> list[Violation]:
    """Every private name of the package (under ``root``, by default this one) that a test file
    under ``tests`` (by default the checkout's ``tests/`` beside the package; none if there is
    none) reaches and :data:`TEST_PRIVATE` does not allow, and every allowance no test uses."""
    root = Path(root) if root is not None else Path(__file__).parent
    tests = Path(tests) if tests is not None else root.parent / "tests"
    if not tests.is_dir():
        return []
    known = set(_modules(root))
    found, used = [], set()
    for path in sorted(tests.rglob("*.py")):
        for line, module, name in private_reaches(path.read_text(encoding="utf-8"), known):
            if (module, name) in TEST_PRIVATE:
                used.add((module, name))
                continue
            found.append(Violation(str(path), line, ".".join(path.relative_to(tests.parent).with_suffix("").parts),
                                   f"{module}.{name}",
                                   "a test reaches a private name; use a public one, or name it in TEST_PRIVATE "
                                   "with the reason"))
    found += [Violation(str(tests), 1, "tests", f"{module}.{name}", "TEST_PRIVATE names a reach no test makes")
              for module, name in TEST_PRIVATE if (module, name) not in used]
    return found


def layers_line(layers=LAYERS) -> str:
    """The layers as docs/architecture.md writes them: ``a``, ``b`` < ``c`` < ..."""
    return " < ".join(", ".join(f"`{c}`" for c in layer) for layer in layers) + "."


if __name__ == "__main__":
    bad = violations() + violations_in_tests()
    print("\n".join(map(str, bad)) or "no import against the layers")
    sys.exit(1 if bad else 0)
