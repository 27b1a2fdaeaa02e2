"""Parameter files: a frozen dataclass of `core.params` from and to {section: {field: value}} TOML tables, and the
one-line validation every field goes through (its `_spec` metadata: section, check, kind, physical range).

The TOML key of a field is the field name itself, so a bad file is reported by the exact key the user wrote.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import fields
from importlib import resources
from pathlib import Path


class ParamError(ValueError):
    """A parameter file or value is invalid; the message is one line and names the field."""


# The ranges are documented at core/params.py's fields and docs/reliability.md §9.
RANGE_NOTE = "any multirotor from a 30 g Crazyflie to a 25 kg octocopter"
MAX_NAME_CHARS = 64
MAX_FILE_BYTES = 1024 * 1024


def _validate(obj, what: str) -> None:
    for f in fields(obj):
        v = getattr(obj, f.name)
        kind = f.metadata.get("kind", float)
        if kind is str:
            if not isinstance(v, str):
                raise ParamError(f"{what} field {f.name} must be a string, got {v!r}")
            if not v.isprintable() or len(v) > MAX_NAME_CHARS:
                # a name is printed in every report and log line: no terminal escapes (\u001b[2J), no 10 MB name
                raise ParamError(f"{what} field {f.name} must be at most {MAX_NAME_CHARS} printable characters, "
                                 f"got {v[:40]!r}{'...' if len(v) > 40 else ''}")
            choices = f.metadata.get("choices")
            if choices and v not in choices:
                raise ParamError(f"{what} field {f.name} must be one of {', '.join(choices)}, got {v!r}")
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParamError(f"{what} field {f.name} must be a finite number, got {v!r}")
        msg = f.metadata["check"](f.name, v)
        if msg:
            raise ParamError(f"{what} field {msg}")
        lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
        if (lo is not None and 0 < v < lo) or (hi is not None and v > hi):
            rng = f"in [{lo:g}, {hi:g}]" if lo is not None else f"<= {hi:g}"
            raise ParamError(f"{what} field {f.name} must be {rng} ({RANGE_NOTE}), got {v!r}")


def _from_toml(cls, path: str | Path | None, default_name: str, package_dir: str, what: str):
    if path is None:
        text = resources.files("quadlink").joinpath(package_dir, default_name).read_text()
        label = f"{package_dir}/{default_name}"
    else:
        label = str(path)
        try:
            size = Path(path).stat().st_size
            if size > MAX_FILE_BYTES:        # the bundled files are ~3 KB; a 1 GB "TOML" was read whole
                raise ParamError(f"{what} file '{label}': {size:,} bytes, at most {MAX_FILE_BYTES:,}")
            text = Path(path).read_text(encoding="utf-8")
        except OSError as e:
            raise ParamError(f"{what} file '{label}': cannot read ({e.strerror})") from None
        except UnicodeDecodeError as e:      # a binary file: name it, not just the codec's complaint
            raise ParamError(f"{what} file '{label}': not a UTF-8 text file (byte {e.start}: {e.reason})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParamError(f"{what} file '{label}': not valid TOML ({e})") from None
    return from_mapping(cls, doc, f"{what} file '{label}'")


def from_mapping(cls, doc: dict, label: str):
    """Build cls from {section: {field: value}}; unknown or missing keys are named in the error."""
    known = {f.name: f for f in fields(cls)}
    kwargs = {}
    for section, table in doc.items():
        if not isinstance(table, dict):
            raise ParamError(f"{label}: top-level key '{section}' must be a [section] table")
        for key, value in table.items():
            f = known.get(key)
            if f is None or f.metadata.get("section") != section:
                raise ParamError(f"{label}: unknown field [{section}] {key}")
            if isinstance(value, int) and not isinstance(value, bool) and f.metadata.get("kind", float) is float:
                try:
                    value = float(value)
                except OverflowError:        # a 400-digit integer: was an OverflowError traceback
                    raise ParamError(f"{label}: [{section}] {key} must be a finite number, got an integer of "
                                     f"{len(str(value))} digits") from None
            kwargs[key] = value
    missing = [n for n, f in known.items() if n not in kwargs and f.default is dataclasses.MISSING]
    if missing:
        raise ParamError(f"{label}: missing field [{known[missing[0]].metadata['section']}] {missing[0]}")
    try:
        return cls(**kwargs)
    except ParamError as e:
        raise ParamError(f"{label}: {e}") from None


def to_mapping(obj) -> dict:
    """Inverse of from_mapping: {section: {field: value}}."""
    out: dict = {}
    for f in fields(obj):
        out.setdefault(f.metadata["section"], {})[f.name] = getattr(obj, f.name)
    return out
