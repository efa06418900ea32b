"""Mission items (MISSION_ITEM_INT): the codec both sides use, and what a list of them means.

A :class:`MissionItem` holds what one MISSION_ITEM_INT carries, rounded as the wire rounds it:
params and z are float32, x/y are int32 (degE7 in global frames, m * 1e4 in local frames, the raw
param5/6 in MAV_FRAME_MISSION). So an item survives a MAVLink round trip unchanged, and items
compare equal with NaN == NaN (MAVLink uses NaN for "unset" params).

Item 0 is the home position and is never flown, as in ArduPilot (MAVProxy and QGC WPL files
always start with it). Supported commands (seq >= 1), depth z in m:

* MAV_CMD_NAV_WAYPOINT: go to depth, then hold it for param1 s.
* MAV_CMD_NAV_LOITER_TIME: go to depth, then loiter there for param1 s.
* MAV_CMD_DO_CHANGE_SPEED: param2 = vertical speed (m/s, > 0) for all following transitions
  (:attr:`MissionLeg.rate_m_s`); param1 (speed type) is ignored.
* MAV_CMD_NAV_LAND: surface (depth 0, hold 0), then go on with the next item, if any.

Frames of the navigation commands: MAV_FRAME_LOCAL_NED (z = depth, + down) and
MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) (z = altitude relative to the surface, + up, so depth = -z;
x/y lat/lon are not used but must be in range). DO_CHANGE_SPEED and NAV_LAND use no position,
so their frame is not checked (QGC writes MAV_FRAME_MISSION for DO_ commands). Only the fields an
item uses are checked; the error codes are listed in docs/missions.md.

:func:`decode_items` turns a validated list into :class:`MissionLeg` values (depth, hold, rate):
what the vehicle will fly, with no dependence on the autopilot's trajectory types, so the ground
station validates a mission file exactly as the vehicle will, without importing the vehicle.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from depthpilot.dialect import mavlink
from depthpilot.wire import DEG_E7_PER_DEG, LOCAL_XY_PER_M, float32


class MissionResult(enum.IntEnum):
    """MAV_MISSION_RESULT, as named in the common dialect without the MAV_MISSION_ prefix."""

    ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
    ERROR = mavlink.MAV_MISSION_ERROR
    UNSUPPORTED_FRAME = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    UNSUPPORTED = mavlink.MAV_MISSION_UNSUPPORTED
    NO_SPACE = mavlink.MAV_MISSION_NO_SPACE
    INVALID = mavlink.MAV_MISSION_INVALID
    INVALID_PARAM1 = mavlink.MAV_MISSION_INVALID_PARAM1
    INVALID_PARAM2 = mavlink.MAV_MISSION_INVALID_PARAM2
    INVALID_PARAM3 = mavlink.MAV_MISSION_INVALID_PARAM3
    INVALID_PARAM4 = mavlink.MAV_MISSION_INVALID_PARAM4
    INVALID_PARAM5_X = mavlink.MAV_MISSION_INVALID_PARAM5_X
    INVALID_PARAM6_Y = mavlink.MAV_MISSION_INVALID_PARAM6_Y
    INVALID_PARAM7 = mavlink.MAV_MISSION_INVALID_PARAM7
    INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
    DENIED = mavlink.MAV_MISSION_DENIED
    OPERATION_CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED

    @property
    def mav_name(self) -> str:
        """The dialect's name, e.g. ``MAV_MISSION_DENIED``."""
        return f"MAV_MISSION_{self.name}"


def result_name(code: int) -> str:
    """MAV_MISSION_RESULT name of ``code`` (also for codes this module does not define)."""
    try:
        return MissionResult(code).mav_name
    except ValueError:
        return f"MAV_MISSION_RESULT {code}"


