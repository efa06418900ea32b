"""Telemetry logs in the standard tlog format (what MAVProxy writes and mavlogdump.py reads).

A tlog is a sequence of records: an 8-byte big-endian uint64 of the receive time in
microseconds since the Unix epoch, then one raw MAVLink frame. Frames are written exactly as
received. Frames lost in transit are counted from MAVLink sequence numbers, per sender, read
straight from the frame header (no decoding on the hot path).
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import BinaryIO

from depthpilot.frames import SequenceCounter

_TS = struct.Struct(">Q")
_NS_PER_US = 1000


class TlogWriter:
    """Appends timestamped frames; flushes at most every ``flush_s`` so a crash loses little."""

    def __init__(self, path: Path, *, flush_s: float = 0.05) -> None:
        self.path = path
        self._fh: BinaryIO = path.open("wb")
        self.flush_s = flush_s
        self._last_flush = time.monotonic()
        self.counter = SequenceCounter()
        self.bad = 0
        """Records whose bytes are not a MAVLink frame (written anyway, as received)."""

    def write(self, frame: bytes, time_us: int | None = None) -> None:
        """Append ``frame`` stamped ``time_us`` (us since the epoch; default: now)."""
        stamp = time.time_ns() // _NS_PER_US if time_us is None else time_us
        self._fh.write(_TS.pack(stamp) + frame)
        if not self.counter.add_frame(frame):
            self.bad += 1
        now = time.monotonic()
        if now - self._last_flush >= self.flush_s:
            self._fh.flush()
            self._last_flush = now

    def close(self) -> None:
        self._fh.flush()
        self._fh.close()
