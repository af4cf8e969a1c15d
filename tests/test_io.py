"""kickctl.io.jsonable: what the logs, run records and command output are written through."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from kickctl.io import jsonable


class _Recorded:
    def to_record(self):
        return {"a": np.float32(0.5), "b": (np.int64(3), float("inf"))}


def test_jsonable_gives_plain_json_types_with_nan_as_null():
    obj = {1: np.array([[1.5, np.nan], [-np.inf, 2.0]]), "flag": np.bool_(True), "n": np.int16(-7),
           "path": Path("runs") / "x", "t": (1, 2.5, "s"), "nested": [_Recorded(), None]}
    got = jsonable(obj)
    assert got == {"1": [[1.5, None], [None, 2.0]], "flag": True, "n": -7, "path": str(Path("runs") / "x"),
                   "t": [1, 2.5, "s"], "nested": [{"a": 0.5, "b": [3, None]}, None]}
    # plain types all the way down: the strict encoder takes it and reads it back unchanged
    assert json.loads(json.dumps(got, allow_nan=False)) == got
    assert type(got["flag"]) is bool and type(got["n"]) is int and type(got["1"][0][0]) is float


def test_jsonable_keeps_finite_floats_bit_for_bit():
    rng = np.random.default_rng(0)
    values = rng.standard_normal(50) * 10.0 ** rng.integers(-300, 300, 50)
    back = json.loads(json.dumps(jsonable(values)))
    assert all(math.isfinite(v) for v in back)
    assert np.array_equal(np.array(back), values)
