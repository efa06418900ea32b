"""Raw MAVLink frames: header fields without decoding, sequence-gap counting, a robust parser.

One :class:`FrameParser` serves every link (UDP, TCP, Zenoh, the fuzz harness). In datagram mode
each datagram (or Zenoh sample) is parsed on its own and whatever is left of it (a truncated
frame) is dropped, so garbage can never merge with, and corrupt, the next one; in stream mode
(TCP) bytes accumulate across calls. Garbage, bad CRCs, unknown ids and refused signatures are
counted, never raised.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

from depthpilot.dialect import encoder, mavlink
from depthpilot.fastcodec import FrameDecoder
from depthpilot.wire import LOCKSTEP_MESSAGES

MAGIC_V2, MAGIC_V1 = 0xFD, 0xFE
"""First byte of a MAVLink 2 / MAVLink 1 frame."""
HEADER_V2, HEADER_V1 = 10, 6
"""Header bytes (magic included) before the payload."""
CRC_LEN = 2
SIGNATURE_LEN = 13
"""Bytes appended to a signed MAVLink 2 frame."""
INCOMPAT_SIGNED = 0x01
"""MAVLink 2 incompat_flags bit: the frame carries a signature."""


class FrameHeader(NamedTuple):
    """What a frame's header says: sender, sequence number and message id."""

    sysid: int
    compid: int
    seq: int
    msgid: int


def frame_header(frame: bytes | bytearray | memoryview) -> FrameHeader | None:
    """Header fields of a raw MAVLink 2 or 1 frame (no CRC check), or None if it is not one."""
    if len(frame) >= HEADER_V2 and frame[0] == MAGIC_V2:
        return FrameHeader(frame[5], frame[6], frame[4], frame[7] | frame[8] << 8 | frame[9] << 16)
    if len(frame) >= HEADER_V1 and frame[0] == MAGIC_V1:
        return FrameHeader(frame[3], frame[4], frame[2], frame[5])
    return None


@dataclass
class SequenceCounter:
    """Frames and MAVLink sequence gaps per sender (sysid, compid).

    A gap of k between consecutive sequence numbers (mod 256) counts k - 1 lost frames.
    """

    frames: int = 0
    lost: int = 0
    _last: dict[tuple[int, int], int] = field(default_factory=dict)
    lost_by_sender: dict[tuple[int, int], int] = field(default_factory=dict)

    def add(self, sysid: int, compid: int, seq: int) -> int:
        """Count one frame; returns the frames lost just before it."""
        self.frames += 1
        sender = (sysid, compid)
        last = self._last.get(sender)
        self._last[sender] = seq
        if last is None:
            return 0
        gap = (seq - last - 1) % 256
        if gap:
            self.lost += gap
            self.lost_by_sender[sender] = self.lost_by_sender.get(sender, 0) + gap
        return gap

    def add_frame(self, frame: bytes | bytearray | memoryview) -> bool:
        """Count a raw frame by its header; False (nothing counted) if it is not a frame."""
        header = frame_header(frame)
        if header is None:
            return False
        self.add(header.sysid, header.compid, header.seq)
        return True


class FrameParser:
    """MAVLink 2 parser of one link: decoded messages out, bad input counted.

    ``mav`` is the pymavlink object that decodes (and, with signing enabled on it, verifies);
    ``datagrams`` selects datagram or stream mode (module docstring). Whole frames of the lockstep
    messages are decoded by :class:`~depthpilot.fastcodec.FrameDecoder` (the same messages,
    counters and refusals, ~3x faster); ``fast=False`` leaves everything to pymavlink.
    """

    def __init__(self, mav: mavlink.MAVLink | None = None, *, datagrams: bool = True,
                 fast: bool = True) -> None:
        self.mav = mav if mav is not None else encoder(0, 0)
        self.mav.robust_parsing = True
        self.datagrams = datagrams
        self._fast = FrameDecoder(LOCKSTEP_MESSAGES) if fast else None
        self.bad_frames = 0
        self.counter = SequenceCounter()

    @property
    def frames_in(self) -> int:
        """Valid messages received."""
        return self.counter.frames

    @property
    def lost_frames(self) -> int:
        """Frames missing from the senders' sequence numbers."""
        return self.counter.lost

    def _reset_buffer(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = 8

    def values(self, data: bytes | bytearray, msgid: int) -> tuple[Any, ...] | None:
        """The wire-order payload fields of ``data`` if it is one whole valid unsigned frame of
        lockstep message ``msgid`` (:meth:`FrameDecoder.values
        <depthpilot.fastcodec.FrameDecoder.values>`), counted as :meth:`parse` counts it; else
        None, nothing counted (hand ``data`` to :meth:`parse`)."""
        if self._fast is None or self.mav.buf_index != len(self.mav.buf):
            return None
        values = self._fast.values(data, self.mav, msgid)
        if values is not None:
            self.counter.add(data[5], data[6], data[4])
        return values

    def parse(self, data: bytes | bytearray) -> list[Any]:
        """Messages in ``data`` (one datagram, or the next stream chunk), valid ones only."""
        mav = self.mav
        msgs: list[Any] = []
        if self._fast is not None and mav.buf_index == len(mav.buf):  # nothing pending in pymavlink
            msgs, used = self._fast.take(data, mav)
            if used == len(data):  # the lockstep case: whole, valid frames only
                add = self.counter.add
                for msg in msgs:
                    header = msg._header
                    add(header.srcSystem, header.srcComponent, header.seq)
                return msgs
            if used:
                data = data[used:]
        if data:
            try:
                msgs += mav.parse_buffer(data) or []
            except Exception:  # pymavlink raises assorted errors on garbage
                self.bad_frames += 1
                self._reset_buffer()
            if self.datagrams and mav.buf_len() > 0:
                self.bad_frames += 1  # a truncated frame at the end of the datagram
                self._reset_buffer()
        good = []
        counter = self.counter
        for msg in msgs:
            if msg._type == "BAD_DATA" or msg._header.msgId < 0:
                self.bad_frames += 1
                continue
            header = msg._header
            counter.add(header.srcSystem, header.srcComponent, header.seq)
            good.append(msg)
        return good
