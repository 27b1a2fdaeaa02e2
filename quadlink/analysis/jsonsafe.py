"""JSON-safe reports: NaN and inf become null (strict JSON has neither), numpy scalars Python numbers, tuples lists.
One helper for every metrics.json / summary.json the programs write (simulate, montecarlo, fly)."""
from __future__ import annotations

import math

import numpy as np


def finite_or_null(obj):
    """obj with every non-finite float replaced by None, through dicts, lists and tuples (tuples become lists)."""
    if isinstance(obj, (np.floating, np.integer)):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_null(v) for v in obj]
    return obj
