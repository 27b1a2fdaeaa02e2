"""quadlink.link.light: the flight's light messages carry pymavlink's field values, ids and frame for every
light message type on random values; they refuse exactly the frames the codec refuses; and a datagram parsed
with them gives the same messages (fields, buffers, order), counters and log as without them."""
import random

import pytest

from quadlink.link import mavlink
from quadlink.link.codecs import CODEC_BY_ID
from quadlink.link.light import (LIGHT_DECODE, LIGHT_MESSAGES, SETPOINT_LIGHT_DECODE, SETPOINT_LIGHT_MESSAGES,
                                 LightMessage)
from quadlink.link.parser import LinkStats, new_parser, parse_datagram
from test_codecs import _classes, _Log, _same, random_message

NAMES = LIGHT_MESSAGES + SETPOINT_LIGHT_MESSAGES
LIGHT_CLASSES = [getattr(mavlink, "MAVLink_" + n.lower() + "_message") for n in NAMES]
DECODE = {**LIGHT_DECODE, **SETPOINT_LIGHT_DECODE}


@pytest.mark.parametrize("cls", LIGHT_CLASSES, ids=NAMES)
def test_light_decode_matches_pymavlink_on_every_field(cls):
    rng = random.Random(4000 + cls.id)
    ref = mavlink.MAVLink(None, 1, 1)
    par = mavlink.MAVLink(None, 2, 1)
    for k in range(300):
        m = random_message(cls, rng, zero_tail=k % 3 == 0)
        ref.seq = k % 256
        frame = bytes(m.pack(ref))
        want = par.decode(bytearray(frame))
        got = DECODE[cls.id](bytearray(frame))
        assert isinstance(got, LightMessage) and got.get_type() == want.get_type()
        for f in cls.fieldnames:
            assert _same(getattr(got, f), getattr(want, f)), (cls.msgname, f, getattr(got, f), getattr(want, f))
            assert type(getattr(got, f)) is type(getattr(want, f))
        hw, hg = want._header, got._header
        assert [hg.msgId, hg.incompat_flags, hg.compat_flags, hg.mlen, hg.seq, hg.srcSystem, hg.srcComponent] == \
            [hw.msgId, hw.incompat_flags, hw.compat_flags, hw.mlen, hw.seq, hw.srcSystem, hw.srcComponent]
        assert got.get_msgbuf() == want.get_msgbuf() and got.get_srcSystem() == want.get_srcSystem()
        assert got.get_srcComponent() == want.get_srcComponent() and got.get_msgId() == want.get_msgId()
        assert _same(list(got.to_dict().values()), list(want.to_dict().values()))
        assert list(got.to_dict()) == list(want.to_dict())


@pytest.mark.parametrize("cls", LIGHT_CLASSES, ids=NAMES)
def test_light_decode_refuses_what_the_codec_refuses(cls):
    """A flipped bit anywhere in the frame, or a signed frame: None exactly when the codec (checked against
    pymavlink in test_codecs) returns None."""
    rng = random.Random(5000 + cls.id)
    ref = mavlink.MAVLink(None, 1, 1)
    light, codec = DECODE[cls.id], CODEC_BY_ID[cls.id]
    for _ in range(20):
        frame = bytearray(random_message(cls, rng).pack(ref))
        for i in range(len(frame)):
            bad = bytearray(frame)
            bad[i] ^= 1 << rng.randint(0, 7)
            assert (light(bytearray(bad)) is None) == (codec.decode(bytearray(bad)) is None), (cls.msgname, i)
    signer = mavlink.MAVLink(None, 1, 1)
    signer.signing.secret_key, signer.signing.sign_outgoing = bytes(range(32)), True
    assert light(bytearray(random_message(cls, rng).pack(signer))) is None


def _hostile_datagrams(rng, n):
    ref = mavlink.MAVLink(None, 1, 1)
    classes = _classes() + LIGHT_CLASSES
    for _ in range(n):
        parts = []
        for _ in range(rng.randint(1, 6)):
            cls = rng.choice(classes)
            m = ref.statustext_encode(6, b"hi") if rng.random() < 0.1 else random_message(cls, rng, rng.random() < .3)
            parts.append(bytes(m.pack(ref)))
            ref.seq = (ref.seq + 1) % 256
        b = bytearray(b"".join(parts))
        r = rng.random()
        if r < 0.2:
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        elif r < 0.3:
            b = b[:rng.randrange(len(b) + 1)]
        elif r < 0.4:
            b = bytearray(rng.randbytes(rng.randint(0, 20))) + b
        yield bytes(b)


def test_parse_datagram_with_light_messages_equals_without():
    rng = random.Random(11)
    runs = {}
    data = list(_hostile_datagrams(rng, 1500))
    for name, light in (("objects", None), ("light", DECODE)):
        par, st, log, out = new_parser(245, 191, None), LinkStats(), _Log(), []
        results = [parse_datagram(par, d, out, st, log, ("127.0.0.1", 1), frozenset(), light) for d in data]
        runs[name] = (results, out, st, log)
    (ra, oa, sa, la), (rb, ob, sb, lb) = runs["objects"], runs["light"]
    assert ra == rb and sa.as_dict() == sb.as_dict() and la.frames == lb.frames
    assert [m.get_type() for m in oa] == [m.get_type() for m in ob]
    assert [bytes(m.get_msgbuf()) for m in oa] == [bytes(m.get_msgbuf()) for m in ob]
    assert all(_same(list(a.to_dict().values()), list(b.to_dict().values())) for a, b in zip(oa, ob))
    n_light = sum(isinstance(m, LightMessage) for m in ob)
    assert n_light > 300 and not any(isinstance(m, LightMessage) for m in oa)
