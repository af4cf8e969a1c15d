"""Regimen YAML with source marks and input limits, and the error types of the reader.

A regimen file is composed (not just loaded) with PyYAML so that every node
keeps its start mark; the composed tree is turned into a tree of :class:`_Node`
objects (value + where it came from, a :class:`Source`). Every problem found by
the reader is a :class:`RegimenIssue` at such a source, raised together as one
:class:`RegimenError`.

Hostile or broken input is refused with one message, before it can cost much:
a file larger than :data:`MAX_FILE_BYTES` (not read beyond that; see
:mod:`.compose`), a document nested deeper than :data:`MAX_DEPTH` or holding
more than :data:`MAX_NODES` nodes once its aliases are expanded (an alias bomb,
found on PyYAML's event stream before anything is composed), an alias inside
the node it names, and tags (the safe loader's refusals, and any tag on a
mapping or list).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import yaml

#: Largest regimen file read, in bytes (a regimen has a few kB).
MAX_FILE_BYTES = 1 << 20
#: Most nodes (mappings, lists, values) a document may hold, an alias counting as the node it names
#: (a regimen has a few hundred).
MAX_NODES = 100_000
#: Deepest nesting of mappings and lists (a regimen needs fewer than 10).
MAX_DEPTH = 100


@dataclass(frozen=True)
class Source:
    """Where a value came from: a file position, or a ``--set`` override."""

    file: str | None = None
    line: int | None = None  # 1-based
    col: int | None = None   # 1-based
    override: str | None = None  # the ``--set`` key
    flag: str = "--set"  # the option that gave it (``--grid`` for a sweep's grid values)

    def __str__(self) -> str:
        if self.override is not None:
            return f"{self.flag} {self.override}"
        if self.line is None:
            return f"{self.file}"
        return f"{self.file}:{self.line}:{self.col}"


@dataclass(frozen=True)
class RegimenIssue:
    """One problem in a regimen: where, which field, what was expected."""

    source: Source
    path: tuple
    message: str

    def __str__(self) -> str:
        p = format_path(self.path)
        if self.source.override is not None and (not p or _dotted(self.path) == self.source.override):
            return f"{self.source}: {self.message}"
        return f"{self.source} {p}: {self.message}" if p else f"{self.source}: {self.message}"


class RegimenError(ValueError):
    """A regimen could not be read or is invalid; ``issues`` lists every problem found."""

    def __init__(self, issues: Sequence[RegimenIssue] | str):
        if isinstance(issues, str):
            issues = [RegimenIssue(Source(), (), issues)]
        self.issues = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


def format_path(path: Iterable) -> str:
    """``('stages', 2, 'tolerance')`` -> ``stages[2].tolerance``."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


def _dotted(path: Iterable) -> str:
    return ".".join(str(p) for p in path)


class _Node:
    """A YAML value with the place it came from (and, for mapping values, where its key is)."""

    __slots__ = ("value", "source", "key_source")

    def __init__(self, value, source: Source, key_source: Source | None = None):
        self.value = value          # dict[str, _Node] | list[_Node] | scalar
        self.source = source
        self.key_source = key_source

    def plain(self):
        if isinstance(self.value, dict):
            return {k: v.plain() for k, v in self.value.items()}
        if isinstance(self.value, list):
            return [v.plain() for v in self.value]
        return self.value


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-3`` (no dot) as a float, as YAML 1.2 does."""


#: the same loader on libyaml's parser, where PyYAML was built with it (18 times faster on a regimen); a
#: document it refuses is read again by :class:`_Loader`, whose messages are the ones a user sees
_CLoader = type("_CLoader", (yaml.CSafeLoader,), {"__doc__": _Loader.__doc__}) \
    if getattr(yaml, "__with_libyaml__", False) else None

for _loader in (_Loader, _CLoader):
    if _loader is not None:
        _loader.add_implicit_resolver(
            "tag:yaml.org,2002:float",
            re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                           |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                           |\.[0-9_]+(?:[eE][-+][0-9]+)?
                           |[-+]?\.(?:inf|Inf|INF)
                           |\.(?:nan|NaN|NAN))$""", re.X),
            list("-+0123456789."))
del _loader


def _mark(file: str, mark) -> Source:
    return Source(file, mark.line + 1, mark.column + 1)


