"""depthpilot.fastcodec against pymavlink, bit for bit: frames, messages, counters, signing.

Randomized messages of every lockstep type (wire values drawn per struct field: zeros that
truncate, NaN, infinities, signed zeros, extremes), unsigned and signed, then damaged input
(bit flips, cuts, garbage, MAVLink 1, other types in the same datagram, replays, wrong keys),
parsed by a FrameParser with the fast path and one without, in datagram and stream mode.
"""

from __future__ import annotations

import math
import random
import re
import struct
from typing import Any

import pytest

from depthpilot.dialect import encoder, mavlink
from depthpilot.fastcodec import FrameDecoder, FrameEncoder
from depthpilot.frames import FrameParser
from depthpilot.link import MavEndpoint, MemoryTransport
from depthpilot.signing import enable_signing
from depthpilot.wire import LOCKSTEP_MESSAGES

FLOATS = (0.0, -0.0, math.nan, math.inf, -math.inf, 1e-45, 3.4e38, -3.4e38, 1.0, -2.5, 1013.25)
INT_RANGES = {"B": (0, 255), "b": (-128, 127), "H": (0, 65535), "h": (-32768, 32767),
              "I": (0, 2**32 - 1), "i": (-(2**31), 2**31 - 1), "Q": (0, 2**64 - 1), "q": (-(2**63), 2**63 - 1)}


def _wire_codes(msg_class: type[mavlink.MAVLink_message]) -> list[str]:
    """One struct code per unpacked item, e.g. '<QH10s58f' -> Q, H, 10s, f x 58."""
    codes: list[str] = []
    for count, code in re.findall(r"(\d*)([a-zA-Z])", msg_class.unpacker.format.lstrip("<")):
        n = int(count) if count else 1
        codes.extend([f"{n}s"] if code == "s" else [code] * n)
    return codes


def _random_wire_values(rng: random.Random, msg_class: type[mavlink.MAVLink_message]) -> tuple[Any, ...]:
    zeros = rng.random() < 0.3  # mostly zeros: long truncations, down to the 1 byte MAVLink 2 keeps
    values: list[Any] = []
    for code in _wire_codes(msg_class):
        if zeros and rng.random() < 0.85:
            values.append(b"" if code.endswith("s") else 0.0 if code in "fd" else 0)
        elif code.endswith("s"):
            size = int(code[:-1])
            values.append(bytes(rng.choice(b"abcxyz_0") for _ in range(rng.randint(0, size))))
        elif code in "fd":
            values.append(rng.choice(FLOATS) if rng.random() < 0.4 else rng.uniform(-1e4, 1e4))
        else:
            lo, hi = INT_RANGES[code]
            values.append(rng.choice((lo, hi, 0, rng.randint(lo, hi))))
    return tuple(values)


def _message(msg_class: type[mavlink.MAVLink_message], wire: tuple[Any, ...]) -> Any:
    """The pymavlink message with these wire-order values (built from pymavlink's own metadata)."""
    fields: dict[str, Any] = {}
    i = 0
    for name, array_length in zip(msg_class.ordered_fieldnames, msg_class.array_lengths, strict=True):
        if array_length and not isinstance(wire[i], bytes):
            fields[name] = list(wire[i:i + array_length])
            i += array_length
        else:
            fields[name] = wire[i]
            i += 1
    return msg_class(**fields)


class Sink:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.frames.append(bytes(data))


def _same(a: Any, b: Any) -> bool:
    """Equal, with NaN equal to NaN and -0.0 unequal to 0.0."""
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b) or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    return type(a) is type(b) and a == b


def _state(msg: Any) -> dict[str, Any]:
    return {k: (vars(v) if k == "_header" else v) for k, v in vars(msg).items()}


def _assert_same_message(fast: Any, slow: Any) -> None:
    a, b = _state(fast), _state(slow)
    assert list(a) == list(b)
    for key in a:
        assert _same(a[key], b[key]), (key, a[key], b[key])


SIGNING_COUNTERS = ("sig_count", "goodsig_count", "badsig_count", "reject_count", "unsigned_count", "timestamp")


