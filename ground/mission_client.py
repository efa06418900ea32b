"""Ground side of the MAVLink mission protocol: upload, download, clear, set current.

Each operation talks to one vehicle component over a :class:`MissionLink` (send a message, receive
one with a timeout) and reads time from an injectable ``clock`` (default :func:`time.monotonic`),
so tests run on simulated time. Every message waited for has ``timeout_s``; on expiry the last
message is sent again, at most ``retries`` times, after which the operation fails. Failures raise
:class:`MissionClientError` with a one-line message naming the MAV_MISSION_RESULT or "timeout".
Input pending before an operation starts is discarded, so stale replies cannot answer it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

from depthpilot.dialect import mavlink
from depthpilot.missions import NO_MISSION_TOTAL, MissionItem, MissionItemError, MissionResult, result_name
from depthpilot.wire import AUTOPILOT_COMPID, VEHICLE_SYSID_DEFAULT, addressed_to

_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
_DRAIN_LIMIT = 10_000


class MissionLink(Protocol):
    """What the client needs from a connection."""

    def send(self, msg: Any) -> None:
        """Send one message (built by ``mav``)."""

    def recv(self, timeout_s: float) -> Any | None:
        """The next received message, or None after ``timeout_s`` (s) without one."""


class MissionClientError(RuntimeError):
    """A mission operation failed; ``result`` is the MAV_MISSION_RESULT code (None: timeout)."""

    def __init__(self, message: str, result: int | None = None) -> None:
        super().__init__(message)
        self.result = result


class Target(NamedTuple):
    """The vehicle component addressed (component 0: any component of the system); a plain
    ``(system_id, component_id)`` tuple is accepted wherever a Target is."""

    system_id: int = VEHICLE_SYSID_DEFAULT
    component_id: int = AUTOPILOT_COMPID


DEFAULT_TARGET = Target()
TargetLike = Target | tuple[int, int]


class _Session:
    def __init__(self, link: MissionLink, mav: mavlink.MAVLink, target: TargetLike, timeout_s: float,
                 retries: int, clock: Callable[[], float], what: str) -> None:
        resolved = Target(*target)
        if not timeout_s > 0:
            raise ValueError("timeout_s must be > 0")
        if retries < 0:
            raise ValueError("retries must be >= 0")
        self.link, self.mav, self.target = link, mav, resolved
        self.timeout_s, self.retries, self.clock = timeout_s, retries, clock
        self.what = f"mission {what} ({resolved.system_id}:{resolved.component_id})"
        self.last: Any = None
        self.retries_left = retries
        self.deadline_s = 0.0
        for _ in range(_DRAIN_LIMIT):
            if link.recv(0.0) is None:
                break

    def send(self, msg: Any, *, progress: bool = True) -> None:
        """Send ``msg``; it is what a timeout repeats. ``progress`` restarts the retry budget."""
        self.link.send(msg)
        self.last = msg
        if progress:
            self.retries_left = self.retries
            self.deadline_s = self.clock() + self.timeout_s

    def fail(self, detail: str, result: int | None = None) -> MissionClientError:
        return MissionClientError(f"{self.what}: {detail}", result)

    def _mine(self, msg: Any) -> bool:
        t = self.target
        if msg.get_srcSystem() != t.system_id or (t.component_id and msg.get_srcComponent() != t.component_id):
            return False
        return addressed_to(msg, self.mav.srcSystem, self.mav.srcComponent)

    def next(self, waiting_for: str) -> Any:
        """The next message from the target, repeating the last message on each timeout."""
        while True:
            remaining = self.deadline_s - self.clock()
            if remaining <= 0.0:
                if self.retries_left == 0:
                    raise self.fail(f"timeout waiting for {waiting_for} "
                                    f"({self.retries + 1} tries of {self.timeout_s:g} s)")
                self.retries_left -= 1
                self.link.send(self.last)
                self.deadline_s = self.clock() + self.timeout_s
                continue
            msg = self.link.recv(remaining)
            if msg is not None and self._mine(msg) and getattr(msg, "mission_type", _MISSION) == _MISSION:
                return msg

    def cancel(self) -> None:
        t = self.target
        self.link.send(self.mav.mission_ack_encode(t.system_id, t.component_id,
                                                   int(MissionResult.OPERATION_CANCELLED), _MISSION))

    def refused(self, msg: Any) -> MissionClientError:
        if msg.type == MissionResult.OPERATION_CANCELLED:
            return self.fail(f"cancelled by the vehicle: {result_name(msg.type)}", msg.type)
        return self.fail(f"refused: {result_name(msg.type)}", msg.type)


def upload(link: MissionLink, mav: mavlink.MAVLink, items: Sequence[MissionItem],
           target: TargetLike = DEFAULT_TARGET, timeout_s: float = 1.0, retries: int = 5, *,
           clock: Callable[[], float] = time.monotonic) -> None:
    """Upload ``items`` (seq 0..n-1, item 0 home) as the vehicle's mission; returns once accepted."""
    for i, item in enumerate(items):
        if item.seq != i:
            raise MissionClientError(f"mission upload: item {i} has seq {item.seq} (must be {i})",
                                     int(MissionResult.INVALID_SEQUENCE))
    s = _Session(link, mav, target, timeout_s, retries, clock, "upload")
    t = s.target
    s.send(mav.mission_count_encode(t.system_id, t.component_id, len(items), _MISSION))
    last_sent = -1
    try:
        while True:
            msg = s.next("MISSION_REQUEST" if last_sent < len(items) - 1 else "MISSION_ACK")
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= msg.seq < len(items):
                # MISSION_ITEM_INT to either request, as QGroundControl and MAVProxy answer: the
                # vehicle's float retry (docs/missions.md) must not cost global x/y precision.
                s.send(items[msg.seq].to_message(mav, t.system_id, t.component_id))
                last_sent = max(last_sent, msg.seq)
            elif kind == "MISSION_ACK":
                if msg.type != MissionResult.ACCEPTED:
                    raise s.refused(msg)
                if last_sent == len(items) - 1:
                    return
                # an ACCEPTED before the last item was requested is stale: ignore it
    except MissionClientError as exc:
        if exc.result is None:
            s.cancel()
        raise


