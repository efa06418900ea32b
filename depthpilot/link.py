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
import errno
import os
import select
import socket
import stat
import time
from collections.abc import Iterator
from typing import Any, Protocol

from pymavlink import mavutil

from depthpilot.dialect import encoder, mavlink
from depthpilot.fastcodec import FrameEncoder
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


def spin_then_wait(poller: select.poll, fd: int, timeout_s: float, spin_s: float) -> bool:
    """:func:`wait_readable` with the busy-poll done by ``poller`` (registered on ``fd``): a
    ``poll(0)`` is about half a ``select`` on this class of VM, and spinning is what lockstep does."""
    if spin_s > 0.0:
        poll = poller.poll
        end = time.perf_counter() + min(spin_s, timeout_s)
        while True:
            if poll(0):
                return True
            if time.perf_counter() >= end:
                break
        timeout_s -= spin_s
    return wait_readable(fd, timeout_s)


class MavutilTransport:
    """The socket of a mavutil connection (UDP in/out, TCP client/server).

    On a UDP link (not broadcast) the lockstep hot path calls the socket itself with mavutil's
    bookkeeping, which costs ~1-3 us less per datagram than going through mavutil: a receive
    records the sender as mavutil does (``udpin`` answers every peer it heard from), and a send
    with one peer known goes straight to it (with several, mavutil's ``write`` chooses). A read
    tries ``recvfrom`` first: an empty socket costs an exception (~2 us), but that read comes
    after the datagram was handled, off the lockstep's critical path, where a ``poll`` first
    would cost a system call on it.
    """

    def __init__(self, url: str) -> None:
        try:
            self.conn = mavutil.mavlink_connection(url, udp_timeout=1, autoreconnect=True)
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open {url}: {exc}") from exc
        self.url = url
        self.datagrams = isinstance(self.conn, mavutil.mavudp)
        self._poller = select.poll()
        if self.datagrams:
            self._poller.register(self.fileno(), select.POLLIN)
            with contextlib.suppress(OSError):
                self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
            if not self.conn.broadcast:
                self._sock = self.conn.port
                if self.conn.udp_server:
                    self.send = self.write = self._send_udpin  # type: ignore[method-assign]
                    self.recv = self._recv_udpin  # type: ignore[method-assign]
                else:
                    host, port = self.conn.destination_addr
                    try:
                        self._destination = (socket.gethostbyname(host), port)
                    except OSError as exc:
                        raise LinkError(f"cannot open {url}: {exc}") from exc
                    self.conn.destination_addr = self._destination
                    self.conn.resolved_destination_addr = self._destination[0]
                    self.send = self.write = self._send_udpout  # type: ignore[method-assign]
                    self.recv = self._recv_udpout  # type: ignore[method-assign]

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

    def _send_udpin(self, data: bytes | bytearray) -> None:
        clients = self.conn.clients
        if len(clients) != 1:
            self.send_via_mavutil(data)  # none yet (nothing to do), or several: mavutil's choice
            return
        for address in clients:
            try:  # noqa: SIM105
                self._sock.sendto(data, address)
            except OSError:
                pass

    def _recv_udpin(self) -> bytes | None:
        try:
            data, address = self._sock.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
        except OSError:  # BlockingIOError when empty: after the datagram, off the critical path
            return None
        conn = self.conn
        conn.clients.add(address)
        conn.clients_last_alive[address] = time.time()
        return data or None

    def _send_udpout(self, data: bytes | bytearray) -> None:
        try:  # noqa: SIM105
            self._sock.sendto(data, self._destination)
        except OSError:
            pass

    def _recv_udpout(self) -> bytes | None:
        try:
            data = self._sock.recv(mavutil.UDP_MAX_PACKET_LEN)
        except OSError:
            return None
        return data or None

    def send_via_mavutil(self, data: bytes | bytearray) -> None:
        """:meth:`send` through mavutil's ``write`` (its peer selection and bookkeeping)."""
        try:  # noqa: SIM105
            self.conn.write(data)
        except OSError:
            pass

    def wait(self, timeout_s: float, *, spin_s: float = 0.0) -> bool:
        if not self.datagrams:  # a TCP link may reconnect on another descriptor
            return wait_readable(self.fileno(), timeout_s, spin_s)
        return spin_then_wait(self._poller, self.fileno(), timeout_s, spin_s)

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

    def frame_encoder(self, msg_class: type[mavlink.MAVLink_message]) -> FrameEncoder:
        """A precompiled sender of one message type on this link (the lockstep hot path): the
        same frames as :meth:`send`, sharing this link's sequence numbers and signing."""
        return FrameEncoder(self.mav, msg_class)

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

    def next_item(self, msgid: int) -> tuple[Any, ...] | Any | None:
        """The next thing received, for a loop that reads one message type on its hot path: the
        wire-order fields (a tuple) of a datagram that is exactly one valid frame of ``msgid``
        (no message object built: :meth:`FrameParser.values`), else the next valid message (as
        :meth:`poll` yields them), or None when nothing is waiting. Shares :meth:`poll`'s queue."""
        pending = self._pending
        while True:
            if pending:
                return pending.popleft()
            data = self.transport.recv()
            if data is None:
                return None
            values = self.parser.values(data, msgid)
            if values is not None:
                return values
            pending.extend(self.parser.parse(data))

    def close(self) -> None:
        self.transport.close()


