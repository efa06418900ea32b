"""MAVLink 2 frames over Eclipse Zenoh: the vehicle endpoint and the ground endpoint.

Both sides parse each Zenoh sample as one datagram (like UDP): garbage is counted, never raised,
and cannot corrupt the next sample. Received samples are queued by Zenoh (FIFO channel) and
drained by the owner's loop, so no callback runs on Zenoh's threads. Publishers use reliable
delivery with congestion control BLOCK, so a slow subscriber slows the publisher rather than
losing frames (a lockstep run stays deterministic either way).
"""

from __future__ import annotations

import collections
import contextlib
import json
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from depthpilot.dialect import encoder
from depthpilot.frames import FrameParser
from depthpilot.signing import enable_signing
from depthpilot.wire import (
    ZENOH_LISTEN_DEFAULT,
    key_alive,
    key_mavlink_in,
    key_mavlink_out,
    sysid_from_key,
)


class ZenohLinkError(OSError):
    """The Zenoh session could not be opened with the given configuration."""


@dataclass(frozen=True, kw_only=True)
class ZenohOptions:
    """Where to listen and connect; a json5 file (``--zenoh-config``) is applied first."""

    listen: Sequence[str] = ()
    connect: Sequence[str] = ()
    config_file: Path | None = None
    mode: str = "peer"


def vehicle_options(listen: Sequence[str] | None = None, connect: Sequence[str] = (),
                    config_file: Path | None = None) -> ZenohOptions:
    """Autopilot defaults: listen on tcp/127.0.0.1:7447 unless told otherwise."""
    if listen is None:
        listen = () if (connect or config_file) else (ZENOH_LISTEN_DEFAULT,)
    return ZenohOptions(listen=tuple(listen), connect=tuple(connect), config_file=config_file)


def ground_options(listen: Sequence[str] = (), connect: Sequence[str] | None = None,
                   config_file: Path | None = None) -> ZenohOptions:
    """Ground defaults: connect to tcp/127.0.0.1:7447 unless told otherwise."""
    if connect is None:
        connect = () if (listen or config_file) else (ZENOH_LISTEN_DEFAULT,)
    return ZenohOptions(listen=tuple(listen), connect=tuple(connect), config_file=config_file)