def _check_extent(text: str, where: Callable[[Any], Source], loader=_Loader) -> None:
    """Refuse YAML nested deeper than MAX_DEPTH or larger than MAX_NODES nodes, aliases expanded.

    Walks PyYAML's event stream (its parser, unlike its composer, does not
    recurse) and stops at the first event past a limit; ``where`` turns that
    event's mark into the :class:`Source` reported. Syntax errors propagate as
    PyYAML's own.
    """
    named: dict[str, tuple[int, int]] = {}  # anchor -> (nodes, levels) of the node it names
    open_: list[list] = []  # per open mapping or list: [anchor, nodes before it, deepest level inside]
    nodes = 0
    for event in yaml.parse(text, Loader=loader):
        depth = len(open_)
        if isinstance(event, yaml.AliasEvent):
            if any(event.anchor == anchor for anchor, _, _ in open_):
                raise RegimenError([RegimenIssue(where(event.start_mark), (),
                                                 f"alias *{event.anchor} is inside the node it names (a cycle)")])
            size, levels = named.get(event.anchor, (1, 0))  # (an undefined alias: the composer says so)
            nodes += size
            depth += levels
        elif isinstance(event, yaml.ScalarEvent):
            nodes += 1
            if event.anchor is not None:
                named[event.anchor] = (1, 0)
        elif isinstance(event, yaml.CollectionStartEvent):
            open_.append([event.anchor, nodes, depth + 1])
            nodes += 1
            depth += 1
        elif isinstance(event, yaml.CollectionEndEvent):
            anchor, before, depth = open_.pop()
            if anchor is not None:
                named[anchor] = (nodes - before, depth - len(open_))
        else:
            continue
        if open_:
            open_[-1][2] = max(open_[-1][2], depth)
        if depth > MAX_DEPTH:
            raise RegimenError([RegimenIssue(where(event.start_mark), (),
                                             f"mappings and lists nested deeper than {MAX_DEPTH} levels")])
        if nodes > MAX_NODES:
            raise RegimenError([RegimenIssue(where(event.start_mark), (),
                                             f"more than {MAX_NODES:,} nodes once aliases are expanded "
                                             f"(a regimen has a few hundred)")])


_PLAIN_TAGS = {yaml.MappingNode: "tag:yaml.org,2002:map", yaml.SequenceNode: "tag:yaml.org,2002:seq"}


def _convert(node: yaml.Node, file: str, loader: _Loader, path: tuple = ()) -> _Node:
    src = _mark(file, node.start_mark)
    if type(node) in _PLAIN_TAGS and node.tag != _PLAIN_TAGS[type(node)]:
        raise RegimenError([RegimenIssue(src, path, f"tag {node.tag!r} is not allowed "
                                                    f"(a regimen holds plain mappings, lists and values)")])
    if isinstance(node, yaml.MappingNode):
        out: dict[str, _Node] = {}
        for knode, vnode in node.value:
            if not isinstance(knode, yaml.ScalarNode):
                raise RegimenError([RegimenIssue(_mark(file, knode.start_mark), (), "mapping keys must be plain names")])
            key = loader.construct_object(knode)
            if not isinstance(key, str):
                key = str(key)
            if key in out:
                raise RegimenError([RegimenIssue(_mark(file, knode.start_mark), path + (key,),
                                                 f"duplicate key (first given at line {out[key].key_source.line})")])
            child = _convert(vnode, file, loader, path + (key,))
            child.key_source = _mark(file, knode.start_mark)
            out[key] = child
        return _Node(out, src)
    if isinstance(node, yaml.SequenceNode):
        return _Node([_convert(v, file, loader, path + (j,)) for j, v in enumerate(node.value)], src)
    return _Node(loader.construct_object(node), src)


def _parse_yaml(text: str, file: str) -> _Node:
    if _CLoader is not None:
        try:
            return _parsed(text, file, _CLoader)
        except (yaml.YAMLError, RegimenError):
            pass  # refused: read again by the Python parser, for its messages and marks
    return _parsed(text, file, _Loader)


def _parsed(text: str, file: str, kind) -> _Node:
    """``text`` checked for its extent and composed by the loader class ``kind``, as a tree of :class:`_Node`."""
    loader = kind(text)
    try:
        _check_extent(text, lambda mark: _mark(file, mark), kind)
        root = loader.get_single_node()
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        src = _mark(file, mark) if mark is not None else Source(file)
        raise RegimenError([RegimenIssue(src, (), f"not valid YAML: {e.problem or e.context}")]) from None
    except yaml.YAMLError as e:
        raise RegimenError([RegimenIssue(Source(file), (), f"not valid YAML: {e}")]) from None
    finally:
        loader.dispose()
    if root is None:
        raise RegimenError([RegimenIssue(Source(file, 1, 1), (), "the file is empty (expected a mapping with task and stages)")])
    try:
        tree = _convert(root, file, _Loader(""))
    except yaml.constructor.ConstructorError as e:
        raise RegimenError([RegimenIssue(_mark(file, e.problem_mark), (), f"not valid YAML: {e.problem}")]) from None
    if not isinstance(tree.value, dict):
        raise RegimenError([RegimenIssue(tree.source, (), f"a regimen must be a mapping (got {_short(tree.plain())})")])
    return tree


def _short(v, n: int = 60) -> str:
    s = repr(v) if isinstance(v, str) else yaml.safe_dump(v, default_flow_style=True, width=10_000).strip()
    if s.endswith("\n..."):
        s = s[:-4].strip()
    if s.endswith("..."):
        s = s[:-3].strip()
    return s if len(s) <= n else s[: n - 3] + "..."


def _find(tree: _Node, path: tuple) -> _Node:
    node = tree
    for p in path:
        try:
            node = node.value[p]
        except (KeyError, IndexError, TypeError):
            break
    return node
