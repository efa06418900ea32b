"""Telemetry logs in the standard tlog format (what MAVProxy writes and mavlogdump.py reads).

A tlog is a sequence of records: an 8-byte big-endian uint64 of the receive time in
microseconds since the Unix epoch, then one raw MAVLink frame. Frames are written exactly as
received. Frames lost in transit are counted from MAVLink sequence numbers, per sender, read
straight from the frame header (no decoding on the hot path).
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

_TS = struct.Struct(">Q")
MAGIC_V2, MAGIC_V1 = 0xFD, 0xFE


@dataclass
class SequenceCounter:
    """Frames and sequence gaps per (sysid, compid)."""

    frames: int = 0
    lost: int = 0
    bad: int = 0
    _last: dict[tuple[int, int], int] = field(default_factory=dict)

    def add(self, frame: bytes) -> None:
        if len(frame) >= 8 and frame[0] == MAGIC_V2:
            seq, src = frame[4], (frame[5], frame[6])
        elif len(frame) >= 6 and frame[0] == MAGIC_V1:
            seq, src = frame[2], (frame[3], frame[4])
        else:
            self.bad += 1
            return
        self.frames += 1
        last = self._last.get(src)
        if last is not None:
            self.lost += (seq - last - 1) % 256
        self._last[src] = seq


class TlogWriter:
    """Appends timestamped frames; flushes at most every ``flush_s`` so a crash loses little."""

    def __init__(self, path: Path, *, flush_s: float = 0.05) -> None:
        self.path = path
        self._fh: BinaryIO = path.open("wb")
        self.flush_s = flush_s
        self._last_flush = time.monotonic()
        self.counter = SequenceCounter()

    def write(self, frame: bytes, time_us: int | None = None) -> None:
        stamp = time.time_ns() // 1000 if time_us is None else time_us
        self._fh.write(_TS.pack(stamp) + frame)
        self.counter.add(frame)
        now = time.monotonic()
        if now - self._last_flush >= self.flush_s:
            self._fh.flush()
            self._last_flush = now

    def close(self) -> None:
        self._fh.flush()
        self._fh.close()
