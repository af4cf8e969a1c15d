"""Reading regimen files: YAML with source marks, ``extends:``, ``--set`` overrides, errors.

A regimen file is composed (not just loaded) with PyYAML so that every node
keeps its start mark; the composed tree is turned into a tree of ``_Node``
objects (value + where it came from). ``extends:`` merges a parent's tree
under the child's (mappings recursively, lists replaced whole), ``--set``
grafts values onto the merged tree, and only then is the plain data handed to
pydantic (the models of :mod:`kickctl.regimen.schema`). Every pydantic error
location and every semantic check against the task is mapped back to the node
it concerns, hence to ``file:line:col``.

Hostile or broken input is refused with one message, before it can cost much:
a file larger than :data:`MAX_FILE_BYTES` (not read beyond that), a document
nested deeper than :data:`MAX_DEPTH` or holding more than :data:`MAX_NODES`
nodes once its aliases are expanded (an alias bomb, found on PyYAML's event
stream before anything is composed), an alias inside the node it names, and
tags (the safe loader's refusals, and any tag on a mapping or list).
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, field as dc_field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import yaml
from pydantic import ValidationError

from kickctl.regimen.schema import (
    DEFAULT_LEARNER_KIND, LEARNERS, BackendDemos, ConditionValue, CREPSSpec, EvaluationSpec, ExplicitDemo, GoalSpec, LearnerSpec,
    PerturbDemos, Regimen,
    StageSpec,
)

#: Largest regimen file read, in bytes (a regimen has a few kB).
MAX_FILE_BYTES = 1 << 20
#: Most nodes (mappings, lists, values) a document may hold, an alias counting as the node it names
#: (a regimen has a few hundred).
MAX_NODES = 100_000
#: Deepest nesting of mappings and lists (a regimen needs fewer than 10).
MAX_DEPTH = 100

__all__ = [
    "Source", "RegimenError", "RegimenIssue", "ResolvedRegimen", "format_path", "load_regimen",
    "resolve_regimen", "regimen_from_text", "check_against_backend", "parse_set", "dump_regimen",
]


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


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                   |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                   |\.[0-9_]+(?:[eE][-+][0-9]+)?
                   |[-+]?\.(?:inf|Inf|INF)
                   |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _mark(file: str, mark) -> Source:
    return Source(file, mark.line + 1, mark.column + 1)


def _check_extent(text: str, where: Callable[[Any], Source]) -> None:
    """Refuse YAML nested deeper than MAX_DEPTH or larger than MAX_NODES nodes, aliases expanded.

    Walks PyYAML's event stream (its parser, unlike its composer, does not
    recurse) and stops at the first event past a limit; ``where`` turns that
    event's mark into the :class:`Source` reported. Syntax errors propagate as
    PyYAML's own.
    """
    named: dict[str, tuple[int, int]] = {}  # anchor -> (nodes, levels) of the node it names
    open_: list[list] = []  # per open mapping or list: [anchor, nodes before it, deepest level inside]
    nodes = 0
    for event in yaml.parse(text, Loader=_Loader):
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
    loader = _Loader(text)
    try:
        _check_extent(text, lambda mark: _mark(file, mark))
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


def _read_tree(path: Path, display: str, seen: tuple[Path, ...], from_src: Source | None) -> _Node:
    """Read ``path`` and, recursively, its ``extends:`` parents; return the merged tree."""

    def unreadable(message: str) -> RegimenError:  # said where the file was named
        return RegimenError([RegimenIssue(from_src or Source(display), ("extends",) if from_src else (), message)])

    try:
        with path.open("rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise unreadable(f"regimen file {display} is larger than {MAX_FILE_BYTES / 2**20:g} MiB "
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


# -- --set overrides ---------------------------------------------------------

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


# -- mapping pydantic errors to nodes ----------------------------------------

_UNION_EXPECT = {
    "conditions": "expected a number (fixed), [low, high] (uniform), 'range' (the task's range) or "
                  "'demonstrated' (fixed at the mean outcome of the first stage's demonstrations)",
    "demonstrations": "expected a list of {x0, h}, {perturb: N, scale: S} or {source: backend}",
    "neighbors": "expected 'press' or a whole number >= 1",
    "learner": "expected a mapping: {kind: " + " | ".join(LEARNERS) + ", and that kind's options}",
    "scale": "expected a number > 0 or a mapping from h component to a std >= 0",
}


def _short(v, n: int = 60) -> str:
    s = repr(v) if isinstance(v, str) else yaml.safe_dump(v, default_flow_style=True, width=10_000).strip()
    if s.endswith("\n..."):
        s = s[:-4].strip()
    if s.endswith("..."):
        s = s[:-3].strip()
    return s if len(s) <= n else s[: n - 3] + "..."


_TYPE_TAGS = {"float", "int", "str", "bool", "none"}


def _is_tag(part) -> bool:
    """Whether a pydantic loc element names a union member rather than a field."""
    return isinstance(part, str) and (any(ch in part for ch in "[(") or part in _TYPE_TAGS
                                      or part[:1].isupper())


def _locate(tree: _Node, loc: Sequence) -> tuple[tuple, list, _Node, bool]:
    """Follow a pydantic ``loc`` through the data.

    Returns the data path reached, the union-member tags skipped on the way, the
    deepest node reached and whether the whole ``loc`` was consumed (a ``missing``
    field is not: its name is not in the data).
    """
    node, path, tags = tree, [], []
    for part in loc:
        if isinstance(node.value, dict) and isinstance(part, str) and part in node.value:
            node = node.value[part]
            path.append(part)
        elif isinstance(node.value, list) and isinstance(part, int) and -len(node.value) <= part < len(node.value):
            node = node.value[part]
            path.append(part)
        elif _is_tag(part):
            tags.append(part)
        else:
            return tuple(path), tags, node, False
    return tuple(path), tags, node, True


def _message(err: dict, consumed: bool, tail) -> str:
    t, ctx, inp = err["type"], err.get("ctx") or {}, err.get("input")
    got = f" (got {_short(inp)})"
    if t == "missing":
        return f"required field {tail!r} is missing"
    if t == "extra_forbidden":
        return "unknown field"
    if t in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[t]
        bound = next(iter(ctx.values()))
        return f"must be {op} {bound:g}{got}" if isinstance(bound, (int, float)) else f"must be {op} {bound}{got}"
    if t == "literal_error":
        return f"expected {ctx.get('expected')}{got}"
    if t in ("float_parsing", "float_type"):
        return f"expected a number{got}"
    if t in ("int_parsing", "int_type", "int_from_float"):
        return f"expected a whole number{got}"
    if t in ("bool_parsing", "bool_type"):
        return f"expected true or false{got}"
    if t in ("string_type",):
        return f"expected text{got}"
    if t in ("list_type", "tuple_type"):
        return f"expected a list{got}"
    if t in ("dict_type", "model_type", "model_attributes_type"):
        return f"expected a mapping{got}"
    if t in ("too_short", "too_long"):
        if "min_length" in ctx and ctx.get("field_type") == "String":
            return f"must not be empty{got}"
        if t == "too_short":
            return f"needs at least {ctx.get('min_length')} item(s){got}"
        return f"takes at most {ctx.get('max_length')} item(s){got}"
    if t == "value_error":
        return str(err.get("msg", "")).removeprefix("Value error, ")
    if t == "finite_number":
        return f"must be a finite number{got}"
    if t == "learner_kind":
        kinds = [repr(k) for k in LEARNERS]
        kind = inp.get("kind") if isinstance(inp, dict) else inp
        return f"expected {', '.join(kinds[:-1])} or {kinds[-1]} (got {_short(kind)})"
    return f"{err.get('msg')}{got}"


def _known_fields(data_path: tuple) -> list[str]:
    model: Any = Regimen
    for p in data_path:
        if isinstance(p, int):
            continue
        sub = {"learner": LearnerSpec, "evaluation": EvaluationSpec, "stages": StageSpec, "creps": CREPSSpec}.get(p)
        if p == "demonstrations":
            return sorted(set(ExplicitDemo.model_fields) | set(PerturbDemos.model_fields) | set(BackendDemos.model_fields))
        if sub is None:
            return []
        model = sub
    return list(model.model_fields)


def _issues_from_validation(tree: _Node, exc: ValidationError) -> list[RegimenIssue]:
    errors = exc.errors(include_url=False)
    located = []
    for err in errors:
        path, tags, node, consumed = _locate(tree, err["loc"])
        tail = err["loc"][-1] if err["loc"] else None
        located.append((path, tags, node, consumed, tail, err))

    # Union members: keep, for each value, the branch that got furthest (fewest errors, then deepest).
    by_value: dict[tuple, list] = {}
    for item in located:
        path, tags = item[0], item[1]
        if tags:
            # the data path where the union starts: everything located before the first tag
            by_value.setdefault(_union_root(item), []).append(item)
    keep = [it for it in located if not it[1]]
    for root, items in by_value.items():
        branches: dict[str, list] = {}
        for it in items:
            branches.setdefault(it[1][0], []).append(it)
        scored = sorted(branches.values(), key=lambda b: (len(b), -max(len(x[0]) for x in b)))
        best = scored[0]
        deepest = max(len(x[0]) for x in best)
        if deepest == len(root) and all(x[5]["type"] not in ("missing", "extra_forbidden", "value_error") for x in best):
            # every branch failed on the value itself: say what the union accepts
            name = next((p for p in reversed(root) if isinstance(p, str) and p in _UNION_EXPECT), None)
            if name is None and len(root) >= 2 and root[-2] == "conditions":
                name = "conditions"
            it = best[0]
            msg = _UNION_EXPECT.get(name or "", "; ".join(sorted({_message(x[5], x[3], x[4]) for x in items})))
            keep.append((it[0], [], it[2], True, it[4], {"type": "_union", "msg": msg, "input": it[5].get("input")}))
        else:
            keep.extend(best)

    # An error on a container that also has errors inside it is only the echo of those.
    paths = [it[0] for it in keep]
    issues = []
    seen = set()
    for path, tags, node, consumed, tail, err in keep:
        if err["type"] in ("too_short",) and any(len(p) > len(path) and p[: len(path)] == path for p in paths):
            continue
        if err["type"] == "_union":
            msg = f"{err['msg']} (got {_short(err['input'])})"
            src = node.source
            full = path
        elif err["type"] == "extra_forbidden":
            key = tail
            src = node.key_source or node.source
            kind = next((k for k, cls in LEARNERS.items() if cls.__name__ in tags), None)
            known = list(LEARNERS[kind].model_fields) if kind else _known_fields(path[:-1])
            close = difflib.get_close_matches(str(key), known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else (f"; expected one of: {', '.join(known)}" if known else "")
            msg = f"unknown field{hint}"
            if kind and any(key in cls.model_fields for cls in LEARNERS.values()):
                msg = f"does not apply to learner kind {kind!r} (its options: {', '.join(known)})"
            full = path
        elif err["type"] == "missing":
            src = node.source
            msg = _message(err, consumed, tail)
            full = path
        else:
            src = node.source
            msg = _message(err, consumed, tail)
            full = path
            if err["type"] == "learner_kind" and isinstance(node.value, dict) and "kind" in node.value:
                node = node.value["kind"]  # the kind named, not the mapping
                src, full = node.source, path + ("kind",)
            # a whole-mapping validator naming one entry ("speed: ...") points at that entry
            m = re.match(r"(\w+): (.*)", msg)
            if err["type"] == "value_error" and m and isinstance(node.value, dict) and m.group(1) in node.value:
                node = node.value[m.group(1)]
                src, full, msg = node.source, path + (m.group(1),), m.group(2)
        key = (str(src), full, msg)
        if key in seen:
            continue
        seen.add(key)
        issues.append(RegimenIssue(src, full, msg))
    return _sorted(issues)


def _sorted(issues: list[RegimenIssue]) -> list[RegimenIssue]:
    return sorted(issues, key=lambda i: (i.source.override is not None, i.source.file or "",
                                         i.source.line or 0, i.source.col or 0))


def _union_root(item) -> tuple:
    path, tags, node, consumed, tail, err = item
    loc = list(err["loc"])
    first_tag = loc.index(tags[0])
    # count data path elements before the first tag
    n = 0
    for part in loc[:first_tag]:
        if n < len(path) and part == path[n]:
            n += 1
    return tuple(path[:n])


# -- semantic checks against the task -----------------------------------------

def _find(tree: _Node, path: tuple) -> _Node:
    node = tree
    for p in path:
        try:
            node = node.value[p]
        except (KeyError, IndexError, TypeError):
            break
    return node


def _task_issues(reg: Regimen, add) -> bool:
    """Check the regimen's ``ranges`` and ``goal`` against its task; True if they fit it."""
    from kickctl.tasks import get_task

    task = get_task(reg.task)
    ok = True
    for n, (lo, hi) in reg.ranges.items():
        path = ("ranges", n)
        if n not in task.x0_names:
            close = difflib.get_close_matches(n, task.x0_names, n=1)
            hint = (f"; did you mean {close[0]!r}?" if close else
                    "; y and z follow the goal's width and height (goal: {width, height})" if n in ("y", "z") else "")
            add(path, f"task {task.name!r} has no x0 component {n!r} to narrow "
                      f"(its x0 components: {', '.join(task.x0_names) or 'none'}){hint}", key=True)
            ok = False
            continue
        try:
            task.with_ranges({n: (lo, hi)})
        except ValueError as e:
            add(path, str(e).partition(": ")[2])
            ok = False
    if reg.goal is not None and reg.goal.distance is not None and "distance" in task.x0_names:
        c = task.component("distance")
        add(("goal", "distance"), f"task {task.name!r} draws its goal distance per goal (x0 component 'distance', "
                                  f"{c.low:g}-{c.high:g} m); narrow it with ranges: {{distance: [low, high]}}")
        ok = False
    return ok