class MissionItemError(ValueError):
    """Item ``seq`` cannot be flown; ``result`` is the MAV_MISSION_RESULT to answer with."""

    def __init__(self, seq: int, result: MissionResult, message: str = "") -> None:
        self.seq = seq
        self.result = result
        self.detail = message or result.mav_name
        super().__init__(f"item {seq}: {self.detail} ({result.mav_name})")


GLOBAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
"""Frames whose x/y are latitude/longitude (degE7 in MISSION_ITEM_INT)."""
RELATIVE_ALT_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
"""z = altitude above the surface (+ up): depth = -z."""
NAV_FRAMES = RELATIVE_ALT_FRAMES | {mavlink.MAV_FRAME_LOCAL_NED}
"""Frames accepted for the items that carry a depth."""
HOME_SEQ = 0
"""Item 0 is home: stored and returned, never flown."""

_INT_RANGES = {"seq": (0, 0xFFFF), "frame": (0, 0xFF), "command": (0, 0xFFFF), "current": (0, 0xFF),
               "autocontinue": (0, 0xFF), "x": (-(2**31), 2**31 - 1), "y": (-(2**31), 2**31 - 1),
               "mission_type": (0, 0xFF)}
_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")
MAX_LATITUDE_E7 = round(90 * DEG_E7_PER_DEG)
MAX_LONGITUDE_E7 = round(180 * DEG_E7_PER_DEG)


def xy_scale(frame: int) -> float:
    """MISSION_ITEM_INT x/y units per MISSION_ITEM float unit in ``frame`` (1e7, 1e4 or 1)."""
    if frame in GLOBAL_FRAMES:
        return DEG_E7_PER_DEG
    if frame == mavlink.MAV_FRAME_MISSION:
        return 1.0
    return LOCAL_XY_PER_M


