"""The one JSON sanitiser (fsms._jsonable) against hand-written expectations."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fsms._jsonable import dumps, jsonable


class _HasDict:
    def to_dict(self):
        return {"a": np.float32(1.5), "b": (np.int64(2), None)}


def test_numpy_paths_and_results_become_plain_json():
    data = {1: np.arange(3), "p": Path("/tmp/x.h5"), "r": _HasDict(), "flag": np.bool_(True),
            "x": np.float64(0.25), "t": True, "s": "text", "o": object}
    out = jsonable(data)
    assert out["1"] == [0, 1, 2] and all(type(v) is int for v in out["1"])
    assert out["p"] == "/tmp/x.h5" and out["r"] == {"a": 1.5, "b": [2, None]}
    assert out["flag"] is True and out["t"] is True and out["x"] == 0.25
    assert out["o"] == str(object)
    assert json.loads(json.dumps(out, allow_nan=False)) == out


def test_non_finite_numbers_are_null_or_text():
    data = [math.nan, np.inf, -np.inf, np.float32("nan"), 1.0]
    assert jsonable(data) == [None, None, None, None, 1.0]
    assert jsonable(data, nonfinite="text") == ["nan", "inf", "-inf", "nan", 1.0]
    assert [float(v) for v in jsonable(data, nonfinite="text")][1] == math.inf
    assert json.loads(dumps({"v": np.array([np.nan, 2.0])})) == {"v": [None, 2.0]}
    with pytest.raises(ValueError, match="nonfinite"):
        jsonable(1.0, nonfinite="zero")
