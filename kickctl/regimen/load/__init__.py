"""Reading regimen files: YAML with source marks, ``extends:``, ``--set`` overrides, errors.

The reader in four parts, each a module:

* :mod:`.source` -- YAML composed with source marks, the input limits
  (:data:`MAX_FILE_BYTES`, :data:`MAX_NODES`, :data:`MAX_DEPTH`), and the error
  types (:class:`Source`, :class:`RegimenIssue`, :class:`RegimenError`);
* :mod:`.compose` -- ``extends:`` and ``--set`` (:func:`parse_set`);
* :mod:`.messages` -- pydantic errors mapped back to ``file:line:col``;
* :mod:`.checks` -- semantic checks against the task and the backend
  (:func:`check_against_backend`).

This module holds the entry points: only then is the plain data handed to
pydantic (the models of :mod:`kickctl.regimen.schema`), and every pydantic
error location and every semantic check is mapped back to the node it
concerns, hence to ``file:line:col``.
"""

from __future__ import annotations

import sys
import types
from dataclasses import dataclass, field as dc_field
from pathlib import Path
from typing import Sequence

import yaml
from pydantic import ValidationError

from kickctl.regimen.load import source as _source
from kickctl.regimen.load.checks import _semantic_issues, check_against_backend
from kickctl.regimen.load.compose import _apply_set, _read_tree, parse_set
from kickctl.regimen.load.messages import _issues_from_validation, _sorted
from kickctl.regimen.load.source import (MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, RegimenError, RegimenIssue, Source,
                                         _find, _Node, _parse_yaml, format_path)
from kickctl.regimen.schema import GoalSpec, Regimen

__all__ = [
    "Source", "RegimenError", "RegimenIssue", "ResolvedRegimen", "format_path", "load_regimen",
    "resolve_regimen", "regimen_from_text", "check_against_backend", "parse_set", "dump_regimen",
]


@dataclass
class ResolvedRegimen:
    """A validated regimen with the merged source tree (to report later errors by line)."""

    regimen: Regimen
    file: str
    overrides: tuple[str, ...] = ()
    _tree: _Node | None = dc_field(default=None, repr=False)

    def source_of(self, path: tuple) -> Source:
        return _find(self._tree, path).source if self._tree is not None else Source(self.file)

    def data(self) -> dict:
        """The resolved regimen as plain data, every default filled in."""
        return self.regimen.model_dump(mode="json")


def _validate_tree(tree: _Node, display: str, overrides: tuple[str, ...]) -> ResolvedRegimen:
    try:
        reg = Regimen.model_validate(tree.plain())
    except ValidationError as exc:
        raise RegimenError(_issues_from_validation(tree, exc)) from None
    issues = _semantic_issues(reg, tree)
    if issues:
        raise RegimenError(_sorted(issues))
    return ResolvedRegimen(_with_goal_recorded(reg), display, overrides, tree)


def _with_goal_recorded(reg: Regimen) -> Regimen:
    """``reg`` with its ``goal`` filled in from its task, so that the resolved regimen records the
    geometry (no distance for a task that draws it per goal)."""
    from kickctl.tasks import task_of

    task = task_of(reg)
    g = task.goal
    goal = GoalSpec(distance=None if "distance" in task.x0_names else g.distance, width=g.width, height=g.height)
    return reg if reg.goal == goal else reg.model_copy(update={"goal": goal})


def resolve_regimen(path: str | Path, overrides: Sequence[str] = ()) -> ResolvedRegimen:
    """Read a regimen file, follow ``extends:``, apply ``--set`` overrides and validate.

    Parameters
    ----------
    path : str or Path
        The regimen file. Relative ``extends:`` names are taken from its folder.
    overrides : sequence of str
        ``KEY=VALUE`` items as given to ``--set``: a dotted path (list indices as
        numbers, e.g. ``stages.2.tolerance``) and a YAML value (``[1, 2]`` works).

    Returns
    -------
    ResolvedRegimen

    Raises
    ------
    RegimenError
        With one :class:`RegimenIssue` per problem, each printed as
        ``file:line:col field.path: message (got ...)``.
    """
    display = str(path)
    p = Path(path)
    tree = _read_tree(p, display, (p.resolve(),), None)
    for item in overrides:
        key, value = parse_set(item)
        _apply_set(tree, key, value)
    return _validate_tree(tree, display, tuple(overrides))


def load_regimen(path: str | Path, overrides: Sequence[str] = ()) -> Regimen:
    """Like :func:`resolve_regimen`, returning only the :class:`Regimen`."""
    return resolve_regimen(path, overrides).regimen


def regimen_from_text(text: str, name: str = "<regimen>") -> ResolvedRegimen:
    """Validate regimen YAML given as text (no ``extends:``)."""
    tree = _parse_yaml(text, name)
    if "extends" in tree.value:
        raise RegimenError([RegimenIssue(tree.value["extends"].source, ("extends",), "extends is not allowed here")])
    return _validate_tree(tree, name, ())


def dump_regimen(resolved: ResolvedRegimen, header: str = "") -> str:
    """The resolved regimen as YAML (after extends and overrides, every default filled in)."""
    body = yaml.safe_dump(resolved.data(), sort_keys=False, default_flow_style=None, width=100)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    return ("\n".join(lines) + "\n" if lines else "") + body


_LIMITS = ("MAX_FILE_BYTES", "MAX_NODES", "MAX_DEPTH")


class _Reader(types.ModuleType):
    """This module, whose input limits are those of :mod:`.source`: setting
    ``kickctl.regimen.load.MAX_NODES`` (as a test lowering a limit does) sets the one the
    reader uses."""

    def __setattr__(self, name, value):
        if name in _LIMITS:
            setattr(_source, name, value)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Reader
