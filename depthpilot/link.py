"""MAVLink endpoints on mavutil connection strings, with counted (never raised) bad input.

Wraps :func:`pymavlink.mavutil.mavlink_connection` for both processes: MAVLink 2, the
``common`` dialect, robust parsing. Garbage, truncated, bad-CRC and unknown frames come back from
pymavlink as ``BAD_DATA`` / unknown messages; :meth:`MavEndpoint.poll` counts and drops them.
"""

from __future__ import annotations

import os
import select
import socket
import time
from collections.abc import Iterator
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import contextlib

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from depthpilot.wire import MAVLINK_DIALECT


class LinkError(OSError):
    """A connection string could not be opened."""


class MavEndpoint:
    """One MAVLink connection: send messages, poll received ones."""

    def __init__(self, url: str, *, sysid: int, compid: int, signing_key: bytes | None = None) -> None:
        try:
            self.conn = mavutil.mavlink_connection(
                url, source_system=sysid, source_component=compid, dialect=MAVLINK_DIALECT,
                robust_parsing=True, udp_timeout=1, autoreconnect=True)
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open {url}: {exc}") from exc
        self.conn.WIRE_PROTOCOL_VERSION = "2.0"
        self.mav: mavlink.MAVLink = self.conn.mav
        self.mav.robust_parsing = True
        self.url = url
        if signing_key is not None:
            from depthpilot.signing import enable_signing

            enable_signing(self.mav, signing_key)
        self._datagrams = isinstance(self.conn, mavutil.mavudp)
        if self._datagrams:
            # Bursts of telemetry in fast lockstep outrun the default ~200 kB buffer.
            with contextlib.suppress(OSError):
                self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
        self.bad_frames = 0
        self.frames_in = 0

    @property
    def signing_rejects(self) -> int:
        """Frames refused for a missing or bad signature (0 without a key)."""
        return int(self.mav.signing.reject_count)

    def fileno(self) -> int:
        return int(self.conn.fd) if self.conn.fd is not None else self.conn.port.fileno()

    def send(self, msg: Any) -> None:
        """Encode and send one message (errors of a vanished peer are ignored by mavutil)."""
        with contextlib.suppress(OSError):
            self.conn.mav.send(msg)

    def wait(self, timeout_s: float, *, spin_s: float = 0.0) -> bool:
        """Block until data may be readable (or ``timeout_s`` passes).

        With ``spin_s`` > 0 it first polls without sleeping for up to ``spin_s``: in lockstep the
        answer usually comes within ~100 us, and a sleeping receiver costs a wake-up of 40-90 us
        each way on this class of VM (docs/benchmarks.md), which bounds the simulation speed.
        """
        fd = self.fileno()
        try:
            if spin_s > 0.0:
                end = time.perf_counter() + min(spin_s, timeout_s)
                while True:
                    if select.select([fd], [], [], 0.0)[0]:
                        return True
                    if time.perf_counter() >= end:
                        break
                timeout_s -= spin_s
            readable, _, _ = select.select([fd], [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            return False
        return bool(readable)

    def poll(self) -> Iterator[Any]:
        """Yield every complete, valid message available now; count and drop the rest.

        On UDP each datagram is parsed on its own and whatever is left of it (a truncated
        frame) is discarded, so garbage can never merge with, and corrupt, the next datagram.
        """
        if self._datagrams:
            yield from self._poll_datagrams()
            return
        while True:
            try:
                msg = self.conn.recv_msg()
            except Exception:  # pymavlink raises assorted errors on garbage
                self.bad_frames += 1
                return
            if msg is None:
                return
            if self._accept(msg):
                yield msg

    def _accept(self, msg: Any) -> bool:
        if msg.get_type() == "BAD_DATA" or msg.get_msgId() < 0:
            self.bad_frames += 1
            return False
        self.frames_in += 1
        return True

    def _poll_datagrams(self) -> Iterator[Any]:
        mav = self.mav
        while True:
            try:
                data = self.conn.recv()
            except OSError:
                return
            if not data:
                return
            try:
                msgs = mav.parse_buffer(data) or []
            except Exception:  # pymavlink raises assorted errors on garbage
                self.bad_frames += 1
                msgs = []
            if mav.buf_len() > 0:
                self.bad_frames += 1  # a truncated frame at the end of the datagram
                mav.buf = bytearray()
                mav.buf_index = 0
                mav.expected_length = 8
            for msg in msgs:
                if self._accept(msg):
                    # mavutil's post_message bookkeeping (per-type caches, seq statistics) is
                    # skipped: nothing here uses it, and it costs ~3 us a message in lockstep.
                    yield msg

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()
