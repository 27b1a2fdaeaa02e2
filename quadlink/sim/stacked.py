"""`Stacked`: N instances of a params dataclass (Airframe, Gains) as one struct-of-arrays object with the same
attribute names, so the single-vehicle code (model, mixer, controllers, loop) reads `gains.alpha_z_1_s` and gets
the (N,) array -- or a plain float when every vehicle has the same value. Used by the batch engine
(quadlink/sim/batch.py), the Monte Carlo and the tuner.
"""
from __future__ import annotations

from dataclasses import fields
from typing import Sequence

import numpy as np


# ------------------------------------------------------------------------------------------------------
class Stacked:
    """N instances of a params dataclass as one object with the same attribute names.

    Numeric fields are (N,) float64 arrays, or a Python float when all N values are equal
    (`compact=True`). String fields are a str when all agree, else a tuple of N strings (the shared code
    then rejects it where it matters, e.g. one batch runs one switching function)."""

    def __init__(self, cls, n: int, values: dict):
        self.cls, self.n = cls, int(n)
        self.names = tuple(values)
        for k, v in values.items():
            setattr(self, k, v)

    # --- construction ---------------------------------------------------------------------------------
    @classmethod
    def of(cls_, items: Sequence, compact: bool = True) -> "Stacked":
        items = list(items)
        if not items:
            raise ValueError("Stacked.of needs at least one item")
        kind = type(items[0])
        if any(type(it) is not kind for it in items):
            raise ValueError(f"Stacked.of: all items must be {kind.__name__}")
        vals = {f.name: [getattr(it, f.name) for it in items] for f in fields(kind)}
        return cls_._build(kind, len(items), vals, compact)

    @classmethod
    def broadcast(cls_, item, n: int, compact: bool = True, **columns) -> "Stacked":
        """n copies of `item` with some fields replaced by per-vehicle values, e.g. mass_kg=array.

        Each replaced value is checked the way the dataclass checks it (via one validated instance per
        distinct extreme), so a bad column is reported by its field name."""
        names = {f.name for f in fields(item)}
        for k in columns:
            if k not in names:
                raise ValueError(f"{type(item).__name__} has no field {k!r}")
        vals = {}
        for f in fields(item):
            if f.name in columns:
                v = columns[f.name]
                vals[f.name] = list(v) if isinstance(v, (list, tuple)) and isinstance(getattr(item, f.name), str) \
                    else np.broadcast_to(np.asarray(v, dtype=float), (n,))
            else:
                vals[f.name] = [getattr(item, f.name)] * n
        st = cls_._build(type(item), n, vals, compact)
        st._validate_extremes(item)
        return st

    @classmethod
    def _build(cls_, kind, n, vals: dict, compact: bool) -> "Stacked":
        out = {}
        for name, v in vals.items():
            if isinstance(v, np.ndarray) or not isinstance(v[0], str):
                a = np.array(v, dtype=float).reshape(n)
                if compact and n > 0 and np.all(a == a[0]):
                    out[name] = float(a[0])
                else:
                    out[name] = a
            else:
                out[name] = v[0] if all(s == v[0] for s in v) else tuple(v)
        return cls_(kind, n, out)

    def _validate_extremes(self, template) -> None:
        """Validate the per-vehicle columns by building the rows holding each column's min and max."""
        for name in self.names:
            v = getattr(self, name)
            if isinstance(v, np.ndarray):
                if not np.all(np.isfinite(v)):
                    raise ValueError(f"{self.cls.__name__} field {name} must be finite for every vehicle")
                for i in (int(np.argmin(v)), int(np.argmax(v))):
                    self.row(i)

    # --- access ---------------------------------------------------------------------------------------
    def column(self, name: str) -> np.ndarray:
        """Field `name` as an (N,) array whether or not it is stored compactly."""
        v = getattr(self, name)
        if isinstance(v, np.ndarray):
            return v
        if isinstance(v, tuple):
            return np.array(v)
        return np.full(self.n, v) if not isinstance(v, str) else np.array([v] * self.n)

    def row(self, i: int):
        """Vehicle i as a validated instance of the dataclass (raises ParamError if invalid)."""
        kw = {}
        for name in self.names:
            v = getattr(self, name)
            if isinstance(v, np.ndarray):
                kw[name] = float(v[i])
            elif isinstance(v, tuple):
                kw[name] = v[i]
            else:
                kw[name] = v
        return self.cls(**kw)

    def take(self, idx) -> "Stacked":
        idx = np.asarray(idx)
        n = int(idx.size) if idx.dtype != bool else int(idx.sum())
        vals = {}
        for name in self.names:
            v = getattr(self, name)
            if isinstance(v, np.ndarray):
                vals[name] = v[idx]
            elif isinstance(v, tuple):
                vals[name] = [v[i] for i in np.arange(self.n)[idx]]
            else:
                vals[name] = [v] * n
        return Stacked._build(self.cls, n, vals, compact=True)

    def __len__(self) -> int:
        return self.n

    def __repr__(self) -> str:
        varying = [n for n in self.names if isinstance(getattr(self, n), (np.ndarray, tuple))]
        return f"Stacked({self.cls.__name__} x {self.n}, per-vehicle: {', '.join(varying) or 'none'})"


def _as_stacked(obj, n: int | None):
    if isinstance(obj, Stacked):
        return obj
    return Stacked.broadcast(obj, n or 1)


def _n_of(*objs) -> int:
    ns = {o.n for o in objs if isinstance(o, Stacked) and o.n != 1}
    if len(ns) > 1:
        raise ValueError(f"inconsistent batch sizes {sorted(ns)}")
    return ns.pop() if ns else 1


def replace_columns(st: Stacked, **columns) -> Stacked:
    """A copy of `st` with some fields replaced by per-vehicle values."""
    vals = {}
    for name in st.names:
        v = columns.get(name, getattr(st, name))
        if isinstance(v, str):
            vals[name] = [v] * st.n
        elif isinstance(v, tuple):
            vals[name] = list(v)
        else:
            vals[name] = np.broadcast_to(np.asarray(v, dtype=float), (st.n,))
    return Stacked._build(st.cls, st.n, vals, compact=True)


__all__ = ["Stacked", "replace_columns"]
