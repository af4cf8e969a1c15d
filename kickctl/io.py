"""Plain I/O helpers every layer may use: values made JSON-ready.

This module imports nothing of kickctl (numpy only), so it sits in the lowest
layer: the backends' outcomes, the trial records and the run directories all
write JSON through :func:`jsonable` without depending on each other.
"""

from __future__ import annotations

import math
from pathlib import PurePath

import numpy as np

__all__ = ["jsonable"]


def jsonable(obj):
    """Plain JSON types from numpy scalars/arrays, tuples, paths and NaN (-> None).

    Parameters
    ----------
    obj : object
        A dict, list, tuple, numpy array or scalar, path, float, or an object with a
        ``to_record()`` method (converted through it); anything else is returned as it is.

    Returns
    -------
    object
        ``obj`` with dict keys as strings, sequences as lists, numpy values as Python
        ones, non-finite floats as None and paths as strings, recursively.
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, PurePath):
        return str(obj)
    if hasattr(obj, "to_record"):
        return jsonable(obj.to_record())
    return obj