def _assert_same_parsers(fast: FrameParser, slow: FrameParser) -> None:
    counts = ("bad_frames", "frames_in", "lost_frames")
    assert [getattr(fast, c) for c in counts] == [getattr(slow, c) for c in counts]
    for attr in ("total_packets_received", "total_bytes_received", "total_receive_errors", "expected_length"):
        assert getattr(fast.mav, attr) == getattr(slow.mav, attr), attr
    # The bytes pymavlink holds for the next call (where in its buffer they sit may differ).
    assert fast.mav.buf[fast.mav.buf_index:] == slow.mav.buf[slow.mav.buf_index:]
    for attr in SIGNING_COUNTERS:
        assert getattr(fast.mav.signing, attr) == getattr(slow.mav.signing, attr), attr
    assert fast.mav.signing.stream_timestamps == slow.mav.signing.stream_timestamps


KEY = bytes(range(32))


def _sender(sysid: int, compid: int, *, key: bytes | None, link_id: int = 0, seq: int = 0) -> tuple[Any, Sink]:
    sink = Sink()
    mav = encoder(sysid, compid, file=sink)
    mav.seq = seq
    if key is not None:
        enable_signing(mav, key, link_id=link_id)
    return mav, sink


@pytest.mark.parametrize("msg_class", LOCKSTEP_MESSAGES, ids=lambda c: c.msgname)
def test_encoder_writes_pymavlink_bytes_and_state(msg_class: type[mavlink.MAVLink_message]) -> None:
    rng = random.Random(msg_class.id)
    for trial in range(400):
        signed = trial % 3 == 0
        sysid, compid, seq = rng.randint(0, 255), rng.randint(0, 255), rng.randint(0, 255)
        link_id = rng.randint(0, 255)
        ref, ref_sink = _sender(sysid, compid, key=KEY if signed else None, link_id=link_id, seq=seq)
        ours, our_sink = _sender(sysid, compid, key=KEY if signed else None, link_id=link_id, seq=seq)
        ours.signing.timestamp = ref.signing.timestamp
        fast = FrameEncoder(ours, msg_class)
        for _ in range(3):  # consecutive frames: sequence numbers and signing timestamps advance alike
            wire = _random_wire_values(rng, msg_class)
            ref.send(_message(msg_class, wire))
            fast.send(*wire)
        assert our_sink.frames == ref_sink.frames
        for attr in ("seq", "total_packets_sent", "total_bytes_sent"):
            assert getattr(ours, attr) == getattr(ref, attr), attr
        assert ours.signing.timestamp == ref.signing.timestamp


def test_encoder_refuses_what_pymavlink_refuses() -> None:
    """A value the struct cannot pack raises the same error and changes nothing."""
    ref, _ = _sender(1, 1, key=None)
    ours, sink = _sender(1, 1, key=None)
    fast = FrameEncoder(ours, mavlink.MAVLink_hil_actuator_controls_message)
    with pytest.raises(struct.error):
        ref.send(mavlink.MAVLink_hil_actuator_controls_message(-1, [0.0] * 16, 0, 0))
    with pytest.raises(struct.error):
        fast.send(-1, 0, *([0.0] * 16), 0)
    assert sink.frames == [] and ours.seq == ref.seq == 0
    ours.send_callback = print
    with pytest.raises(ValueError, match="send callbacks"):
        FrameEncoder(ours, mavlink.MAVLink_hil_sensor_message)


def _frames(rng: random.Random, n: int, *, key: bytes | None, seq0: int = 0) -> list[bytes]:
    """n frames from one sender: lockstep types and, now and then, others (and MAVLink 1)."""
    mav, sink = _sender(rng.randint(1, 255), rng.randint(0, 255), key=key, seq=seq0)
    for _ in range(n):
        roll = rng.random()
        if roll < 0.1:
            mav.send(mav.heartbeat_encode(1, 2, 3, 4, 5))
        elif roll < 0.15:
            mav.send(mav.statustext_encode(4, b"hello"))
        elif roll < 0.18:
            sink.write(mav.heartbeat_encode(1, 2, 3, 4, 5).pack(mav, force_mavlink1=True))
        else:
            cls = rng.choice(LOCKSTEP_MESSAGES)
            mav.send(_message(cls, _random_wire_values(rng, cls)))
    return sink.frames


