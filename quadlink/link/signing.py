"""MAVLink 2 signing helpers: the --signing-key parser and the signing timestamp.

Facts (reference §5, docs/mavlink-reference.md; ML-DOC message_signing.md, PYM):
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


# ---------------------------------------------------------------------------------------------------------------
# Signing state shared by every link of one program (PX4 `global_mavlink_signing_streams`, ArduPilot
# `GCS_MAVLINK::signing_streams`: one replay table for all links), with the timestamp taken from the clock.
#
# Rules (mavlink.io guide/message_signing.md "Timestamp handling", C library `mavlink_signature_check`):
# - outgoing timestamp: 10 us ticks since 2015-01-01, strictly increasing, never behind the clock nor behind the
#   newest timestamp of a correctly signed incoming packet (`observe`);
# - it is stored regularly in persistent storage (the guide: at least once a minute; ArduPilot every 30 s and
#   on GPS time updates; PX4 with the key on the SD card) and at start the greater of clock and stored value
#   is used, so a clock that went back after a restart cannot make us re-use timestamps;
# - incoming: per (link_id, sysid, compid) stream strictly increasing; a stream we have not heard before is
#   accepted only if it is at most NEW_STREAM_WINDOW_TICKS (1 minute) behind our timestamp.

NEW_STREAM_WINDOW_TICKS = 60 * SIGNING_TICKS_PER_S        # 6,000,000: the C library's and pymavlink's window
SAVE_EVERY_S = 30.0                                       # ArduPilot GCS_Signing.cpp save_signing_timestamp


class SigningState:
    """Key, timestamp and replay table of one program, shared by all its links.

    `timestamp` (read) is the next outgoing timestamp candidate: max(clock, last used + 1); writing it (pymavlink
    does `timestamp += 1` after signing, our check does `timestamp = incoming`) never moves it back.
    `timestamp_file`: where the timestamp is persisted (decimal text, mode 0600; never the key), read at start,
    written every SAVE_EVERY_S (by `maybe_save`, called from the links' poll) and by `save()` at shutdown.
    """

    def __init__(self, key: bytes, timestamp_file: str | None = None, clock=time.time):
        if not isinstance(key, (bytes, bytearray)) or len(key) != KEY_LEN:
            raise LinkError(f"signing key must be {KEY_LEN} bytes")
        self.secret_key = bytes(key)
        self.stream_timestamps: dict = {}
        self._clock = clock
        self._last = 0
        self.timestamp_file = timestamp_file
        self.stored = self._load()
        self._last = max(self._last, self.stored)
        self._next_save = time.monotonic() + SAVE_EVERY_S
        self.save_errors = 0

    def _now_ticks(self) -> int:
        return int((self._clock() - SIGNING_EPOCH_UNIX_S) * SIGNING_TICKS_PER_S)

    @property
    def timestamp(self) -> int:
        return max(self._now_ticks(), self._last + 1)

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        if value > self._last:
            self._last = int(value)

    def observe(self, incoming: int) -> None:
        """A correctly signed packet carried `incoming`: never send anything older (the guide's rule)."""
        if incoming > self._last:
            self._last = int(incoming)

    def _load(self) -> int:
        if not self.timestamp_file:
            return 0
        try:
            with open(self.timestamp_file, "rb") as f:
                text = f.read(64).decode("ascii", "replace").strip()     # binary junk: named below, not a codec error
        except FileNotFoundError:
            return 0
        except OSError as e:
            raise LinkError(f"signing timestamp file '{self.timestamp_file}': cannot read ({e.strerror})") from None
        # the signature's timestamp is 48 bits (MAVLink 2 signing): a stored 2**48 or more was accepted and every
        # packet then went out with the truncated low 48 bits, a timestamp the peers refuse as stale
        if not (text.isascii() and text.isdigit()) or len(text) > 15 or int(text) >= 2 ** 48:
            raise LinkError(f"signing timestamp file '{self.timestamp_file}' must hold one decimal number below "
                            f"2**48 (10 us ticks since 2015-01-01), got {text[:20]!r}")
        return int(text)

    def save(self) -> bool:
        """Write the current timestamp to `timestamp_file` (atomically); False if that failed (counted)."""
        if not self.timestamp_file:
            return False
        import os
        ts = self.timestamp
        tmp = f"{self.timestamp_file}.tmp{os.getpid()}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "w") as f:
                f.write(f"{ts}\n")
            os.replace(tmp, self.timestamp_file)
        except OSError:
            self.save_errors += 1
            return False
        self.stored = ts
        return True

    def maybe_save(self, now_mono: float) -> None:
        if self.timestamp_file and now_mono >= self._next_save:
            self._next_save = now_mono + SAVE_EVERY_S
            self.save()


class LinkSigning:
    """pymavlink's per-link `MAVLinkSigning` interface over a shared SigningState: the link id, whether to sign,
    which unsigned messages to accept and the counters are per link; key, timestamp and the replay table are the
    program's."""

    def __init__(self, state: SigningState, link_id: int, sign_outgoing: bool, allow_unsigned_callback):
        self.state = state
        self.link_id = int(link_id)
        self.sign_outgoing = bool(sign_outgoing)
        self.allow_unsigned_callback = allow_unsigned_callback
        self.sig_count = self.badsig_count = self.goodsig_count = self.unsigned_count = self.reject_count = 0

    @property
    def secret_key(self):
        return self.state.secret_key

    @property
    def stream_timestamps(self) -> dict:
        return self.state.stream_timestamps

    @property
    def timestamp(self) -> int:
        return self.state.timestamp

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self.state.timestamp = value
