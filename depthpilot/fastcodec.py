"""Precompiled MAVLink 2 framing for the messages of the lockstep link: pymavlink's bytes and
messages, at a third of the cost.

pymavlink's codec is pure Python: packing one HIL message costs 4-9 us and parsing one 11-13 us
(``parse_buffer`` feeds a byte buffer through a general state machine, then ``decode`` slices,
copies and re-orders), and a lockstep exchange packs and parses two of them plus, every other
exchange, the two ground-truth messages: ~60 us of the ~150 us an exchange took
(docs/benchmarks.md). Here each message type gets its ``struct.Struct`` (pymavlink's own), its
header and CRC-extra byte prepared once, and fastcrc's X.25 (the CRC pymavlink uses):

- :class:`FrameEncoder` packs and sends one type for one pymavlink ``MAVLink`` object, with the
  same bytes as ``mav.send(msg)`` (MAVLink 2 trailing-zero truncation, sequence number, and the
  signature when signing is on) and the same effect on the object (``seq``, ``total_*``,
  ``signing.timestamp``);
- :class:`FrameDecoder` turns whole frames of the types it knows into the pymavlink message
  objects ``decode`` makes (fields, header, CRC, ``_msgbuf``, signature flags), checking the CRC
  and, on a signing parser, the signature with the parser's own ``check_signature``. Anything
  else (another type, a MAVLink 1 frame, a bad CRC or signature, a partial frame, garbage) is
  left to pymavlink, from that byte on, so it is parsed, counted and refused exactly as before.

``tests/test_fastcodec.py`` checks both bit for bit against pymavlink over randomized messages
(signed and unsigned) and damaged input. pymavlink stays the codec of every other message.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Callable, Iterable
from typing import Any

from fastcrc import crc16

from depthpilot.dialect import mavlink

_MAGIC_V2 = 0xFD
_HEADER_AFTER_MAGIC = struct.Struct("<BBBBBBHB")
"""len, incompat_flags, compat_flags, seq, sysid, compid, msgid low 16 bits, msgid high 8 bits."""
_SIGN_HEAD = struct.Struct("<BQ")
_SIGNATURE_LEN = 13
_V2_MIN_FRAME = 12
"""Header and CRC of a MAVLink 2 frame (pymavlink's ``expected_length`` after parsing one)."""
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_X25_INIT = 0xFFFF
_mcrf4xx = crc16.mcrf4xx


class FrameEncoder:
    """Sends one message type through ``mav`` (its ids, sequence, signing and ``file``).

    :meth:`send` takes the payload fields in wire order, the order of the type's
    ``unpacker`` struct (pymavlink's ``ordered_fieldnames``, arrays flattened), e.g.
    HIL_ACTUATOR_CONTROLS: ``time_usec, flags, controls[0..15], mode``.
    """

    def __init__(self, mav: mavlink.MAVLink, msg_class: type[mavlink.MAVLink_message]) -> None:
        if mav.send_callback is not None:
            raise ValueError("FrameEncoder does not call pymavlink send callbacks")
        self.mav = mav
        self.msg_class = msg_class
        self._pack = msg_class.unpacker.pack
        self._msgid_low, self._msgid_high = msg_class.id & 0xFFFF, msg_class.id >> 16
        self._crc_extra = bytes([msg_class.crc_extra])

    def send(self, *values: Any) -> None:
        """Pack and write one message: the frame ``mav.send(msg)`` would write, with the same
        effect on ``mav`` (sequence number, counters, signing timestamp)."""
        mav = self.mav
        payload = self._pack(*values).rstrip(b"\0") or b"\0"  # MAVLink 2: trailing zeros go, one stays
        signing = mav.signing
        signed = signing.sign_outgoing
        head = _HEADER_AFTER_MAGIC.pack(len(payload), _SIGNED if signed else 0, 0, mav.seq, mav.srcSystem,
                                        mav.srcComponent, self._msgid_low, self._msgid_high)
        crc = _mcrf4xx(self._crc_extra, _mcrf4xx(payload, _mcrf4xx(head, _X25_INIT)))
        frame = b"\xfd" + head + payload + crc.to_bytes(2, "little")
        if signed:
            frame += _SIGN_HEAD.pack(signing.link_id, signing.timestamp)[:7]
            frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
            signing.timestamp += 1
        mav.file.write(frame)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(frame)


def _builder(msg_class: type[mavlink.MAVLink_message]) -> Callable[[tuple[Any, ...]], Any]:
    """``unpacked struct tuple -> message object``: the fields re-ordered as pymavlink's ``decode``
    re-orders them (field order, arrays as lists, strings stripped of trailing NULs), then the
    type's own constructor (which also sets derived attributes, e.g. a string's ``_<name>_raw``)."""
    orders, lengths = list(msg_class.orders), list(msg_class.lengths)
    zero = msg_class.unpacker.unpack(bytes(msg_class.unpacker.size))
    strings = {i for i, value in enumerate(zero) if isinstance(value, bytes)}
    if sum(lengths) == len(lengths):  # no arrays: one tuple item per field
        if orders == list(range(len(orders))) and not strings:
            return lambda t: msg_class(*t)
        picks: list[tuple[int | slice, bool]] = [(order, order in strings) for order in orders]
    else:
        picks = []
        for order in orders:
            tip, length = sum(lengths[:order]), lengths[order]
            picks.append((tip, True) if tip in strings else (tip, False) if length == 1
                         else (slice(tip, tip + length), False))

    def build(t: tuple[Any, ...]) -> Any:
        args: list[Any] = []
        for pick, is_string in picks:
            if is_string:
                args.append(t[pick].rstrip(b"\x00"))  # type: ignore[index,union-attr]
            elif isinstance(pick, slice):
                args.append(list(t[pick]))
            else:
                args.append(t[pick])
        return msg_class(*args)

    return build


class _Spec:
    """What decoding one message type needs, prepared once."""

    __slots__ = ("build", "crc_extra", "msgid", "size", "unpack", "unpack_from")

    def __init__(self, msg_class: type[mavlink.MAVLink_message]) -> None:
        self.msgid = msg_class.id
        self.crc_extra = bytes([msg_class.crc_extra])
        self.size = msg_class.unpacker.size
        self.unpack = msg_class.unpacker.unpack
        self.unpack_from = msg_class.unpacker.unpack_from
        self.build = _builder(msg_class)


class FrameDecoder:
    """Decodes whole MAVLink 2 frames of ``msg_classes``; see :meth:`take`."""

    def __init__(self, msg_classes: Iterable[type[mavlink.MAVLink_message]]) -> None:
        self._specs = {cls.id: _Spec(cls) for cls in msg_classes}

    def values(self, data: bytes | bytearray, mav: mavlink.MAVLink,
               msgid: int) -> tuple[Any, ...] | None:
        """The payload fields (wire order, as the type's struct unpacks them) if ``data`` is
        exactly one whole, valid, unsigned MAVLink 2 frame of ``msgid`` and ``mav`` verifies no
        signatures; else None and nothing changed. No message object is built (the lockstep's
        own message, read where only its fields are used); ``mav``'s receive counters are kept
        as :meth:`take` keeps them. The caller counts the frame's sequence number."""
        n = len(data)
        if (n < _V2_MIN_FRAME or data[0] != _MAGIC_V2 or data[2] or data[1] + _V2_MIN_FRAME != n
                or (data[7] | data[8] << 8 | data[9] << 16) != msgid):
            return None
        spec = self._specs.get(msgid)
        if (spec is None or mav.signing.secret_key is not None or mav.callback is not None
                or mavlink.MAVLINK_IGNORE_CRC):
            return None
        crc_at = n - 2
        crc = data[crc_at] | data[crc_at + 1] << 8
        if _mcrf4xx(spec.crc_extra, _mcrf4xx(data[1:crc_at], _X25_INIT)) != crc:
            return None
        plen = n - _V2_MIN_FRAME
        values = (spec.unpack_from(data, 10) if plen >= spec.size
                  else spec.unpack(bytes(data[10:crc_at]) + bytes(spec.size - plen)))
        mav.total_packets_received += 1
        mav.total_bytes_received += n
        mav.expected_length = _V2_MIN_FRAME
        return values  # type: ignore[no-any-return]

    def take(self, data: bytes | bytearray, mav: mavlink.MAVLink) -> tuple[list[Any], int]:
        """The messages of the valid known frames at the start of ``data``, and where they end.

        Stops at the first byte that is not the start of such a frame; the caller hands the rest
        (from the returned offset) to pymavlink. ``mav`` is the parsing pymavlink object: its
        signing state is used and its receive counters are kept as ``parse_buffer`` keeps them.
        """
        out: list[Any] = []
        if mav.callback is not None or mavlink.MAVLINK_IGNORE_CRC:
            return out, 0
        specs, n, o = self._specs, len(data), 0
        signing = mav.signing
        while n - o >= _V2_MIN_FRAME and data[o] == _MAGIC_V2:
            plen, incompat = data[o + 1], data[o + 2]
            spec = specs.get(data[o + 7] | data[o + 8] << 8 | data[o + 9] << 16)
            if spec is None or incompat & ~_SIGNED:
                break
            sig_len = _SIGNATURE_LEN if incompat else 0
            crc_at = o + 10 + plen
            end = crc_at + 2 + sig_len
            if end > n:
                break
            crc = data[crc_at] | data[crc_at + 1] << 8
            if _mcrf4xx(spec.crc_extra, _mcrf4xx(data[o + 1:crc_at], _X25_INIT)) != crc:
                break
            frame = bytearray(data) if o == 0 and end == n else bytearray(data[o:end])
            sig_ok = False
            if signing.secret_key is not None:
                # Only a correctly signed frame is taken here; pymavlink refuses (and counts) the rest.
                if not sig_len or not mav.check_signature(frame, data[o + 5], data[o + 6]):
                    break
                sig_ok = True
                signing.goodsig_count += 1
            if sig_len:
                signing.sig_count += 1
            if plen >= spec.size:
                values = spec.unpack_from(frame, 10)
            else:  # MAVLink 2 truncation undone: the missing trailing bytes are zeros
                values = spec.unpack(bytes(frame[10:10 + plen]) + bytes(spec.size - plen))
            msg = spec.build(values)  # then what decode sets after constructing it:
            msg._signed = sig_ok
            if sig_ok:
                msg._link_id = frame[-13]
            msg._msgbuf = frame
            msg._payload = frame[6:len(frame) - 2 - sig_len]  # sic: pymavlink's decode slices from 6
            msg._crc = crc
            msg._header = mavlink.MAVLink_header(spec.msgid, incompat, data[o + 3], plen, data[o + 4],
                                                 data[o + 5], data[o + 6])
            mav.total_packets_received += 1
            mav.total_bytes_received += end - o
            out.append(msg)
            o = end
        if out:
            mav.expected_length = _V2_MIN_FRAME  # as pymavlink leaves it after a MAVLink 2 frame
        return out, o


__all__ = ["FrameDecoder", "FrameEncoder"]