def _damage(rng: random.Random, frame: bytes) -> bytes:
    data = bytearray(frame)
    kind = rng.randrange(6)
    if kind == 0:  # a flipped bit (header, payload, CRC or signature)
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
    elif kind == 1:  # cut short
        del data[rng.randrange(1, len(data)):]
    elif kind == 2:  # garbage before
        data[:0] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 5)))
    elif kind == 3:  # a length byte that lies
        data[1] = rng.randrange(256)
    elif kind == 4:  # unknown incompat flags
        data[2] |= 0x02
    else:  # a message id nobody knows
        data[7], data[8], data[9] = 0x33, 0x22, 0x11
    return bytes(data)


def _parser_pair(*, datagrams: bool, key: bytes | None) -> tuple[FrameParser, FrameParser]:
    pair = []
    for fast in (True, False):
        mav = encoder(250, 190)
        if key is not None:
            enable_signing(mav, key)
        pair.append(FrameParser(mav, datagrams=datagrams, fast=fast))
    pair[1].mav.signing.timestamp = pair[0].mav.signing.timestamp
    return pair[0], pair[1]


def _feed(fast: FrameParser, slow: FrameParser, chunk: bytes) -> int:
    got_fast, got_slow = fast.parse(chunk), slow.parse(chunk)
    assert [m.get_type() for m in got_fast] == [m.get_type() for m in got_slow]
    for a, b in zip(got_fast, got_slow, strict=True):
        _assert_same_message(a, b)
    _assert_same_parsers(fast, slow)
    return len(got_fast)


@pytest.mark.parametrize("signing", ["unsigned", "signed"])
def test_decoder_matches_pymavlink_on_valid_and_damaged_datagrams(signing: str) -> None:
    key = KEY if signing == "signed" else None
    rng = random.Random(7 if key else 8)
    fast, slow = _parser_pair(datagrams=True, key=key)
    decoded = 0
    for _ in range(60):
        frames = _frames(rng, 40, key=key, seq0=rng.randrange(256))
        for frame in frames:
            roll = rng.random()
            if roll < 0.6:
                decoded += _feed(fast, slow, frame)
            elif roll < 0.85:
                _feed(fast, slow, _damage(rng, frame))
            elif roll < 0.95:  # several frames in one datagram, damaged or not
                extra = [rng.choice(frames) for _ in range(rng.randint(1, 3))]
                parts = [frame, *(f if rng.random() < 0.7 else _damage(rng, f) for f in extra)]
                decoded += _feed(fast, slow, b"".join(parts))
            else:  # a replay (refused when signing)
                _feed(fast, slow, frame)
                decoded += _feed(fast, slow, frame)
    assert decoded > 600  # most of it was decoded, by both (replays refused when signing)
    assert fast.bad_frames > 200


def test_decoder_matches_pymavlink_under_signing_with_bad_signatures() -> None:
    """Wrong key, unsigned, replayed and signed-by-us frames into a signing parser."""
    rng = random.Random(3)
    fast, slow = _parser_pair(datagrams=True, key=KEY)
    for _ in range(30):
        good = _frames(rng, 10, key=KEY)
        wrong = _frames(rng, 5, key=bytes(32))
        unsigned = _frames(rng, 5, key=None)
        mixed = good + wrong + unsigned + good[:3]
        rng.shuffle(mixed)
        for frame in mixed:
            _feed(fast, slow, frame)
    assert fast.mav.signing.reject_count > 100 and fast.mav.signing.goodsig_count > 50  # shuffled: replays


