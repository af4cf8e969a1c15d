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

Backends obey one more rule: a backend (``analytic``, ``pybullet/``,
``hardware/``) imports its own modules, the shared backend modules
(:data:`BACKEND_SHARED`: the registry, ``base``, ``physics``, ``tracking``,
``limits``) and the layers below the backends, never a sibling backend. A
backend that needs another one's world asks the registry for it by name
(:func:`kickctl.backends.make_backend`), so it depends on the contract, not on
the other's code.

docs/architecture.md's "Layers" line is :func:`layers_line` (a test compares
them). ``python -m kickctl.layers`` prints the violations of the installed tree.

This module imports nothing of kickctl, so it sits in the lowest layer itself.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["LAYERS", "FORBIDDEN", "BACKENDS", "BACKEND_SHARED", "ALIASES", "Violation", "component_of", "layer_of",
           "imports_of", "forbidden", "violations", "layers_line"]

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
    ("sweeps",),
    ("comparison",),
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
#: What every backend may import of the backends component.
BACKEND_SHARED: tuple[str, ...] = ("kickctl.backends", "kickctl.backends.base", "kickctl.backends.physics",
                                   "kickctl.backends.tracking", "kickctl.backends.limits")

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


def imports_of(source: str, module: str, is_package: bool, known: set[str]) -> list[tuple[int, str]]:
    """``(line, imported module)`` for every import of the package in ``source``.

    ``from a import b`` names ``a.b`` when that is a module of ``known``, otherwise ``a``;
    relative imports are resolved against ``module``. Imports under ``if TYPE_CHECKING:`` are
    left out.
    """
    tree = ast.parse(source)
    exempt: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            exempt.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    package = module if is_package else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if id(node) in exempt:
            continue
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
    found = []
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
            mine = _backend_of(module)
            if _within(module, f"{PACKAGE}.backends") and _within(target, f"{PACKAGE}.backends") \
                    and not _within(target, mine or "\0") and target not in BACKEND_SHARED \
                    and (mine or _backend_of(target)):
                why = f"a backend imports only its own modules and {', '.join(BACKEND_SHARED)}" if mine else \
                    "the shared backend modules import no backend"
                found.append(Violation(display, line, module, target, why))
    return found


def layers_line(layers=LAYERS) -> str:
    """The layers as docs/architecture.md writes them: ``a``, ``b`` < ``c`` < ..."""
    return " < ".join(", ".join(f"`{c}`" for c in layer) for layer in layers) + "."


if __name__ == "__main__":
    bad = violations()
    print("\n".join(map(str, bad)) or "no import against the layers")
    sys.exit(1 if bad else 0)
