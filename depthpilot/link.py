"""MAVLink endpoints: an encoder and a :class:`~depthpilot.frames.FrameParser` over a transport.

A :class:`Transport` moves bytes (one datagram, or a chunk of a stream); :class:`MavEndpoint`
turns messages into frames and frames into messages, counting (never raising on) bad input.
:func:`open_endpoint` opens a transport from a mavutil connection string (``udpin:``,
``udpout:``, ``tcp:``, ``tcpin:``; mavutil is used for its sockets only, never for its dialect
or parser). Tests and the fuzz harness inject a :class:`MemoryTransport`, so they run the very
endpoint and dispatch code the processes run.
"""

from __future__ import annotations

import collections
import contextlib
import select
import socket
import time
from collections.abc import Iterator
from typing import Any, Protocol

from pymavlink import mavutil

from depthpilot.dialect import encoder, mavlink
from depthpilot.frames import FrameParser

RECV_BUFFER_BYTES = 4 * 1024 * 1024
"""UDP receive buffer: bursts of telemetry in fast lockstep outrun the default ~200 kB."""


class LinkError(OSError):
    """A connection string could not be opened."""


class Transport(Protocol):
    """Bytes in and out of one link."""

    datagrams: bool
    """True if each :meth:`recv` returns one whole datagram (UDP, Zenoh), False for a stream."""

    def send(self, data: bytes | bytearray) -> None:
        """Send one frame (errors of a vanished peer are swallowed by the transport)."""

    def write(self, data: bytes | bytearray) -> None:
        """The same as :meth:`send` (the file interface pymavlink's encoder writes to)."""

    def recv(self) -> bytes | None:
        """The next datagram or stream chunk available now, None if there is none."""

    def wait(self, timeout_s: float, *, spin_s: float = 0.0) -> bool:
        """Block until data may be readable or ``timeout_s`` passes (busy-poll ``spin_s`` first)."""

    def close(self) -> None:
        """Release the socket."""


def wait_readable(fd: int, timeout_s: float, spin_s: float = 0.0) -> bool:
    """select() on ``fd``; with ``spin_s`` > 0, poll without sleeping for up to ``spin_s`` first.

    In lockstep the answer usually comes within ~100 us, and a sleeping receiver costs a wake-up
    of 40-90 us each way on this class of VM (docs/benchmarks.md), which bounds the speed.
    """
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


class MavutilTransport:
    """The socket of a mavutil connection (UDP in/out, TCP client/server)."""

    def __init__(self, url: str) -> None:
        try:
            self.conn = mavutil.mavlink_connection(url, udp_timeout=1, autoreconnect=True)
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open {url}: {exc}") from exc
        self.url = url
        self.datagrams = isinstance(self.conn, mavutil.mavudp)
        if self.datagrams:
            with contextlib.suppress(OSError):
                self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)

    def fileno(self) -> int:
        return int(self.conn.fd) if self.conn.fd is not None else int(self.conn.port.fileno())

    def send(self, data: bytes | bytearray) -> None:
        try:  # noqa: SIM105 (try/except, not contextlib.suppress: the lockstep critical path)
            self.conn.write(data)
        except OSError:
            pass

    write = send
    """File interface, so an encoder writes frames straight to the socket."""

    def recv(self) -> bytes | None:
        try:
            data = self.conn.recv()
        except OSError:
            return None
        return data or None

    def wait(self, timeout_s: float, *, spin_s: float = 0.0) -> bool:
        return wait_readable(self.fileno(), timeout_s, spin_s)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()


class MemoryTransport:
    """An in-process datagram link: :meth:`inject` queues what the endpoint will receive, and
    what the endpoint sends is kept in :attr:`sent` (the last ``keep`` frames; 0 keeps none)."""

    datagrams = True

    def __init__(self, *, keep: int = 0) -> None:
        self.inbox: collections.deque[bytes] = collections.deque()
        self.sent: collections.deque[bytes] = collections.deque(maxlen=keep or None)
        self.keep = keep

    def inject(self, data: bytes) -> None:
        self.inbox.append(bytes(data))

    def send(self, data: bytes | bytearray) -> None:
        if self.keep:
            self.sent.append(bytes(data))

    write = send

    def recv(self) -> bytes | None:
        return self.inbox.popleft() if self.inbox else None

    def wait(self, timeout_s: float, *, spin_s: float = 0.0) -> bool:
        return bool(self.inbox)

    def close(self) -> None:
        self.inbox.clear()


class MavEndpoint:
    """One MAVLink link: :meth:`send` messages, :meth:`poll` the valid ones received.

    With ``signing_key`` it signs what it sends and accepts only correctly signed frames
    (:mod:`depthpilot.signing`).
    """

    def __init__(self, transport: Transport, *, sysid: int, compid: int,
                 signing_key: bytes | None = None) -> None:
        self.transport = transport
        self.mav: mavlink.MAVLink = encoder(sysid, compid, file=transport)
        self.parser = FrameParser(encoder(sysid, compid), datagrams=transport.datagrams)
        self._pending: collections.deque[Any] = collections.deque()
        if signing_key is not None:
            from depthpilot.signing import enable_signing

            enable_signing(self.mav, signing_key)
            enable_signing(self.parser.mav, signing_key)

    @property
    def bad_frames(self) -> int:
        """Garbage, truncated, bad-CRC, unknown and refused frames received."""
        return self.parser.bad_frames

    @property
    def frames_in(self) -> int:
        return self.parser.frames_in

    @property
    def signing_rejects(self) -> int:
        """Frames refused for a missing or bad signature (0 without a key)."""
        return int(self.parser.mav.signing.reject_count)

    def send(self, msg: Any) -> None:
        """Encode ``msg`` with this link's ids and sequence number, and send it."""
        self.mav.send(msg)

    def wait(self, timeout_s: float, *, spin_s: float = 0.0) -> bool:
        return self.transport.wait(timeout_s, spin_s=spin_s)

    def poll(self) -> Iterator[Any]:
        """Yield every complete, valid message available now; count and drop the rest.

        The caller may stop early (a time budget): what was parsed and not yet yielded stays
        queued for the next call, nothing is lost.
        """
        pending = self._pending
        parse = self.parser.parse
        recv = self.transport.recv
        while True:
            while pending:
                yield pending.popleft()
            data = recv()
            if data is None:
                return
            pending.extend(parse(data))

    def close(self) -> None:
        self.transport.close()


def open_endpoint(url: str, *, sysid: int, compid: int, signing_key: bytes | None = None) -> MavEndpoint:
    """A :class:`MavEndpoint` on the socket of mavutil connection string ``url``."""
    return MavEndpoint(MavutilTransport(url), sysid=sysid, compid=compid, signing_key=signing_key)
