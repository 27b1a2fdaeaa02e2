"""quadlink.analysis.jsonsafe: the one NaN/inf -> null conversion every report uses (simulate, montecarlo, fly)."""
import json
import math

import numpy as np
import pytest

from quadlink.analysis.jsonsafe import finite_or_null


@pytest.mark.unit
def test_non_finite_become_null_everywhere_and_the_rest_is_unchanged():
    doc = {"a": math.nan, "b": [1.5, math.inf, (np.float64(-math.inf), np.int64(3))], "c": {"d": np.float32(2.5)},
           "e": "nan", "f": None, "g": True, "h": 7}
    out = finite_or_null(doc)
    assert out == {"a": None, "b": [1.5, None, [None, 3]], "c": {"d": 2.5}, "e": "nan", "f": None, "g": True, "h": 7}
    assert type(out["b"][2][1]) is int and type(out["c"]["d"]) is float
    json.dumps(out, allow_nan=False)               # strict JSON
