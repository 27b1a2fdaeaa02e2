"""Hostile datagrams for MAVLink endpoints, seeded, plus a rate-bounded UDP sender.

    python -m testkit.fuzz --target udp 127.0.0.1:14540 --count 100000 --seed 1 [--rate 5000]
        [--target-system 1 --target-component 1] [--role vehicle|controller|both]
        [--signed-target] [--takeover] [--spoof-controller] [--signing-key HEX|@FILE] [--categories a,b,...]

Every MAVLink frame is built with pymavlink's encoders and packer (the link layer's dialect module,
`quadlink.link.mavlink`, MAVLink 2; MAVLink 1 frames with pymavlink's v1.0 dialect) and only then mutated;
CRCs of deliberately CRC-valid mutated frames are recomputed with pymavlink's x25crc.

Categories (each datagram is one of them; `Datagram.kind` says which; `Datagram.expect` says how a correct
receiver must treat it: "parse" = rejected by the parser (framing/CRC/length), "invalid" = a well-formed frame
whose content must be refused by validation, "foreign" = well-formed, addressed to another system/component
or sent by one, must not be acted on, "signature" = must be refused by a receiver that enforces signing,
"takeover" = a valid setpoint from a sender that is not the configured controller):

  random_bytes        0..300 random bytes (sometimes empty)
  random_magic        0xFD/0xFE followed by random header and body (CRC almost surely wrong)
  truncated           a frame from the safe pool cut at a random point
  bitflip             a frame from the safe pool with 1..3 bits flipped (X.25 detects all of these)
  bad_crc             a frame from the safe pool with a wrong CRC
  oversize_payload    a safe-pool message re-framed with len=255 (random tail), CRC recomputed: a *valid* frame
                      whose payload is longer than the message; pymavlink truncates it to the safe content
  oversize_datagram   1,000..65,000 bytes: random bytes with safe-pool frames embedded
  multi_frame         2..20 safe-pool frames in one datagram
  mavlink1            a safe-pool message packed as MAVLink 1
  bad_setpoint        SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED to the target with NaN/Inf, non-unit
                      quaternion, thrust outside [0, 1], 1e30 positions, undefined frames, impossible type_masks
  bad_command         COMMAND_LONG/INT to the target with NaN/Inf/out-of-range values in the parameters the
                      command needs (ARM_DISARM p1 not 0/1, DO_SET_MODE NaN, SET_MESSAGE_INTERVAL NaN, ...) and
                      command ids that do not exist (all parameters NaN)
  bad_param           PARAM_SET to the target: real names with NaN/+-Inf/+-1e30, unknown and non-ASCII names,
                      undefined param_type; PARAM_REQUEST_READ with odd names/indices
  bad_telemetry       from the target system's autopilot: LOCAL_POSITION_NED, ATTITUDE, ATTITUDE_QUATERNION,
                      ODOMETRY, HIGHRES_IMU, PARAM_VALUE with NaN/Inf/1e30/non-unit values; EXTENDED_SYS_STATE and
                      SYS_STATUS with undefined enum values
  other_target        valid *harmful* commands/setpoints/params (force disarm, land, RTL, mode change, valid
                      attitude and position setpoints, PARAM_SET, SETUP_SIGNING) addressed to another system id,
                      or to the target system but another component (not 0 / not the target's)
  other_source        valid but wrong telemetry (HEARTBEAT disarmed/other mode, positions 100 m off, upside-down
                      attitude, COMMAND_ACK denied) from another system id, or from the target system's
                      non-autopilot components

The safe pool is bad_setpoint + bad_command + bad_param + bad_telemetry + other_target + other_source: none of it
would be obeyed by a correct receiver that does not enforce signing. Only when asked:

  --spoof-controller              half of bad_setpoint/bad_command/bad_param carry the controller's source ids
                                  (invalid content still: a receiver must validate, not just filter by sender)
  takeover (--takeover)           valid setpoints to the target from senders that are not the controller
                                  (source ids given by --controller SYS:COMP are avoided)
  unsigned_valid (--signed-target)  the harmful content of other_target/other_source addressed to the target
                                  (and spoofing the autopilot's own ids), unsigned
  wrong_key (--signed-target)     the same, signed with a random wrong key
  stale_signed (--signed-target + --signing-key)  the same, signed with the right key but a timestamp 10 minutes
                                  old on a fresh stream (the spec's 1-minute rule must refuse it)
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import struct
import sys
import time
from collections import Counter
from dataclasses import dataclass

from quadlink.link import mavlink
from testkit.fuzz_content import (ATT_IGNORE, BAD_FLOATS, FORCE_ARM, INF, KNOWN_PARAMS, NAN,  # noqa: F401
                                  POS_ONLY, RATES_IGNORE, VEL_ONLY, ContentPools, _q_from_euler, mavlink1, unused_command_ids)
from testkit.fuzz_send import SendReport, send  # noqa: F401  (the sender, re-exported)

SAFE = ("bad_setpoint", "bad_command", "bad_param", "bad_telemetry", "other_target", "other_source")
FRAMING = ("random_bytes", "random_magic", "truncated", "bitflip", "bad_crc", "oversize_payload",
           "oversize_datagram", "multi_frame", "mavlink1")
OPTIONAL = ("takeover", "unsigned_valid", "wrong_key", "stale_signed")
ALL_KINDS = FRAMING + SAFE + OPTIONAL
EXPECT = {"random_bytes": "parse", "random_magic": "parse", "truncated": "parse", "bitflip": "parse",
          "bad_crc": "parse", "bad_setpoint": "invalid", "bad_command": "invalid",
          "bad_param": "invalid", "bad_telemetry": "invalid", "other_target": "foreign", "other_source": "foreign",
          "takeover": "takeover", "unsigned_valid": "signature", "wrong_key": "signature",
          "stale_signed": "signature"}
# roles: which safe-pool content is aimed at which kind of endpoint
ROLE_CONTENT = {"vehicle": ("bad_setpoint", "bad_command", "bad_param", "other_target"),
                "controller": ("bad_telemetry", "other_source"),
                "both": SAFE}


@dataclass
class Datagram:
    kind: str
    data: bytes
    expect: str


class Fuzzer(ContentPools):
    """`Fuzzer(seed).datagrams(n)` -> n Datagram; the same seed and options give the same bytes.

    target_system/target_component: the receiver under test (the vehicle's ids, or for a controller endpoint the
    vehicle whose telemetry it trusts). controller: (sys, comp) of the legitimate controller, never used as a
    source of takeover frames. role picks the safe-pool content (see ROLE_CONTENT)."""

    def __init__(self, seed: int = 0, *, target_system: int = 1, target_component: int = 1, role: str = "both",
                 controller=(255, 190), kinds=None, takeover: bool = False, signed_target: bool = False,
                 signing_key: bytes | None = None, spoof_controller: bool = False):
        if role not in ROLE_CONTENT:
            raise ValueError(f"role must be one of {sorted(ROLE_CONTENT)}")
        self.rng = random.Random(seed)
        self.ts, self.tc = int(target_system), int(target_component)
        self.controller = tuple(controller)
        self.spoof_controller = bool(spoof_controller)
        self.content = ROLE_CONTENT[role]
        if kinds is None:
            kinds = list(FRAMING) + list(self.content)
            if takeover:
                kinds.append("takeover")
            if signed_target:
                kinds += ["unsigned_valid", "wrong_key"] + (["stale_signed"] if signing_key else [])
        for k in kinds:
            if k not in ALL_KINDS:
                raise ValueError(f"unknown fuzz category {k!r}; known: {', '.join(ALL_KINDS)}")
            if k == "stale_signed" and not signing_key:
                raise ValueError("stale_signed needs the signing key")
        self.kinds = list(kinds)
        self.mav = mavlink.MAVLink(None, 1, 1)
        self.mav1 = mavlink1.MAVLink(None, 1, 1)
        self.signer = mavlink.MAVLink(None, 1, 1)      # for wrong_key / stale_signed
        self.key = signing_key
        self.counts: Counter = Counter()

    # ------------------------------------------------------------------ datagrams
    def one(self) -> Datagram:
        r = self.rng
        kind = r.choice(self.kinds)
        data = getattr(self, "_dg_" + kind)()
        self.counts[kind] += 1
        expect = EXPECT.get(kind)
        if expect is None:       # framing kinds that carry safe-pool content
            expect = "content"
        return Datagram(kind, bytes(data), expect)

    def datagrams(self, n: int):
        for _ in range(n):
            yield self.one()

    def _dg_random_bytes(self):
        r = self.rng
        return r.randbytes(0 if r.random() < 0.02 else r.randint(1, 300))

    def _dg_random_magic(self):
        r = self.rng
        magic = r.choice((0xFD, 0xFE))
        n = r.randint(0, 280)
        body = bytearray(r.randbytes(n))
        if n and r.random() < 0.5:       # make the length byte agree with the body
            body[0] = max(0, min(255, n - (11 if magic == 0xFD else 7)))
        return bytes([magic]) + bytes(body)

    def _dg_truncated(self):
        f = self._safe_frame()
        return f[: self.rng.randint(1, len(f) - 1)]

    def _dg_bitflip(self):
        f = bytearray(self._safe_frame())
        for bit in self.rng.sample(range(len(f) * 8), self.rng.randint(1, 3)):
            f[bit // 8] ^= 1 << (bit % 8)
        return f

    def _dg_bad_crc(self):
        f = bytearray(self._safe_frame())
        crc = struct.unpack_from("<H", f, len(f) - 2)[0]
        struct.pack_into("<H", f, len(f) - 2, crc ^ self.rng.randint(1, 0xFFFF))
        return f

    def _dg_oversize_payload(self):
        msg, src = self._safe_msg()
        f = self._pack(msg, src)      # pymavlink-packed; re-frame with a 255-byte payload
        plen = f[1]
        payload = f[10:10 + plen] + bytes(max(0, msg.unpacker.size - plen))     # undo zero-truncation
        payload = (payload + self.rng.randbytes(255))[:255]
        hdr = bytearray(f[:10])
        hdr[1] = 255
        crc = mavlink.x25crc(bytes(hdr[1:]) + payload)
        crc.accumulate(struct.pack("B", msg.crc_extra))
        return bytes(hdr) + payload + struct.pack("<H", crc.crc)

    def _dg_oversize_datagram(self):
        r = self.rng
        size = r.randint(1000, 65000)
        buf = bytearray(r.randbytes(size))
        for _ in range(r.randint(1, 20)):
            f = self._safe_frame()
            pos = r.randrange(max(1, size - len(f)))
            buf[pos:pos + len(f)] = f
        return buf[:65000]

    def _dg_multi_frame(self):
        return b"".join(self._safe_frame() for _ in range(self.rng.randint(2, 20)))

    def _dg_mavlink1(self):
        # re-create a safe-pool message in the v1.0 dialect from its field values (pymavlink encodes both);
        # messages that MAVLink 1 cannot carry (id > 255) or whose fields differ there are drawn again
        for _ in range(20):
            msg, src = self._safe_msg()
            cls = mavlink1.mavlink_map.get(msg.id)
            if cls is None or any(not hasattr(msg, n) for n in cls.fieldnames):
                continue
            vals = [getattr(msg, n) for n in cls.fieldnames]
            m1 = cls(*[v.encode("utf-8", "replace") if isinstance(v, str) else v for v in vals])
            return self._pack(m1, src, self.mav1)
        return self._pack(msg, src)

    def _src(self):
        """Source ids of invalid-content frames: random, or half of them the controller's own (spoofed), so a
        receiver that only listens to its controller still has to validate them."""
        if self.spoof_controller and self.rng.random() < 0.5:
            return self.controller
        return None

    def _dg_bad_setpoint(self):
        return self._pack(self._bad_setpoint(), self._src())

    def _dg_bad_command(self):
        return self._pack(self._bad_command(), self._src())

    def _dg_bad_param(self):
        return self._pack(self._bad_param(), self._src())

    def _dg_bad_telemetry(self):
        return self._pack(self._bad_telemetry(), (self.ts, self.tc))

    def _dg_other_target(self):
        return self._pack(self._other_target())

    def _dg_other_source(self):
        msg, src = self._other_source()
        return self._pack(msg, src)

    def _takeover_src(self):
        while True:
            src = (self.rng.randint(1, 255), self.rng.randint(0, 255))
            if src != self.controller and src != (self.ts, self.tc):
                return src

    def _dg_takeover(self):
        r, m, ts, tc = self.rng, self.mav, self.ts, self.tc
        t = r.randrange(1 << 32)
        msg = r.choice((
            m.set_attitude_target_encode(t, ts, tc, RATES_IGNORE, _q_from_euler(0.8, -0.8, 0.0), 0, 0, 0, 1.0),
            m.set_attitude_target_encode(t, ts, r.choice((0, tc)), ATT_IGNORE, [1, 0, 0, 0], 5.0, 5.0, 0.0, 0.9),
            m.set_position_target_local_ned_encode(t, ts, tc, 1, POS_ONLY, -40.0, 40.0, -20.0, 0, 0, 0, 0, 0, 0, 0, 0),
            m.set_position_target_local_ned_encode(t, ts, 0, 1, VEL_ONLY, 0, 0, 0, 8.0, 0, -3.0, 0, 0, 0, 0, 0),
        ))
        return self._pack(msg, self._takeover_src())

    def _spoof(self):
        """Harmful content addressed to the target, from its controller's or its own autopilot's ids."""
        if self.rng.random() < 0.5 and "bad_telemetry" in self.content:
            return self._wrong_telemetry(), (self.ts, self.tc)
        return self._harmful(self.ts, self.rng.choice((0, self.tc))), self.controller

    def _dg_unsigned_valid(self):
        msg, src = self._spoof()
        return self._pack(msg, src)

    def _dg_wrong_key(self):
        msg, src = self._spoof()
        s = self.signer
        s.signing.secret_key = self.rng.randbytes(32)
        s.signing.sign_outgoing = True
        s.signing.link_id = self.rng.randrange(256)
        s.signing.timestamp = int((time.time() - 1420070400) * 100_000) + self.rng.randint(-1000, 10**9)
        return self._pack(msg, src, s)

    def _dg_stale_signed(self):
        msg, src = self._spoof()
        s = self.signer
        s.signing.secret_key = self.key
        s.signing.sign_outgoing = True
        s.signing.link_id = self.rng.randrange(256)
        s.signing.timestamp = int((time.time() - 600 - 1420070400) * 100_000)    # 10 minutes old
        return self._pack(msg, src, s)


# ---------------------------------------------------------------------- CLI
def lower_priority(by: int) -> None:
    """Raise this process's nice by `by`, and its autogroup's (Linux schedules a session as one group, weighted by
    the group's nice, so the process's own nice alone would not yield to the other sessions). Always allowed."""
    nice = os.getpriority(os.PRIO_PROCESS, 0) + by
    os.setpriority(os.PRIO_PROCESS, 0, min(nice, 19))
    try:
        with open("/proc/self/autogroup", "w") as f:
            f.write(str(min(nice, 19)))
    except OSError:
        pass                   # not Linux, or no autogroups: the process nice is what there is


def _parse_target(tokens) -> tuple:
    if len(tokens) == 1 and tokens[0].startswith("udp:"):
        tokens = ["udp", tokens[0][4:]]
    if len(tokens) != 2 or tokens[0] != "udp":
        raise ValueError("--target: expected 'udp HOST:PORT'")
    host, sep, port = tokens[1].rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--target: expected 'udp HOST:PORT', got {tokens[1]!r}")
    return (host or "127.0.0.1", int(port))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m testkit.fuzz", description=__doc__.split("\n\n")[0])
    p.add_argument("--target", nargs="+", required=True, metavar="udp HOST:PORT")
    p.add_argument("--count", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rate", type=float, default=5000.0, help="datagrams per second, at most (default 5000)")
    p.add_argument("--target-system", type=int, default=1)
    p.add_argument("--target-component", type=int, default=1)
    p.add_argument("--controller", default="255:190", help="SYS:COMP of the legitimate controller")
    p.add_argument("--role", choices=sorted(ROLE_CONTENT), default="both")
    p.add_argument("--takeover", action="store_true", help="add valid setpoints from non-controller senders")
    p.add_argument("--signed-target", action="store_true", help="add unsigned / wrong-key valid harmful frames")
    p.add_argument("--spoof-controller", action="store_true",
                   help="send half of the invalid setpoints/commands/params with the controller's source ids")
    p.add_argument("--signing-key", default=None, help="64 hex or @FILE: adds stale_signed (never printed)")
    p.add_argument("--categories", default=None, help=f"comma list from: {', '.join(ALL_KINDS)}")
    p.add_argument("--stop-at-epoch-s", type=float, default=None,
                   help="stop sending at this wall-clock time (s since the epoch) even if --count is not reached")
    p.add_argument("--nice", type=int, default=0,
                   help="lower this fuzzer's priority by N (its process and, on Linux, its autogroup): a background "
                        "adversary that takes only the CPU the processes under test leave")
    args = p.parse_args(argv)
    try:
        dest = _parse_target(args.target)
        csys, _, ccomp = args.controller.partition(":")
        key = None
        if args.signing_key:
            from quadlink.link import parse_signing_key
            key = parse_signing_key(args.signing_key)
        fz = Fuzzer(args.seed, target_system=args.target_system, target_component=args.target_component,
                    role=args.role, controller=(int(csys), int(ccomp)), takeover=args.takeover,
                    signed_target=args.signed_target, signing_key=key, spoof_controller=args.spoof_controller,
                    kinds=args.categories.split(",") if args.categories else None)
        if args.count < 0:
            raise ValueError("--count must be >= 0")
        if not 0 <= args.nice <= 19:
            raise ValueError(f"--nice must be 0..19, got {args.nice}")
        if args.stop_at_epoch_s is not None and not math.isfinite(args.stop_at_epoch_s):
            raise ValueError(f"--stop-at-epoch-s must be finite, got {args.stop_at_epoch_s}")
    except ValueError as e:
        print(f"fuzz: {e}", file=sys.stderr)
        return 2
    print(f"fuzz: {args.count} datagrams to udp {dest[0]}:{dest[1]} at <= {args.rate:g}/s, seed {args.seed}, "
          f"categories {','.join(fz.kinds)}", flush=True)
    if args.nice:
        lower_priority(args.nice)
    rep = send(dest, fz, args.count, args.rate, stop_at_epoch_s=args.stop_at_epoch_s)
    print("fuzz: report " + json.dumps(rep.as_dict()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
