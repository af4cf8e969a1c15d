"""A resolved regimen as flat ``dotted.key -> text`` pairs: what differs between a sweep's cells
(the HTML report) and MLflow's params (``kickctl export mlflow``) are read from it."""

from __future__ import annotations

import json
from typing import Any

__all__ = ["flatten", "differing"]


def _text(v: Any) -> str:
    if isinstance(v, str):
        return v
    return json.dumps(v, separators=(",", ":"))


def flatten(data: Any, prefix: str = "") -> dict[str, str]:
    """Mappings and lists of mappings flattened to dotted keys (list items by index:
    ``stages.0.tolerance``); a list of plain values (``xf: [y, z]``) stays one value, as JSON."""
    out: dict[str, str] = {}
    if isinstance(data, dict):
        if not data and prefix:
            out[prefix] = "{}"
        for k, v in data.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(data, (list, tuple)) and any(isinstance(x, (dict, list, tuple)) for x in data) \
            and not all(isinstance(x, (list, tuple)) and not any(isinstance(y, (dict, list)) for y in x) for x in data):
        for i, v in enumerate(data):
            out.update(flatten(v, f"{prefix}.{i}" if prefix else str(i)))
    else:
        out[prefix or "."] = _text(data)
    return out


def differing(flats: list[dict[str, str]]) -> list[str]:
    """The keys whose value (or presence) is not the same in every one of ``flats``, in first-seen order."""
    keys = list(dict.fromkeys(k for f in flats for k in f))
    return [k for k in keys if len({f.get(k) for f in flats}) > 1]