@dataclass(frozen=True, kw_only=True, slots=True, eq=False)
class MissionItem:
    """One MISSION_ITEM_INT (see the module docstring for units, rounding and equality)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION

    def __post_init__(self) -> None:
        for name, (lo, hi) in _INT_RANGES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise MissionItemError(self.seq if name != "seq" else 0, MissionResult.ERROR,
                                       f"{name} = {value!r} is not an integer in [{lo}, {hi}]")
        for name in _FLOAT_FIELDS:
            object.__setattr__(self, name, float32(float(getattr(self, name))))

    def _key(self) -> tuple[object, ...]:
        floats = tuple("nan" if math.isnan(v) else v for v in (getattr(self, n) for n in _FLOAT_FIELDS))
        return (self.seq, self.frame, self.command, self.current, self.autocontinue, self.x, self.y,
                self.mission_type, *floats)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """From a MISSION_ITEM_INT, or a legacy MISSION_ITEM (float x/y, scaled by frame).

        Non-finite or out-of-range legacy x/y raise :class:`MissionItemError` (INVALID_PARAM5_X /
        INVALID_PARAM6_Y): MISSION_ITEM_INT cannot carry them.
        """
        x, y = msg.x, msg.y
        if msg.get_type() != "MISSION_ITEM_INT":
            x = _scaled_int(msg.seq, x, xy_scale(msg.frame), MissionResult.INVALID_PARAM5_X)
            y = _scaled_int(msg.seq, y, xy_scale(msg.frame), MissionResult.INVALID_PARAM6_Y)
        return cls(seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
                   autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2,
                   param3=msg.param3, param4=msg.param4, x=x, y=y, z=msg.z,
                   mission_type=getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION))

    def to_message(self, mav: mavlink.MAVLink, target_system: int, target_component: int) -> Any:
        """MISSION_ITEM_INT addressed to the target."""
        return mav.mission_item_int_encode(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x, self.y,
            self.z, self.mission_type)

    def to_legacy_message(self, mav: mavlink.MAVLink, target_system: int, target_component: int) -> Any:
        """Legacy MISSION_ITEM (float32 x/y: global positions lose precision)."""
        scale = xy_scale(self.frame)
        return mav.mission_item_encode(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, self.x / scale,
            self.y / scale, self.z, self.mission_type)


def _scaled_int(seq: int, value: float, scale: float, result: MissionResult) -> int:
    if not math.isfinite(value):
        raise MissionItemError(seq, result, f"position {value} is not finite")
    scaled = round(value * scale)
    if not -(2**31) <= scaled < 2**31:
        raise MissionItemError(seq, result, f"position {value} out of range")
    return scaled


def home_item() -> MissionItem:
    """The placeholder home item (seq 0) written at the start of locally built missions."""
    return MissionItem(seq=HOME_SEQ, frame=mavlink.MAV_FRAME_GLOBAL, command=mavlink.MAV_CMD_NAV_WAYPOINT)


def waypoint_item(seq: int, depth_m: float, hold_s: float = 0.0) -> MissionItem:
    """NAV_WAYPOINT at ``depth_m`` in MAV_FRAME_LOCAL_NED, holding ``hold_s``."""
    return MissionItem(seq=seq, frame=mavlink.MAV_FRAME_LOCAL_NED, command=mavlink.MAV_CMD_NAV_WAYPOINT,
                       param1=hold_s, z=depth_m)


def loiter_item(seq: int, depth_m: float, loiter_s: float) -> MissionItem:
    """NAV_LOITER_TIME at ``depth_m`` in MAV_FRAME_LOCAL_NED for ``loiter_s``."""
    return MissionItem(seq=seq, frame=mavlink.MAV_FRAME_LOCAL_NED,
                       command=mavlink.MAV_CMD_NAV_LOITER_TIME, param1=loiter_s, z=depth_m)


def speed_item(seq: int, rate_m_s: float) -> MissionItem:
    """DO_CHANGE_SPEED: vertical speed ``rate_m_s`` for the following transitions (param3 -1: no
    throttle change)."""
    return MissionItem(seq=seq, frame=mavlink.MAV_FRAME_MISSION, command=mavlink.MAV_CMD_DO_CHANGE_SPEED,
                       param2=rate_m_s, param3=-1.0)


def surface_item(seq: int) -> MissionItem:
    """NAV_LAND: surface."""
    return MissionItem(seq=seq, frame=mavlink.MAV_FRAME_LOCAL_NED, command=mavlink.MAV_CMD_NAV_LAND)


def _finite(item: MissionItem, value: float, result: MissionResult, what: str) -> float:
    if not math.isfinite(value):
        raise MissionItemError(item.seq, result, f"{what} is {value}")
    return value


def _depth_m(item: MissionItem, depth_limit_m: float) -> float:
    if item.frame not in NAV_FRAMES:
        raise MissionItemError(item.seq, MissionResult.UNSUPPORTED_FRAME,
                               f"frame {_name('MAV_FRAME', item.frame)} not supported")
    z = _finite(item, item.z, MissionResult.INVALID_PARAM7, "z")
    if item.frame in RELATIVE_ALT_FRAMES:
        if abs(item.x) > MAX_LATITUDE_E7:
            raise MissionItemError(item.seq, MissionResult.INVALID_PARAM5_X, "latitude out of range")
        if abs(item.y) > MAX_LONGITUDE_E7:
            raise MissionItemError(item.seq, MissionResult.INVALID_PARAM6_Y, "longitude out of range")
        z = -z
    depth_m = z + 0.0  # -0.0 -> 0.0
    if depth_m < 0.0:
        raise MissionItemError(item.seq, MissionResult.INVALID_PARAM7,
                               f"depth {depth_m:.2f} m above the surface")
    if depth_m > depth_limit_m:
        raise MissionItemError(item.seq, MissionResult.DENIED,
                               f"depth {depth_m:.2f} m beyond the limit {depth_limit_m:.2f} m")
    return depth_m


def _name(enum_name: str, value: int) -> str:
    entry = mavlink.enums[enum_name].get(value)
    return entry.name if entry is not None else str(value)


@dataclass(frozen=True, kw_only=True, slots=True)
class MissionLeg:
    """One flown step of a mission: go to ``depth_m`` (m, + down), then hold it ``hold_s`` (s).

    ``rate_m_s`` caps the vertical speed of the transition (m/s, from DO_CHANGE_SPEED), None for
    the vehicle's limits; ``seq`` is the item it came from (for MISSION_ITEM_REACHED).
    """

    seq: int
    depth_m: float
    hold_s: float = 0.0
    rate_m_s: float | None = None


def decode_items(items: Sequence[MissionItem], depth_limit_m: float, *, from_seq: int = 1
                 ) -> tuple[MissionLeg, ...]:
    """The legs flown by ``items`` (item 0 is home and skipped).

    Every item is validated; flying starts at item ``from_seq`` (>= 1), earlier DO_CHANGE_SPEED
    items still setting the rate. Raises :class:`MissionItemError` for the first bad item.
    """
    legs: list[MissionLeg] = []
    rate_m_s: float | None = None
    for index, item in enumerate(items):
        if item.seq != index:
            raise MissionItemError(index, MissionResult.INVALID_SEQUENCE, f"item at {index} has seq {item.seq}")
        if item.mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
            raise MissionItemError(index, MissionResult.UNSUPPORTED, "not a MAV_MISSION_TYPE_MISSION item")
        if index == HOME_SEQ:
            continue
        command = item.command
        if command in (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_TIME):
            depth_m = _depth_m(item, depth_limit_m)
            hold_s = _finite(item, item.param1, MissionResult.INVALID_PARAM1, "hold time")
            if hold_s < 0.0:
                raise MissionItemError(index, MissionResult.INVALID_PARAM1, f"hold time {hold_s} s < 0")
            leg = MissionLeg(seq=index, depth_m=depth_m, hold_s=hold_s + 0.0, rate_m_s=rate_m_s)
        elif command == mavlink.MAV_CMD_NAV_LAND:
            leg = MissionLeg(seq=index, depth_m=0.0, hold_s=0.0, rate_m_s=rate_m_s)
        elif command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            rate_m_s = _finite(item, item.param2, MissionResult.INVALID_PARAM2, "speed")
            if rate_m_s <= 0.0:
                raise MissionItemError(index, MissionResult.INVALID_PARAM2, f"speed {rate_m_s} m/s <= 0")
            continue
        else:
            raise MissionItemError(index, MissionResult.UNSUPPORTED,
                                   f"command {_name('MAV_CMD', command)} not supported")
        if index >= from_seq:
            legs.append(leg)
    return tuple(legs)


def items_from_legs(legs: Sequence[MissionLeg]) -> list[MissionItem]:
    """Items flying ``legs``: home, then NAV_WAYPOINTs in MAV_FRAME_LOCAL_NED, with a
    DO_CHANGE_SPEED before each leg whose rate differs from the previous one (seqs renumbered).

    Raises ValueError for a leg without a rate after one with a rate (DO_CHANGE_SPEED cannot
    return to the vehicle's own limits). ``decode_items`` of the result gives ``legs`` back
    (renumbered) when depths, holds and rates are float32 values.
    """
    items = [home_item()]
    rate_m_s: float | None = None
    for i, leg in enumerate(legs):
        if leg.rate_m_s != rate_m_s:
            if leg.rate_m_s is None:
                raise ValueError(f"leg {i}: cannot return to the default rate with DO_CHANGE_SPEED")
            rate_m_s = leg.rate_m_s
            items.append(speed_item(len(items), rate_m_s))
        items.append(waypoint_item(len(items), leg.depth_m, leg.hold_s))
    return items


NO_MISSION_TOTAL = 0xFFFF
"""MISSION_CURRENT.total when no mission is stored (UINT16_MAX, as the protocol says)."""