@pytest.mark.parametrize("signing", ["unsigned", "signed"])
def test_decoder_matches_pymavlink_on_a_stream_cut_anywhere(signing: str) -> None:
    """TCP: bytes arrive in arbitrary chunks; a frame split across chunks goes to pymavlink."""
    key = KEY if signing == "signed" else None
    rng = random.Random(11)
    fast, slow = _parser_pair(datagrams=False, key=key)
    stream = b"".join(f if rng.random() < 0.9 else _damage(rng, f) for f in _frames(rng, 1500, key=key))
    i = decoded = 0
    while i < len(stream):
        n = rng.choice((1, 7, 40, 93, 200, 1000))
        decoded += _feed(fast, slow, stream[i:i + n])
        i += n
    assert decoded > 1000


def test_messages_decoded_fast_repack_and_print_as_pymavlink_s() -> None:
    """What the autopilot does with them (forward to the ground, log, print) works the same."""
    rng = random.Random(5)
    fast, slow = _parser_pair(datagrams=True, key=None)
    out = encoder(9, 9)
    for frame in _frames(rng, 300, key=None):
        for a, b in zip(fast.parse(frame), slow.parse(frame), strict=True):
            assert a.pack(out) == b.pack(out)
            assert str(a) == str(b)
            assert a.to_json() == b.to_json()


def test_decoder_leaves_callbacks_and_ignore_crc_to_pymavlink(monkeypatch: pytest.MonkeyPatch) -> None:
    mav, sink = _sender(1, 1, key=None)
    mav.send(mavlink.MAVLink_hil_sensor_message(1, *([0.0] * 13), 0, 0))
    parser = encoder(2, 2)
    decoder = FrameDecoder(LOCKSTEP_MESSAGES)
    assert len(decoder.take(sink.frames[0], parser)[0]) == 1
    parser.callback = print
    assert decoder.take(sink.frames[0], parser) == ([], 0)
    parser.callback = None
    monkeypatch.setattr(mavlink, "MAVLINK_IGNORE_CRC", 1)
    assert decoder.take(sink.frames[0], parser) == ([], 0)


def test_endpoint_frame_encoder_shares_the_link_sequence() -> None:
    transport = MemoryTransport(keep=10)
    link = MavEndpoint(transport, sysid=1, compid=200)
    sensor = link.frame_encoder(mavlink.MAVLink_hil_sensor_message)
    sensor.send(1, *([0.0] * 13), 0, 0)
    link.send(link.mav.heartbeat_encode(1, 2, 3, 4, 5))
    sensor.send(2, *([0.0] * 13), 0, 0)
    parser = FrameParser(encoder(0, 0))
    seqs = [m.get_seq() for frame in transport.sent for m in parser.parse(frame)]
    assert seqs == [0, 1, 2] and parser.lost_frames == 0


def test_values_are_the_decoded_fields_or_none_with_nothing_counted() -> None:
    """FrameParser.values: the struct-order fields of exactly one whole valid unsigned frame of the
    type asked for, counted as parse() counts it; anything else None with nothing changed, so
    parse() then sees it as it would have. A signing parser takes nothing this way."""
    rng = random.Random(21)
    for key in (None, KEY):
        ours, ref = _parser_pair(datagrams=True, key=key)
        taken = 0
        for frame in _frames(rng, 600, key=None):
            data = frame if rng.random() < 0.7 else _damage(rng, frame)
            if rng.random() < 0.1:
                data = data + frame  # two frames in one datagram
            cls = rng.choice(LOCKSTEP_MESSAGES)
            values = ours.values(data, cls.id)
            if values is None:
                _feed(ours, ref, data)  # parse() on both: the same messages, the same counts
                continue
            taken += 1
            (msg,) = ref.parse(data)
            assert msg.get_msgId() == cls.id
            wire = [getattr(msg, f"_{name}_raw", getattr(msg, name)) for name in cls.ordered_fieldnames]
            raw = [v.rstrip(b"\0") if isinstance(v, bytes) else v for v in values]  # as the struct gives them
            assert _same(raw, [v for w in wire for v in (w if isinstance(w, list) else [w])])
            _assert_same_parsers(ours, ref)
        if key is not None:
            assert taken == 0
        else:
            assert taken > 40, taken  # a quarter of the intact frames are of the type asked for
