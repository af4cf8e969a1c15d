"""The JSON Schema of a regimen file, for editors (``kickctl schema``).

Made from the pydantic models of :mod:`kickctl.regimen.schema`
(``Regimen.model_json_schema()``): every field's docstring is its
``description``, so a YAML language server shows a field's documentation as it
completes it, and unknown keys are refused (``additionalProperties: false``,
the models' ``extra="forbid"``). Two things the models cannot say by
themselves are added here:

* ``task`` and ``backend`` are names of registries read when a regimen is
  validated (:data:`kickctl.tasks.TASKS`, :data:`kickctl.backends.BACKENDS`);
  the schema lists the names registered when it is written, as an ``enum``.
* A file with ``extends:`` holds only what it changes from its parent: it needs
  neither ``task`` nor ``stages``, ``stages`` may be a mapping from list index to
  the fields that change (``stages: {2: {tolerance: 0.2}}``), and a ``learner``
  may name only some of its kind's fields. Such a file is checked for known
  top-level keys and for the fields that merge whole; the resolved regimen
  (``kickctl validate --show``) is checked against the full schema.

Attach it to a regimen with a first line
``# yaml-language-server: $schema=regimen.schema.json`` (docs/regimens.md).
"""

from __future__ import annotations

import copy
import json
from typing import Any

__all__ = ["regimen_json_schema", "schema_text", "SCHEMA_ID", "SCHEMA_FILE", "schema_line_for"]

#: the schema's ``$id`` (a name, not a place it is fetched from)
SCHEMA_ID = "kickctl-regimen.schema.json"
#: the file name the shipped schema has beside the shipped regimens (``regimens/``)
SCHEMA_FILE = "regimen.schema.json"


def schema_line_for(path) -> str | None:
    """The first line that attaches the schema to a regimen written at ``path``, when the schema is in
    that folder (as in ``regimens/``); None elsewhere (a relative reference would name nothing)."""
    from pathlib import Path

    return f"# yaml-language-server: $schema={SCHEMA_FILE}" if (Path(path).parent / SCHEMA_FILE).is_file() else None


def regimen_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a regimen file, full or ``extends:``-ing another."""
    from kickctl.backends import BACKENDS
    from kickctl.regimen.schema import Regimen
    from kickctl.tasks import TASKS

    full = _by_kind(Regimen.model_json_schema())
    defs = full.pop("$defs", {})
    props = full["properties"]
    props["task"] = {**props["task"], "enum": list(TASKS)}
    props["backend"] = {**props["backend"], "enum": list(BACKENDS)}
    defs["Regimen"] = full

    # a file that extends another: any subset of the fields, stages and learner merged into the parent's
    partial_props = {k: copy.deepcopy(v) for k, v in props.items()}
    partial_props["stages"] = {
        "description": props["stages"].get("description", "") + " In a file with extends: the whole list, or "
                       "{index: fields that change} merged into the parent's stages.",
        "anyOf": [{"type": "array", "items": {"type": "object"}},
                  {"type": "object", "patternProperties": {r"^-?\d+$": {"type": "object"}},
                   "additionalProperties": False}]}
    partial_props["learner"] = {"description": props["learner"].get("description", "") + " In a file with "
                                "extends: the fields given replace the parent's (another kind replaces it whole).",
                                "type": "object"}
    extends_doc = "A regimen file this one modifies: its mappings merge under this file's, lists are replaced."
    partial = {"type": "object", "properties": {"extends": {"type": "string", "description": extends_doc},
                                                **partial_props},
               "required": ["extends"], "additionalProperties": False}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "kickctl regimen",
        "description": full.get("description", "") + " (a file with extends: holds only what it changes).",
        "type": "object",
        "if": {"type": "object", "required": ["extends"]},
        "then": {"$ref": "#/$defs/RegimenExtending"},
        "else": {"$ref": "#/$defs/Regimen"},
        "$defs": {**defs, "RegimenExtending": partial},
    }


def _by_kind(node):
    """``node`` with each learner union (``oneOf`` of the learner models, which pydantic writes for a
    callable discriminator) as a choice by ``kind`` (absent: ``lwr``), so that an editor reports the
    misspelt field of the chosen kind rather than "not valid under any of the given schemas"."""
    from kickctl.regimen.schema import LEARNERS

    refs = {f"#/$defs/{cls.__name__}": kind for kind, cls in LEARNERS.items()}
    if isinstance(node, list):
        return [_by_kind(v) for v in node]
    if not isinstance(node, dict):
        return node
    node = {k: _by_kind(v) for k, v in node.items()}
    choice = node.get("oneOf")
    if isinstance(choice, list) and choice and {c.get("$ref") for c in choice} == set(refs):
        node.pop("oneOf")
        chain: dict = {"$ref": next(r for r, k in refs.items() if k == "lwr")}
        for ref, kind in refs.items():
            if kind != "lwr":
                chain = {"if": {"required": ["kind"], "properties": {"kind": {"const": kind}}},
                         "then": {"$ref": ref}, "else": chain}
        node.update({"type": "object", "properties": {"kind": {"enum": list(refs.values()),
                                                               "description": "The learner's kind."}}, **chain})
    return node


def schema_text() -> str:
    """The schema as the file ``kickctl schema`` writes (sorted keys, two-space indent, final newline)."""
    return json.dumps(regimen_json_schema(), indent=2, sort_keys=True) + "\n"
