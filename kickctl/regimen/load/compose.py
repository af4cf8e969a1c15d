"""Composing a regimen's tree: ``extends:`` parents merged under the child, ``--set`` values grafted on.

``extends:`` merges a parent's tree under the child's (mappings recursively,
lists replaced whole, a list's items overridable by index, a learner of
another kind replaced whole); ``--set`` grafts values onto the merged tree.
Each value keeps its :class:`~.source.Source`, so a later error names the file
line or the ``--set`` item that gave it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from kickctl.regimen.load import source
from kickctl.regimen.load.source import (RegimenError, RegimenIssue, Source, _check_extent, _Loader, _Node, _parse_yaml,
                                         _short)
from kickctl.regimen.schema import DEFAULT_LEARNER_KIND

def _read_tree(path: Path, display: str, seen: tuple[Path, ...], from_src: Source | None) -> _Node:
    """Read ``path`` and, recursively, its ``extends:`` parents; return the merged tree."""

    def unreadable(message: str) -> RegimenError:  # said where the file was named
        return RegimenError([RegimenIssue(from_src or Source(display), ("extends",) if from_src else (), message)])

    try:
        with path.open("rb") as f:
            data = f.read(source.MAX_FILE_BYTES + 1)
        if len(data) > source.MAX_FILE_BYTES:
            raise unreadable(f"regimen file {display} is larger than {source.MAX_FILE_BYTES / 2**20:g} MiB "
                             f"(a regimen has a few kB)")
        text = data.decode("utf-8")
    except FileNotFoundError:
        raise unreadable(f"regimen file not found: {display}") from None
    except IsADirectoryError:
        raise unreadable(f"regimen path is a directory, not a file: {display}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise unreadable(f"cannot read regimen file {display}: {getattr(e, 'strerror', None) or e}") from None
    tree = _parse_yaml(text, display)
    ext = tree.value.pop("extends", None)
    if ext is None:
        return tree
    if not isinstance(ext.value, str) or not ext.value:
        raise RegimenError([RegimenIssue(ext.source, ("extends",), f"expected a file name (got {_short(ext.plain())})")])
    ppath = (path.parent / ext.value)
    pdisplay = str(Path(display).parent / ext.value) if not Path(ext.value).is_absolute() else ext.value
    key = ppath.resolve()
    if key in seen:
        raise RegimenError([RegimenIssue(ext.source, ("extends",), f"extends cycle: {ext.value} is already being read")])
    parent = _read_tree(ppath, pdisplay, seen + (key,), ext.source)
    return _merge(parent, tree)


def _learner_kind(node: _Node):
    kind = node.value.get("kind")
    return DEFAULT_LEARNER_KIND if kind is None else kind.value


def _merge(base: _Node, over: _Node, key: str | None = None) -> _Node:
    """Mappings merge recursively; anything else (lists included) is replaced whole,
    except that a mapping keyed by list indices (``stages: {2: {tolerance: 0.2}}``)
    merges into those items of the parent's list, and that a ``learner`` that names
    another ``kind`` than the parent's replaces it whole (the options of one kind do
    not apply to another; one that names none changes fields of the parent's)."""
    if isinstance(base.value, list) and isinstance(over.value, dict) and over.value \
            and all(re.fullmatch(r"-?\d+", k) for k in over.value):
        items = list(base.value)
        n = len(items)
        for k, v in over.value.items():
            i = int(k)
            if not -n <= i < n:
                raise RegimenError([RegimenIssue(v.key_source or v.source, (),
                                                 f"no item {i} to override in the parent's list (it has {n}, 0..{n - 1})")])
            items[i] = _merge(items[i], v)
        return _Node(items, over.source, over.key_source or base.key_source)
    if isinstance(base.value, dict) and isinstance(over.value, dict):
        if key == "learner" and "kind" in over.value and _learner_kind(base) != _learner_kind(over):
            return over
        out = dict(base.value)
        for k, v in over.value.items():
            out[k] = _merge(out[k], v, k) if k in out else v
        return _Node(out, over.source, over.key_source or base.key_source)
    return over


def parse_set(item: str) -> tuple[str, Any]:
    """Split ``"stages.2.tolerance=0.2"`` into the key and the YAML-parsed value."""
    if "=" not in item:
        raise RegimenError([RegimenIssue(Source(override=item), (), "expected KEY=VALUE, e.g. stages.2.tolerance=0.2")])
    key, text = item.split("=", 1)
    key = key.strip()
    if not key or any(not p for p in key.split(".")):
        raise RegimenError([RegimenIssue(Source(override=key or item), (), "expected a dotted key such as stages.2.tolerance")])
    try:
        _check_extent(text, lambda mark: Source(override=key))
        value = yaml.load(text, Loader=_Loader) if text.strip() else ""
    except yaml.YAMLError as e:
        raise RegimenError([RegimenIssue(Source(override=key), (), f"value is not valid YAML ({str(e).splitlines()[0]})")]) from None
    return key, value


def _to_node(value, src: Source) -> _Node:
    if isinstance(value, dict):
        return _Node({str(k): _to_node(v, src) for k, v in value.items()}, src, src)
    if isinstance(value, list):
        return _Node([_to_node(v, src) for v in value], src)
    return _Node(value, src)


def _apply_set(tree: _Node, key: str, value) -> None:
    src = Source(override=key)
    parts = key.split(".")
    node = tree
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        here = parts[:depth]
        if isinstance(node.value, dict):
            if part not in node.value:
                if not last:
                    node.value[part] = _Node({}, src, src)
                else:
                    node.value[part] = _to_node(value, src)
                    return
            if last:
                node.value[part] = _to_node(value, src)
                return
            node = node.value[part]
        elif isinstance(node.value, list):
            if not re.fullmatch(r"-?\d+", part):
                raise RegimenError([RegimenIssue(src, (), f"{'.'.join(here) or 'the regimen'} is a list: "
                                                           f"expected an index, got {part!r}")])
            i = int(part)
            n = len(node.value)
            if not -n <= i < n:
                raise RegimenError([RegimenIssue(src, (), f"no item {i} in {'.'.join(here)} (it has {n} item{'s' if n != 1 else ''}, 0..{n - 1})")])
            if last:
                node.value[i] = _to_node(value, src)
                return
            node = node.value[i]
        else:
            raise RegimenError([RegimenIssue(src, (), f"{'.'.join(here)} is a single value "
                                                       f"({_short(node.plain())}), it has no field {part!r}")])
