"""MAVLink 2 signing helpers: the --signing-key parser and the signing timestamp.

Facts (reference §5, ../shared/reference/mavlink-protocol.md; ML-DOC message_signing.md, PYM):
- the secret key is 32 *bytes* (pymavlink hashes it directly; a str raises TypeError);
- the timestamp is in 10 microsecond units since 2015-01-01 00:00:00 UTC (Unix 1420070400);
- the signature is the first 48 bits of SHA-256(key + header + payload + CRC + link_id + timestamp).

The key is never echoed: every error message below names the source (argument or file) but not the key.
"""
from __future__ import annotations

import time

from quadlink.link.endpoint import LinkError

SIGNING_EPOCH_UNIX_S = 1420070400      # 2015-01-01T00:00:00Z
SIGNING_TICKS_PER_S = 100_000          # 10 us units
KEY_LEN = 32


def signing_timestamp_now(now_unix_s: float | None = None) -> int:
    """Current MAVLink signing timestamp (10 us ticks since 2015-01-01)."""
    t = time.time() if now_unix_s is None else now_unix_s
    return int((t - SIGNING_EPOCH_UNIX_S) * SIGNING_TICKS_PER_S)


def _hex_key(text: str, where: str) -> bytes:
    s = text.strip()
    if len(s) != 2 * KEY_LEN:
        raise LinkError(f"signing key {where} must be {2 * KEY_LEN} hex characters (got {len(s)} characters)")
    try:
        return bytes.fromhex(s)
    except ValueError:
        raise LinkError(f"signing key {where} must be {2 * KEY_LEN} hex characters (it contains a non-hex character)") from None


def parse_signing_key(value: str) -> bytes:
    """`--signing-key` value -> 32-byte key.

    Accepts 64 hex characters, or `@FILE` where FILE holds 64 hex characters (surrounding whitespace ignored)
    or exactly 32 raw bytes. Raises LinkError with a one-line message that never contains the key.
    """
    if not isinstance(value, str) or not value:
        raise LinkError("signing key is empty: give 64 hex characters or @FILE")
    if value.startswith("@"):
        path = value[1:]
        try:
            with open(path, "rb") as f:
                data = f.read(4096)
        except OSError as e:
            raise LinkError(f"signing key file '{path}': cannot read ({e.strerror})") from None
        if len(data) == KEY_LEN:
            try:
                text = data.decode("ascii")
            except UnicodeDecodeError:
                return bytes(data)
            if len(text.strip()) != 2 * KEY_LEN:
                return bytes(data)
        try:
            text = data.decode("ascii")
        except UnicodeDecodeError:
            raise LinkError(f"signing key file '{path}' must hold 64 hex characters or 32 raw bytes "
                            f"(got {len(data)} bytes)") from None
        return _hex_key(text, f"file '{path}'")
    return _hex_key(value, "argument")
