"""Pydantic's validation errors as regimen issues at ``file:line:col``.

Every error location pydantic reports is followed through the composed tree to
the node it concerns; of a union's members only the branch that got furthest
is reported (or what the union accepts, when every branch failed on the value
itself); unknown fields get a close match or the list of known ones.
"""

from __future__ import annotations

import difflib
import re
from typing import Any, Sequence

from pydantic import ValidationError

from kickctl.regimen.load.source import RegimenIssue, _Node, _short
from kickctl.regimen.schema import (LEARNERS, BackendDemos, CREPSSpec, EvaluationSpec, ExplicitDemo, GPREPSSpec,
                                    LearnerSpec, PerturbDemos, Regimen, StageSpec)

_UNION_EXPECT = {
    "conditions": "expected a number (fixed), [low, high] (uniform), 'range' (the task's range) or "
                  "'demonstrated' (fixed at the mean outcome of the first stage's demonstrations)",
    "demonstrations": "expected a list of {x0, h}, {perturb: N, scale: S} or {source: backend}",
    "neighbors": "expected 'press' or a whole number >= 1",
    "learner": "expected a mapping: {kind: " + " | ".join(LEARNERS) + ", and that kind's options}",
    "scale": "expected a number > 0 or a mapping from h component to a std >= 0",
}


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


#: pydantic's type errors -> what a regimen field expected instead
_EXPECTED = {
    "float_parsing": "a number", "float_type": "a number",
    "int_parsing": "a whole number", "int_type": "a whole number", "int_from_float": "a whole number",
    "bool_parsing": "true or false", "bool_type": "true or false",
    "string_type": "text",
    "list_type": "a list", "tuple_type": "a list",
    "dict_type": "a mapping", "model_type": "a mapping", "model_attributes_type": "a mapping",
}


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
    if t in _EXPECTED:
        return f"expected {_EXPECTED[t]}{got}"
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
        sub = {"learner": LearnerSpec, "evaluation": EvaluationSpec, "stages": StageSpec, "creps": CREPSSpec,
               "gpreps": GPREPSSpec}.get(p)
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
            # a learner's options with its kind first (the GP learners' shared options are declared in a base)
            known = sorted(LEARNERS[kind].model_fields, key=lambda n: n != "kind") if kind else _known_fields(path[:-1])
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
