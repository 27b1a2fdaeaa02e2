"""quadlink.link.codecs: the precompiled hot-message codecs are byte-identical to pymavlink, on every field of
every hot message, on random values, and on the wire (real UDP on 127.0.0.1); signed links keep pymavlink."""
import inspect
import math
import random
import struct

import pytest

from quadlink.link import MavConnection, mavlink
from quadlink.link.codecs import CODEC_BY_CLASS, CODEC_BY_ID, HOT_MESSAGES, Codec, pack_payloads
from quadlink.link.parser import LinkStats, new_parser, parse_datagram

KEY = bytes(range(32))
_INT_RANGE = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
              "uint32_t": (0, 2 ** 32 - 1), "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint64_t": (0, 2 ** 64 - 1),
              "int64_t": (-2 ** 63, 2 ** 63 - 1)}


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _value(rng: random.Random, ftype: str, zero: bool):
    if zero:
        return 0.0 if ftype in ("float", "double") else 0
    if ftype == "float":
        return _f32(rng.choice((rng.uniform(-1e3, 1e3), rng.uniform(-1, 1) * 10 ** rng.randint(-30, 30))))
    if ftype == "double":
        return rng.uniform(-1e9, 1e9)
    base = ftype.replace("_mavlink_version", "")
    lo, hi = _INT_RANGE[base]
    return rng.randint(lo, hi)


def random_message(cls, rng: random.Random, zero_tail: bool = False):
    """A message of class cls with random field values; zero_tail: the last wire fields zero (MAVLink 2 then
    truncates the payload, the decoder must zero-pad it)."""
    return cls(*random_args(cls, rng, zero_tail))