def _semantic_issues(reg: Regimen, tree: _Node) -> list[RegimenIssue]:
    from kickctl.tasks import get_task, task_of

    issues: list[RegimenIssue] = []

    def add(path: tuple, msg: str, key: bool = False):
        node = _find(tree, path)
        src = (node.key_source if key and node.key_source else node.source)
        issues.append(RegimenIssue(src, path, msg))

    # the checks below are against the task as the regimen changes it (or as it is, if those changes are wrong)
    task = task_of(reg) if _task_issues(reg, add) else get_task(reg.task)

    x0_names, xf_names = task.x0_names, task.xf_names
    all_names = x0_names + xf_names

    def names(kind: str) -> str:
        got = x0_names if kind == "x0" else xf_names
        return ", ".join(got) if got else "none"

    settings: dict[str, ConditionValue] = {}
    stage_names: dict[str, int] = {}
    for si, st in enumerate(reg.stages):
        base = ("stages", si)
        if st.name in stage_names:
            add(base + ("name",), f"stage name {st.name!r} is already used by stages[{stage_names[st.name]}]")
        stage_names.setdefault(st.name, si)
        for kind, given, allowed in (("x0", st.x0, x0_names), ("xf", st.xf, xf_names)):
            for j, n in enumerate(given):
                if n not in allowed:
                    close = difflib.get_close_matches(n, allowed, n=1)
                    hint = f"; did you mean {close[0]!r}?" if close else ""
                    add(base + (kind, j), f"task {task.name!r} has no {kind} component {n!r} "
                                          f"(its {kind} components: {names(kind)}){hint}")
                elif n in given[:j]:
                    add(base + (kind, j), f"component {n!r} is listed twice")
        for n, v in st.conditions.items():
            p = base + ("conditions", n)
            if n not in all_names:
                close = difflib.get_close_matches(n, all_names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                add(p, f"task {task.name!r} has no condition component {n!r} "
                       f"(it has {', '.join(all_names)}){hint}", key=True)
                continue
            c = task.component(n)
            if isinstance(v, tuple):
                lo, hi = v
                if not (math.isfinite(lo) and math.isfinite(hi)):
                    add(p, f"interval bounds must be finite (got [{lo}, {hi}])")
                elif not (c.contains(lo) and c.contains(hi)):
                    add(p, f"interval must lie inside {n}'s range [{c.low:g}, {c.high:g}] {c.unit} (got [{lo:g}, {hi:g}])")
            elif v == "demonstrated":
                if n not in xf_names:
                    add(p, f"'demonstrated' fixes an xf component at the demonstrations' mean outcome; "
                           f"{n!r} is an x0 component (give a number, [low, high] or range)")
            elif isinstance(v, float):
                if not math.isfinite(v) or not c.contains(v):
                    add(p, f"must lie inside {n}'s range [{c.low:g}, {c.high:g}] {c.unit} (got {v:g})")
            settings[n] = v
        if si == 0:
            missing = [n for n in x0_names if n not in st.conditions]
            if missing:
                add(base + ("conditions",) if "conditions" in _find(tree, base).value else base,
                    f"the first stage must set every x0 component; missing: {', '.join(missing)} "
                    f"(give a number, [low, high] or range)")
        for j, n in enumerate(st.xf):
            if n in xf_names and n not in settings:
                add(base + ("xf", j), f"stage sees xf component {n!r} but neither it nor an earlier stage "
                                      f"sets it in conditions (give a number, [low, high] or range)")
        # A tolerance as large as the whole seen space makes every kick a success.
        seen_xf = [task.component(n) for n in st.xf if n in xf_names]
        if seen_xf:
            diag = math.sqrt(sum(c.span ** 2 for c in seen_xf))
            units = sorted({c.unit for c in seen_xf})
            if len(units) > 1:
                add(base + ("xf",), f"a stage's xf components must share one unit for its tolerance "
                                    f"(got {', '.join(f'{c.name} [{c.unit}]' for c in seen_xf)})")
            elif st.tolerance >= diag:
                add(base + ("tolerance",), f"must be smaller than the extent of the stage's xf space "
                                           f"({diag:.3g} {units[0]}), else every kick succeeds (got {st.tolerance:g})")
        if st.learner is not None:
            try:
                reg.learner_for(st).check()
            except ValueError as e:  # each is valid alone, not merged with the regimen's learner
                add(base + ("learner",), f"{e} (with the regimen's learner settings)")
        if st.strategy == "creps":
            from kickctl.learning.lwr import n_terms  # (loads the numerics: only for a creps stage)

            creps = st.creps or CREPSSpec()
            d = len(st.x0) + len(st.xf)
            need = n_terms(d, 2 if creps.value_features == "quadratic" else 1)
            if creps.batch <= need:
                add(base + (("creps", "batch") if st.creps is not None and "batch" in st.creps.model_fields_set
                            else ("strategy",)),
                    f"a batch of {creps.batch} rollouts is too small for a {creps.value_features} value baseline "
                    f"over the stage's {d}-D input: it needs more than {need} rollouts")
        demos = reg.demonstrations_for(si)
        dpath = base + ("demonstrations",) if st.demonstrations is not None else ("demonstrations",)
        if si > 0 and isinstance(demos, BackendDemos):
            add(dpath + ("source",), "the backend's demonstrations are absolute kicks; a later stage learns "
                                     "corrections, so give it {perturb: N, scale: S} or an explicit list")
        if isinstance(demos, list):
            for j, d in enumerate(demos):
                if len(d.x0) != len(x0_names):
                    add(dpath + (j, "x0") if "x0" in _find(tree, dpath + (j,)).value else dpath + (j,),
                        f"x0 must have {len(x0_names)} component(s) ({names('x0')}) for task {task.name!r} "
                        f"(got {len(d.x0)})")
                else:
                    for k, (n, val) in enumerate(zip(x0_names, d.x0)):
                        c = task.component(n)
                        if not c.contains(val):
                            add(dpath + (j, "x0", k), f"{n} must lie inside [{c.low:g}, {c.high:g}] {c.unit} (got {val:g})")
    ev = reg.evaluation
    if ev.mode == "points":
        if not ev.points:
            add(("evaluation", "mode"), "mode 'points' needs a non-empty evaluation.points list of [y, z]")
        for j, (y, z) in enumerate(ev.points):
            if not task.goal.contains(y, z):
                add(("evaluation", "points", j), f"point must lie inside the goal mouth |y| <= {task.goal.width / 2:g}, "
                                                 f"0 <= z <= {task.goal.height:g} m (got [{y:g}, {z:g}])")
    if ev.margin * 2 >= min(task.goal.width, task.goal.height):
        add(("evaluation", "margin"), f"margin leaves no goal mouth (goal is {task.goal.width:g} m x {task.goal.height:g} m; got {ev.margin:g})")
    return issues


# -- public entry points ---------------------------------------------------------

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


def _reach_issues(resolved: ResolvedRegimen, backend) -> list[RegimenIssue]:
    """The regimen's goal against what the backend can reach, each at the line that asks for it."""
    from kickctl.tasks import task_of

    reg = resolved.regimen
    task = task_of(reg)
    where = f"the {backend.name} backend's {task.scene} scene supports"
    issues = []
    for name, msg in backend.reach.problems(task).items():
        if name == "distance" and task.draws_goal:
            path = ("ranges", "distance") if "distance" in reg.ranges else ("task",)
        else:
            path = ("goal", name)
        issues.append(RegimenIssue(resolved.source_of(path), path, f"{where} {msg}"))
    return issues


def check_against_backend(resolved: ResolvedRegimen, backend) -> None:
    """Checks that need the backend: the goal against what the backend can reach
    (:attr:`Backend.reach <kickctl.backends.base.Backend.reach>`), the h components a
    stage names, lengths of explicit demonstrations' ``h``, names in a per-component
    perturbation ``scale``. Raises :class:`RegimenError`."""
    reg = resolved.regimen
    hs = backend.h_space
    issues = _reach_issues(resolved, backend)
    for si, st in enumerate(reg.stages):
        for j, n in enumerate(getattr(st, "h", ()) or ()):
            path = ("stages", si, "h", j)
            if n not in hs.names:
                close = difflib.get_close_matches(n, hs.names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                issues.append(RegimenIssue(resolved.source_of(path), path,
                                           f"the {backend.name} backend has no h component {n!r} "
                                           f"(it has {', '.join(hs.names)}){hint}"))
            elif n in st.h[:j]:
                issues.append(RegimenIssue(resolved.source_of(path), path, f"h component {n!r} is listed twice"))
        demos = reg.demonstrations_for(si)
        dpath = ("stages", si, "demonstrations") if st.demonstrations is not None else ("demonstrations",)
        if isinstance(demos, list):
            for j, d in enumerate(demos):
                if len(d.h) != hs.dim:
                    issues.append(RegimenIssue(resolved.source_of(dpath + (j, "h")), dpath + (j, "h"),
                                               f"h must have {hs.dim} component(s) ({', '.join(hs.names)}) for the "
                                               f"{backend.name} backend (got {len(d.h)})"))
        elif isinstance(demos, PerturbDemos) and isinstance(demos.scale, dict):
            for n in demos.scale:
                if n not in hs.names:
                    issues.append(RegimenIssue(resolved.source_of(dpath + ("scale", n)), dpath + ("scale", n),
                                               f"the {backend.name} backend has no h component {n!r} "
                                               f"(it has {', '.join(hs.names)})"))
    if issues:
        raise RegimenError(issues)


def dump_regimen(resolved: ResolvedRegimen, header: str = "") -> str:
    """The resolved regimen as YAML (after extends and overrides, every default filled in)."""
    body = yaml.safe_dump(resolved.data(), sort_keys=False, default_flow_style=None, width=100)
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    return ("\n".join(lines) + "\n" if lines else "") + body
