"""Plain JSON data from fsms's results: the one sanitiser.

NumPy scalars and arrays become numbers and lists, paths and unknown objects their text,
objects with ``to_dict()`` their dict; a non-finite float becomes ``null`` (JSON has no NaN)
or, with ``nonfinite="text"``, the text ``"nan"``/``"inf"`` so that it reads back as a
float (metadata round trips).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["dumps", "jsonable"]


def jsonable(obj: Any, *, nonfinite: str = "null") -> Any:
    """``obj`` as plain JSON data (dicts with text keys, lists, numbers, text, None)."""
    if nonfinite not in ("null", "text"):
        raise ValueError(f"nonfinite must be 'null' or 'text', not {nonfinite!r}")

    def clean(o: Any) -> Any:
        if isinstance(o, dict):
            return {str(k): clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, np.ndarray):
            return clean(o.tolist())
        if isinstance(o, bool) or o is None or isinstance(o, str):
            return o
        if isinstance(o, (np.bool_,)):
            return bool(o)
        if isinstance(o, (np.integer, int)):
            return int(o)
        if isinstance(o, (np.floating, float)):
            v = float(o)
            if math.isfinite(v):
                return v
            return str(v) if nonfinite == "text" else None
        if isinstance(o, Path):
            return str(o)
        if hasattr(o, "to_dict"):
            return clean(o.to_dict())
        if hasattr(o, "items"):
            return clean(dict(o.items()))
        return str(o)

    return clean(obj)


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`jsonable` (non-finite numbers as null); strict JSON."""
    return json.dumps(jsonable(obj), allow_nan=False, **kwargs)