def random_args(cls, rng: random.Random, zero_tail: bool = False) -> list:
    """Random constructor arguments of cls (see random_message)."""
    args = []
    wire_tail = set(cls.ordered_fieldnames[len(cls.ordered_fieldnames) // 2:]) if zero_tail else set()
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = cls.lengths[cls.ordered_fieldnames.index(name)]
        z = name in wire_tail or rng.random() < 0.1
        if n > 1:
            args.append([_value(rng, ftype, z or rng.random() < 0.1) for _ in range(n)])
        else:
            args.append(_value(rng, ftype, z))
    return args


def _same(a, b) -> bool:
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return type(a) is type(b) and a == b


def _classes():
    return [getattr(mavlink, "MAVLink_" + n.lower() + "_message") for n in HOT_MESSAGES]


@pytest.mark.parametrize("cls", _classes(), ids=HOT_MESSAGES)
def test_pack_is_byte_identical_to_pymavlink_on_random_values(cls):
    rng = random.Random(cls.id)
    ref = mavlink.MAVLink(None, 1, 1)
    codec = CODEC_BY_CLASS[cls]
    for k in range(300):
        m = random_message(cls, rng, zero_tail=k % 3 == 0)
        seq, sysid, comp = rng.randint(0, 255), rng.randint(1, 255), rng.randint(0, 255)
        ref.seq, ref.srcSystem, ref.srcComponent = seq, sysid, comp
        want = bytes(m.pack(ref))
        assert codec.pack(m, seq, sysid, comp) == want, (cls.msgname, k)


@pytest.mark.parametrize("cls", _classes(), ids=HOT_MESSAGES)
def test_pack_args_is_byte_identical_to_pymavlink_on_random_values(cls):
    """pack_args (the message's constructor arguments, no message object: sim_vehicle's per-step telemetry)
    gives pymavlink's frame of cls(*args), arrays as lists or tuples."""
    rng = random.Random(cls.id + 7)
    ref = mavlink.MAVLink(None, 1, 1)
    codec = CODEC_BY_CLASS[cls]
    for k in range(300):
        args = random_args(cls, rng, zero_tail=k % 3 == 0)
        seq, sysid, comp = rng.randint(0, 255), rng.randint(1, 255), rng.randint(0, 255)
        ref.seq, ref.srcSystem, ref.srcComponent = seq, sysid, comp
        want = bytes(cls(*args).pack(ref))
        if k % 2:
            args = [tuple(a) if isinstance(a, list) else a for a in args]
        assert codec.pack_args(args, seq, sysid, comp) == want, (cls.msgname, k)
    # arguments that stop before the extension fields: the constructor's defaults, as cls(*args) has them
    defaults = [p.default for p in inspect.signature(cls.__init__).parameters.values()][1:]
    for cut in range(len(defaults), 0, -1):
        if defaults[cut - 1] is inspect.Parameter.empty:
            break
        args = random_args(cls, rng)[:cut - 1]
        assert codec.pack_args(args, 9, 1, 1) == codec.pack(cls(*args), 9, 1, 1), (cls.msgname, cut)


def test_pack_payloads_equals_pack_args_per_message():
    """pack_payloads (several packed payloads framed in one call: the vehicle's lockstep frame) gives the packets
    of pack_args, one per message, numbered on from seq (wrapping at 256), also for a payload given without some
    of its trailing zero bytes (MAVLink 2 cuts them anyway; an all-zero payload keeps one byte)."""
    rng = random.Random(11)
    classes = _classes()
    for k in range(300):
        picked = [rng.choice(classes) for _ in range(rng.randint(1, 5))]
        arglists = [random_args(cls, rng, zero_tail=rng.random() < 0.5) for cls in picked]
        if k % 10 == 0:                                  # all-zero payloads
            arglists = [[[0] * len(a) if isinstance(a, list) else 0 for a in args] for args in arglists]
        items = []
        for cls, args in zip(picked, arglists):
            c = CODEC_BY_CLASS[cls]
            p = c._payload_args(args)
            z = len(p) - len(p.rstrip(b"\x00"))
            items.append((c, p[:len(p) - rng.randint(0, min(z, len(p) - 1))]))
        seq, sysid, comp = rng.randint(0, 255), rng.randint(1, 255), rng.randint(0, 255)
        want = [CODEC_BY_CLASS[cls].pack_args(args, (seq + i) % 256, sysid, comp)
                for i, (cls, args) in enumerate(zip(picked, arglists))]
        assert pack_payloads(items, seq, sysid, comp) == want, k


def test_send_payloads_sends_what_send_args_sends():
    """MavConnection.send_payloads: the same datagram, sequence numbers and counters as send_args per message,
    batched or not."""
    rng = random.Random(5)
    msgs = [(mavlink.MAVLink_attitude_message, random_args(mavlink.MAVLink_attitude_message, rng)),
            (mavlink.MAVLink_actuator_output_status_message,
             random_args(mavlink.MAVLink_actuator_output_status_message, rng, zero_tail=True)),
            (mavlink.MAVLink_local_position_ned_message, random_args(mavlink.MAVLink_local_position_ned_message, rng))]
    items = [(CODEC_BY_CLASS[cls], CODEC_BY_CLASS[cls]._payload_args(args)) for cls, args in msgs]
    srv = MavConnection("udpin:127.0.0.1:0", 1, 1)
    port = srv.local_address[1]
    got = {}
    for how in ("send_args", "send_payloads"):
        for batch in (True, False):
            cli = MavConnection(f"udpout:127.0.0.1:{port}", 7, 1)
            try:
                cli.mav.seq = 254
                assert cli.packs_payloads()
                if batch:
                    cli.begin_batch()
                if how == "send_args":
                    for cls, args in msgs:
                        cli.send_args(cls, args)
                else:
                    cli.send_payloads(items)
                if batch:
                    cli.end_batch()
                dgrams = []
                for _ in range(50):
                    try:
                        dgrams.append(srv._sock.recv(4096))
                    except BlockingIOError:
                        if len(dgrams) == (1 if batch else 3):
                            break
                        srv.poll(0.02, 0)
                got[how, batch] = (dgrams, cli.mav.seq, cli.mav.total_packets_sent, cli.mav.total_bytes_sent,
                                   cli.stats.tx_packets)
            finally:
                cli.close()
    srv.close()
    for batch in (True, False):
        assert got["send_args", batch] == got["send_payloads", batch]
        assert len(got["send_args", batch][0]) == (1 if batch else 3) and got["send_args", batch][1] == 1


@pytest.mark.parametrize("cls", _classes(), ids=HOT_MESSAGES)
def test_decode_matches_pymavlink_on_every_field(cls):
    rng = random.Random(1000 + cls.id)
    ref = mavlink.MAVLink(None, 1, 1)
    par = mavlink.MAVLink(None, 2, 1)
    codec = CODEC_BY_ID[cls.id]
    for k in range(300):
        m = random_message(cls, rng, zero_tail=k % 3 == 0)
        ref.seq = k % 256
        frame = bytes(m.pack(ref))
        want = par.decode(bytearray(frame))
        got = codec.decode(bytearray(frame))
        assert got is not None and type(got) is type(want)
        for f in cls.fieldnames:
            assert _same(getattr(got, f), getattr(want, f)), (cls.msgname, f, getattr(got, f), getattr(want, f))
        hw, hg = want._header, got._header
        assert [hg.msgId, hg.incompat_flags, hg.compat_flags, hg.mlen, hg.seq, hg.srcSystem, hg.srcComponent] == \
            [hw.msgId, hw.incompat_flags, hw.compat_flags, hw.mlen, hw.seq, hw.srcSystem, hw.srcComponent]
        assert got._crc == want._crc and got._signed is want._signed is False
        assert got._msgbuf == want._msgbuf and got._payload == want._payload
        assert list(got.__dict__) == list(want.__dict__)           # no attribute more or less, same order
        assert all(_same(got.__dict__[k], want.__dict__[k]) for k in want.__dict__ if k != "_header")
        assert got.get_type() == want.get_type() and got.to_dict() == want.to_dict() or \
            any(isinstance(v, float) and math.isnan(v) for v in want.to_dict().values())


@pytest.mark.parametrize("cls", _classes(), ids=HOT_MESSAGES)
def test_decode_refuses_what_pymavlink_refuses(cls):
    """A flipped bit anywhere in the frame: the codec returns None exactly when pymavlink raises (then the
    parser hands the frame to pymavlink, which names the error); a signed frame never takes the fast path."""
    rng = random.Random(2000 + cls.id)
    ref = mavlink.MAVLink(None, 1, 1)
    par = mavlink.MAVLink(None, 2, 1)
    codec = CODEC_BY_ID[cls.id]
    frame = bytearray(random_message(cls, rng).pack(ref))
    for i in range(len(frame)):
        bad = bytearray(frame)
        bad[i] ^= 1 << rng.randint(0, 7)
        try:
            par.decode(bytearray(bad))
            ok = True
        except mavlink.MAVError:
            ok = False
        got = codec.decode(bytearray(bad))
        if i in (0, 7, 8, 9) or bad[2] != 0 or bad[1] != frame[1]:
            continue     # marker / another message id / flags / length: the parser frames these, not the codec
        assert (got is not None) == ok, (cls.msgname, i)
    signer = mavlink.MAVLink(None, 1, 1)
    signer.signing.secret_key, signer.signing.sign_outgoing = KEY, True
    assert codec.decode(bytearray(random_message(cls, rng).pack(signer))) is None


def test_parse_datagram_with_codecs_equals_pymavlink_parse():
    """A datagram of many hot and other messages: the same messages, in order, with the same counters, as
    pymavlink's own parser (parse_buffer) gives."""
    rng = random.Random(7)
    ref = mavlink.MAVLink(None, 1, 1)
    parts, kinds = [], []
    for k in range(60):
        if k % 5 == 4:
            m = ref.statustext_encode(6, b"hello %d" % k)
        else:
            m = random_message(rng.choice(_classes()), rng)
        parts.append(bytes(m.pack(ref)))
        ref.seq = (ref.seq + 1) % 256
        kinds.append(m.get_type())
    data = b"".join(parts)
    out, st = [], LinkStats()
    assert parse_datagram(new_parser(2, 1, None), data, out, st, None, ("127.0.0.1", 1))
    pm = mavlink.MAVLink(None, 2, 1)
    pm.robust_parsing = True
    want = pm.parse_buffer(data)
    assert [m.get_type() for m in out] == kinds == [m.get_type() for m in want]
    assert [bytes(m.get_msgbuf()) for m in out] == parts
    assert all(_same(a.to_dict(), b.to_dict()) or a.get_type() == b.get_type() for a, b in zip(out, want))
    assert st.rx_packets == 60 and st.rx_bad == 0


class _Log:
    def __init__(self):
        self.frames = []

    def write(self, b):
        self.frames.append(bytes(b))


def test_parse_datagram_skip_decode_counts_and_logs_but_does_not_decode():
    """skip (MavConnection.skip_decode): valid frames of those ids are counted and logged, not returned; every
    other message, the counters and the log are as without it; a skipped id with a bad CRC is refused as before."""
    from quadlink.offboard.telemetry import UNREAD_STREAMS
    rng = random.Random(5)
    ref = mavlink.MAVLink(None, 1, 1)
    classes = _classes() + [mavlink.MAVLink_statustext_message]
    parts = []
    for k in range(120):
        cls = rng.choice(classes)
        m = ref.statustext_encode(6, b"hi") if cls is mavlink.MAVLink_statustext_message else random_message(cls, rng)
        b = bytearray(m.pack(ref))
        ref.seq = (ref.seq + 1) % 256
        if k % 7 == 3:
            b[-1] ^= 0x5A                                  # a bad CRC, skipped id or not
        parts.append(bytes(b))
    data = b"".join(parts)
    skip = frozenset(UNREAD_STREAMS)
    runs = {}
    for name, sk in (("all", frozenset()), ("skip", skip)):
        out, st, log = [], LinkStats(), _Log()
        parse_datagram(new_parser(2, 1, None), data, out, st, log, ("127.0.0.1", 1), sk)
        runs[name] = (out, st, log)
    (oa, sa, la), (ob, sb, lb) = runs["all"], runs["skip"]
    assert [bytes(m.get_msgbuf()) for m in oa if m._header.msgId not in skip] == [bytes(m.get_msgbuf()) for m in ob]
    assert sb.rx_not_decoded == sum(1 for m in oa if m._header.msgId in skip) > 10
    assert all(m._header.msgId not in skip for m in ob)
    assert la.frames == lb.frames                          # the log holds every valid frame either way
    da, db = sa.as_dict(), sb.as_dict()
    assert da.pop("rx_not_decoded") == 0 and db.pop("rx_not_decoded") > 0 and da == db and sa.rx_crc_errors > 10


def test_string_fields_have_no_fast_codec():
    with pytest.raises(ValueError, match="STATUSTEXT: string field text"):
        Codec(mavlink.MAVLink_statustext_message)


@pytest.mark.parametrize("signed", [False, True])
def test_hot_messages_over_udp_plain_and_signed(signed):
    """Over real UDP: what arrives is what pymavlink would have put on the wire (unsigned: the codec path) or
    a signed frame that verifies (signed: pymavlink packs, the receiver's signature check passes)."""
    srv = MavConnection("udpin:127.0.0.1:0", 1, 1)
    cli = MavConnection(f"udpout:127.0.0.1:{srv.local_address[1]}", 255, 190)
    try:
        if signed:
            for c in (srv, cli):
                c.setup_signing(KEY, 0, True)
        rng = random.Random(11)
        sent = [random_message(rng.choice(_classes()), rng) for _ in range(40)]
        ref = mavlink.MAVLink(None, 255, 190)
        want = []
        for k, m in enumerate(sent):
            want.append(bytes(m.pack(ref)))       # pymavlink's frame with the seq the link will use
            ref.seq = (ref.seq + 1) % 256
            if k % 2:                             # send_args: the same frame without the message object
                cli.send_args(type(m), [getattr(m, f) for f in m.fieldnames])
            else:
                cli.send(m)
        got = []
        for _ in range(100):
            got.extend(srv.poll(0.02))
            if len(got) >= len(sent):
                break
        assert [m.get_type() for m in got] == [m.get_type() for m in sent]
        if signed:
            assert all(m._signed for m in got) and srv.stats.rx_sig_rejected == 0
            assert all(bytes(m.get_msgbuf())[2] & mavlink.MAVLINK_IFLAG_SIGNED for m in got)
        else:
            assert [bytes(m.get_msgbuf()) for m in got] == want
        assert cli.mav.seq == len(sent) % 256 and cli.stats.tx_packets == len(sent)
    finally:
        cli.close()
        srv.close()


def test_batched_frames_arrive_in_one_datagram():
    """begin_batch/end_batch: the messages go out in one datagram (one receive), in order."""
    srv = MavConnection("udpin:127.0.0.1:0", 1, 1)
    cli = MavConnection(f"udpout:127.0.0.1:{srv.local_address[1]}", 255, 190)
    try:
        rng = random.Random(3)
        cli.begin_batch()
        sent = [random_message(mavlink.MAVLink_attitude_message, rng) for _ in range(5)]
        for m in sent:
            cli.send(m)
        assert srv.poll(0.05) == []                       # nothing has left yet
        cli.end_batch()
        got = []
        for _ in range(50):
            got.extend(srv.poll(0.02))
            if got:
                break
        assert len(got) == 5 and srv.stats.rx_datagrams == 1
        assert [m.time_boot_ms for m in got] == [m.time_boot_ms for m in sent]
    finally:
        cli.close()
        srv.close()


def test_parse_datagram_on_hostile_input_same_with_and_without_codecs(monkeypatch):
    """Random datagrams of valid hot/other frames, junk, bit flips and truncation: the codec path gives the same
    messages (bytes and fields) and the same counters as pymavlink decoding every frame."""
    import quadlink.link.parser as parser_mod
    rng = random.Random(99)
    ref = mavlink.MAVLink(None, 1, 1)
    datagrams = []
    for _ in range(400):
        parts = []
        for _ in range(rng.randint(1, 6)):
            kind = rng.random()
            if kind < 0.6:
                parts.append(bytearray(random_message(rng.choice(_classes()), rng).pack(ref)))
            elif kind < 0.75:
                parts.append(bytearray(ref.statustext_encode(6, b"x" * rng.randint(0, 49)).pack(ref)))
            else:
                parts.append(bytearray(rng.randbytes(rng.randint(1, 30))))
            if rng.random() < 0.2:
                p = parts[-1]
                p[rng.randrange(len(p))] ^= 1 << rng.randint(0, 7)
        data = b"".join(parts)
        if rng.random() < 0.2:
            data = data[:rng.randint(0, len(data))]
        datagrams.append(data)

    def run():
        par, st, out = new_parser(2, 1, None), LinkStats(), []
        goods = [parse_datagram(par, d, out, st, None, ("127.0.0.1", 1)) for d in datagrams]
        return goods, [(m.get_type(), bytes(m.get_msgbuf())) for m in out], st.as_dict(), out

    g1, m1, s1, o1 = run()
    monkeypatch.setattr(parser_mod, "_CODECS", {})
    g2, m2, s2, o2 = run()
    assert g1 == g2 and m1 == m2 and s1 == s2
    assert sum(1 for a, b in zip(o1, o2) if not _same(a.to_dict(), b.to_dict())) <= \
        sum(1 for b in o2 if any(isinstance(v, float) and math.isnan(v) for v in b.to_dict().values()))
    assert s1["rx_packets"] > 500 and s1["rx_bad"] > 50