def _config(options: ZenohOptions) -> zenoh.Config:
    conf = zenoh.Config.from_file(str(options.config_file)) if options.config_file else zenoh.Config()
    if options.config_file is None:
        conf.insert_json5("mode", json.dumps(options.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
    elif options.mode == "router":
        conf.insert_json5("mode", json.dumps("router"))  # the router command is always a router
    if options.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
    if options.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
    return conf


def open_session(options: ZenohOptions) -> zenoh.Session:
    """Open a Zenoh session; multicast scouting is off unless the config file turns it on.

    Without listen endpoints a peer keeps Zenoh's default (tcp/[::]:0, an ephemeral port on every
    interface): peers behind a router reach each other through these (docs/security.md).
    """
    try:
        return zenoh.open(_config(options))
    except zenoh.ZError as exc:
        raise ZenohLinkError(f"zenoh: {exc}") from None


def listen_endpoints(options: ZenohOptions) -> list[str]:
    """The endpoints a session opened with ``options`` listens on (Zenoh's per-mode defaults
    resolved), e.g. for a router started from a config file to print them."""
    try:
        conf = _config(options)
        mode = json.loads(conf.get_json("mode") or '"peer"')
        endpoints = json.loads(conf.get_json("listen/endpoints") or "[]")
    except (zenoh.ZError, ValueError) as exc:
        raise ZenohLinkError(f"zenoh: {exc}") from None
    if isinstance(endpoints, dict):
        endpoints = endpoints.get(mode, [])
    return [str(e) for e in endpoints]


class _Writer:
    """File-like sink for pymavlink's encoder: each packed frame becomes one Zenoh sample."""

    def __init__(self, publisher: zenoh.Publisher) -> None:
        self.publisher = publisher

    def write(self, buf: bytes | bytearray) -> None:
        self.publisher.put(bytes(buf))


def _parser(signing_key: bytes | None = None) -> FrameParser:
    parser = FrameParser(encoder(0, 0), datagrams=True)
    if signing_key is not None:
        enable_signing(parser.mav, signing_key)
    return parser


class ZenohVehicleEndpoint:
    """The autopilot's ground link: publishes on .../out, receives .../in, holds .../alive."""

    def __init__(self, options: ZenohOptions, *, sysid: int, compid: int,
                 session: zenoh.Session | None = None, signing_key: bytes | None = None) -> None:
        self._own_session = session is None
        self.session = session or open_session(options)
        self.publisher = self.session.declare_publisher(
            key_mavlink_out(sysid), congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE)
        self.writer = _Writer(self.publisher)
        self.mav = encoder(sysid, compid, file=self.writer)
        self.subscriber = self.session.declare_subscriber(
            key_mavlink_in(sysid), zenoh.handlers.FifoChannel(4096))
        self.token = self.session.liveliness().declare_token(key_alive(sysid))
        self._parser = _parser(signing_key)
        self._pending: collections.deque[Any] = collections.deque()
        if signing_key is not None:
            enable_signing(self.mav, signing_key)

    @property
    def signing_rejects(self) -> int:
        """Frames refused for a missing or bad signature (0 without a key)."""
        return int(self._parser.mav.signing.reject_count)

    @property
    def bad_frames(self) -> int:
        return self._parser.bad_frames

    def send(self, msg: Any) -> None:
        """Encode with this endpoint's ids and sequence, publish as one sample."""
        self.mav.send(msg)

    def poll(self) -> Iterator[Any]:
        """Messages received so far; stopping early leaves the rest queued (MavEndpoint.poll)."""
        pending = self._pending
        while True:
            while pending:
                yield pending.popleft()
            sample = self.subscriber.try_recv()
            if sample is None:
                return
            pending.extend(self._parser.parse(sample.payload.to_bytes()))

    def close(self) -> None:
        for entity in (self.token, self.subscriber, self.publisher):
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        if self._own_session:
            self.session.close()


class ZenohGroundEndpoint:
    """The ground station's link to one vehicle (or, for logging, to all of them)."""

    def __init__(self, options: ZenohOptions, *, sysid: int | None, src_sysid: int, src_compid: int,
                 session: zenoh.Session | None = None, signing_key: bytes | None = None) -> None:
        self._own_session = session is None
        self.session = session or open_session(options)
        self.sysid = sysid
        self.subscriber = self.session.declare_subscriber(
            key_mavlink_out("*" if sysid is None else sysid), zenoh.handlers.FifoChannel(65536))
        self.publisher = (self.session.declare_publisher(
            key_mavlink_in(sysid), congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE) if sysid is not None else None)
        self.mav = encoder(src_sysid, src_compid, file=_Writer(self.publisher) if self.publisher else None)
        self._parsers: dict[str, FrameParser] = {}
        self.signing_key = signing_key
        if signing_key is not None:
            enable_signing(self.mav, signing_key)

    def vehicles(self, timeout_s: float = 1.0) -> list[int]:
        """Sysids holding a liveliness token now."""
        found = set()
        for reply in self.session.liveliness().get(key_alive("*"), timeout=timeout_s):
            if reply.ok is not None:
                sysid = sysid_from_key(str(reply.ok.key_expr))
                if sysid is not None:
                    found.add(sysid)
        return sorted(found)

    def send(self, msg: Any) -> None:
        if self.publisher is None:
            raise ZenohLinkError("no vehicle selected: cannot send")
        self.mav.send(msg)

    def samples(self, timeout_s: float) -> Iterator[tuple[str, bytes]]:
        """Raw (key, frame) samples: the first waits up to ``timeout_s``, then what is queued."""
        sample = self.subscriber.try_recv()
        if sample is None and timeout_s > 0:
            sample = self._recv_timeout(timeout_s)
        while sample is not None:
            yield str(sample.key_expr), sample.payload.to_bytes()
            sample = self.subscriber.try_recv()

    def _recv_timeout(self, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            sample = self.subscriber.try_recv()
            if sample is not None or time.monotonic() >= deadline:
                return sample
            time.sleep(0.001)

    def recv(self, timeout_s: float) -> Iterator[Any]:
        """Parsed messages (per publishing key, so sequence gaps are counted per vehicle)."""
        for key, data in self.samples(timeout_s):
            parser = self._parsers.get(key)
            if parser is None:
                parser = self._parsers[key] = _parser(self.signing_key)
            yield from parser.parse(data)

    def stats(self) -> dict[str, int]:
        """Frames received, frames lost from MAVLink sequence gaps, bad frames (all vehicles)."""
        return {"frames": sum(p.frames_in for p in self._parsers.values()),
                "lost": sum(p.lost_frames for p in self._parsers.values()),
                "bad": sum(p.bad_frames for p in self._parsers.values())}

    def close(self) -> None:
        for entity in (self.subscriber, self.publisher):
            if entity is not None:
                with contextlib.suppress(zenoh.ZError):
                    entity.undeclare()
        if self._own_session:
            self.session.close()