def download(link: MissionLink, mav: mavlink.MAVLink, target: TargetLike = DEFAULT_TARGET,
             timeout_s: float = 1.0, retries: int = 5, *,
             clock: Callable[[], float] = time.monotonic) -> list[MissionItem]:
    """The vehicle's mission items, exactly as last uploaded (home at seq 0)."""
    s = _Session(link, mav, target, timeout_s, retries, clock, "download")
    t = s.target
    s.send(mav.mission_request_list_encode(t.system_id, t.component_id, _MISSION))
    while True:
        msg = s.next("MISSION_COUNT")
        if msg.get_type() == "MISSION_COUNT":
            count = msg.count
            break
        if msg.get_type() == "MISSION_ACK" and msg.type != MissionResult.ACCEPTED:
            raise s.refused(msg)
    items: list[MissionItem] = []
    while len(items) < count:
        seq = len(items)
        s.send(mav.mission_request_int_encode(t.system_id, t.component_id, seq, _MISSION))
        while True:
            msg = s.next(f"MISSION_ITEM_INT {seq}")
            kind = msg.get_type()
            if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.seq == seq:
                try:
                    items.append(MissionItem.from_message(msg))
                except MissionItemError as exc:
                    raise s.fail(f"item {seq}: {exc.detail}", int(exc.result)) from None
                break
            if kind == "MISSION_ACK" and msg.type != MissionResult.ACCEPTED:
                s.cancel()
                raise s.refused(msg)
    if count:
        link.send(mav.mission_ack_encode(t.system_id, t.component_id, int(MissionResult.ACCEPTED), _MISSION))
    return items


def clear(link: MissionLink, mav: mavlink.MAVLink, target: TargetLike = DEFAULT_TARGET,
          timeout_s: float = 1.0, retries: int = 5, *,
          clock: Callable[[], float] = time.monotonic) -> None:
    """Clear the vehicle's mission (MISSION_CLEAR_ALL); returns once acknowledged."""
    s = _Session(link, mav, target, timeout_s, retries, clock, "clear")
    t = s.target
    s.send(mav.mission_clear_all_encode(t.system_id, t.component_id, _MISSION))
    while True:
        msg = s.next("MISSION_ACK")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != MissionResult.ACCEPTED:
                raise s.refused(msg)
            return


def set_current(link: MissionLink, mav: mavlink.MAVLink, seq: int, target: TargetLike = DEFAULT_TARGET,
                timeout_s: float = 1.0, retries: int = 5, *,
                clock: Callable[[], float] = time.monotonic) -> None:
    """Make item ``seq`` current (MISSION_SET_CURRENT; 0, home, stands for the first item);
    returns once MISSION_CURRENT reports it.

    A MISSION_CURRENT whose ``total`` (items excluding home) shows ``seq`` cannot exist is a
    refusal (MAV_MISSION_INVALID_SEQUENCE); other mismatches may be stale and are waited out.
    """
    s = _Session(link, mav, target, timeout_s, retries, clock, f"set current {seq}")
    t = s.target
    s.send(mav.mission_set_current_encode(t.system_id, t.component_id, seq))
    while True:
        msg = s.next("MISSION_CURRENT")
        if msg.get_type() != "MISSION_CURRENT":
            continue
        if msg.seq == seq:
            return
        total = getattr(msg, "total", 0)
        if total == NO_MISSION_TOTAL or (total and not 0 <= seq <= total):  # 0: the first item
            shown = "no mission" if total == NO_MISSION_TOTAL else f"{total} items after home"
            raise s.fail(f"refused: {result_name(MissionResult.INVALID_SEQUENCE)} "
                         f"(vehicle has {shown}, current {msg.seq})", int(MissionResult.INVALID_SEQUENCE))