UNIX_SCHEMES = ("unixin:", "unixout:")


class UnixDatagramTransport:
    """A Unix datagram socket: the simulator link when both processes share a host.

    ``unixin:PATH`` binds PATH and answers the peers it heard from (as mavutil's ``udpin``
    does: one peer, or every peer heard within the last second); ``unixout:PATH`` sends to PATH
    from an address of its own in Linux's abstract namespace, so the answers come back. The
    kernel path of a datagram is shorter than loopback UDP's (no IP stack, no softirq), which
    the lockstep pays twice per exchange (docs/benchmarks.md). A stale PATH left by a process
    that died is replaced; a PATH some live process is bound to is refused.
    """

    datagrams = True
    PEER_TIMEOUT_S = 1.0

    def __init__(self, url: str) -> None:
        scheme, _, path = url.partition(":")
        if not path:
            raise LinkError(f"cannot open {url}: no socket path")
        self.url = url
        self._server = scheme == "unixin"
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            if self._server:
                self._bind_server(path)
            else:
                self._sock.bind("")  # autobind: an abstract address the server can answer
                self._destination = path
            self._sock.setblocking(False)
            with contextlib.suppress(OSError):
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
        except OSError as exc:
            self._sock.close()
            raise LinkError(f"cannot open {url}: {exc.strerror or exc}") from exc
        self._path = path if self._server else None
        self._poller = select.poll()
        self._poller.register(self._sock.fileno(), select.POLLIN)
        self.peers: dict[Any, float] = {}
        """Server: peer address -> when it was last heard (monotonic s)."""

    def _bind_server(self, path: str) -> None:
        try:
            self._sock.bind(path)
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE:
                raise
            # Replaced only if it is a socket file nobody is bound to (what a killed autopilot
            # leaves): any other file, and a socket someone serves (datagram or stream), is refused.
            if not stat.S_ISSOCK(os.lstat(path).st_mode):
                raise OSError(errno.EEXIST, f"{path} exists and is not a socket") from None
            probe = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            try:
                probe.connect(path)
            except OSError as refused:
                if refused.errno != errno.ECONNREFUSED:
                    raise exc from None  # e.g. EPROTOTYPE: a live stream socket
                os.unlink(path)
                self._sock.bind(path)
            else:
                raise
            finally:
                probe.close()

    def fileno(self) -> int:
        return self._sock.fileno()

    def send(self, data: bytes | bytearray) -> None:
        sock = self._sock
        if not self._server:
            try:  # noqa: SIM105 (the lockstep critical path)
                sock.sendto(data, self._destination)
            except OSError:
                pass  # no server (yet), or its queue is full
            return
        peers = self.peers
        if len(peers) == 1:
            for address in peers:
                try:  # noqa: SIM105
                    sock.sendto(data, address)
                except OSError:
                    pass
            return
        now = time.monotonic()
        for address, seen in list(peers.items()):
            if seen + self.PEER_TIMEOUT_S > now or len(peers) == 1:
                try:  # noqa: SIM105 (one dead or full peer must not cost the others their datagram)
                    sock.sendto(data, address)
                except OSError:
                    pass
            else:
                del peers[address]  # silent for a second: gone (one peer is always kept)

    write = send

    def recv(self) -> bytes | None:
        try:
            data, address = self._sock.recvfrom(65535)
        except OSError:
            return None
        if self._server and address:
            self.peers[address] = time.monotonic()
        return data or None

    def wait(self, timeout_s: float, *, spin_s: float = 0.0) -> bool:
        return spin_then_wait(self._poller, self._sock.fileno(), timeout_s, spin_s)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()
        if self._path is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._path)
            self._path = None


def open_transport(url: str) -> Transport:
    """The transport of connection string ``url``: mavutil's (``udpin:``, ``udpout:``, ``tcp:``,
    ``tcpin:``, ...) or a Unix datagram socket (``unixin:PATH``, ``unixout:PATH``)."""
    if url.startswith(UNIX_SCHEMES):
        return UnixDatagramTransport(url)
    return MavutilTransport(url)


def open_endpoint(url: str, *, sysid: int, compid: int, signing_key: bytes | None = None) -> MavEndpoint:
    """A :class:`MavEndpoint` on connection string ``url`` (:func:`open_transport`)."""
    return MavEndpoint(open_transport(url), sysid=sysid, compid=compid, signing_key=signing_key)
