"""Ground-station commands: COMMAND_LONG, COMMAND_INT and SET_POSITION_TARGET_LOCAL_NED.

Every COMMAND_LONG or COMMAND_INT addressed to us is answered by one COMMAND_ACK (the same
commands either way); a refused command changes nothing and carries the MAV_RESULT that says why:

* MAV_RESULT_ACCEPTED: done (or queued for the next control step).
* MAV_RESULT_TEMPORARILY_REJECTED: not now (no depth estimate yet, sensor failsafe active).
* MAV_RESULT_DENIED: not allowed, or a parameter out of its domain (not armed, no mission, depth
  beyond the limit, an unknown mode, a non-finite or non-integer value where the protocol sends
  an integer, a negative item index).
* MAV_RESULT_UNSUPPORTED: a command this autopilot does not implement.

MAV_CMD_REQUEST_MESSAGE (and REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION) is answered by
the ACK, then the message once; a message we do not publish is DENIED, one with nothing to report
yet (no depth estimate) TEMPORARILY_REJECTED.

Each parameter a command uses is checked (docs/protocol.md, "Commands"); parameters a command does
not use are ignored, whatever they hold. SET_POSITION_TARGET_LOCAL_NED has no ACK: a refused one
is announced by STATUSTEXT.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from autopilot.supervisor import CommandRefusedError, DepthAutopilot, Refusal
from autopilot.telemetry import TelemetryScheduler
from depthpilot.dialect import mavlink
from depthpilot.wire import (
    ARM_PARAM,
    DISARM_PARAM,
    Severity,
    mode_from_custom,
    mode_from_standard,
    mode_info,
    px4_custom_mode,
    statustext_bytes,
)

_RESULT = {Refusal.DENIED: mavlink.MAV_RESULT_DENIED,
           Refusal.TEMPORARILY_REJECTED: mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
           Refusal.INVALID: mavlink.MAV_RESULT_DENIED}

MAX_INTERVAL_US = 2**31 - 1
"""Longest MAV_CMD_SET_MESSAGE_INTERVAL accepted (MESSAGE_INTERVAL.interval_us is an int32)."""
BASE_MODE_MAX = 0xFF
"""DO_SET_MODE param1 is a MAV_MODE_FLAG bit set: a uint8."""
_COMMAND_NAMES = {mavlink.MAV_CMD_COMPONENT_ARM_DISARM: "arm/disarm", mavlink.MAV_CMD_DO_SET_MODE: "mode",
                  mavlink.MAV_CMD_DO_SET_STANDARD_MODE: "mode", mavlink.MAV_CMD_MISSION_START: "mission start"}
"""How a refused command is named in its STATUSTEXT."""
PX4_MODE_BYTE_MAX = 0xFF
"""DO_SET_MODE param2 up to this is a PX4 main mode (param3 its sub mode); above, a whole custom_mode."""
MAX_MESSAGE_ID = 0xFFFFFF
"""MAVLink 2 message ids are 24 bits."""
INTERVAL_OFF, INTERVAL_DEFAULT = -1.0, 0.0
"""MAV_CMD_SET_MESSAGE_INTERVAL param2: stop the stream, or restore its default rate."""


def whole_number(value: float) -> int | None:
    """``value`` as an integer if it is a finite whole number (MAVLink sends integers as floats)."""
    if not math.isfinite(value) or value != round(value):
        return None
    return int(value)


RequestFn = Callable[[int, float], "tuple[int, list[Any]]"]
"""MAV_CMD_REQUEST_MESSAGE: (message id, param2) -> (MAV_RESULT, the messages to send)."""


def _no_request(msg_id: int, param2: float) -> tuple[int, list[Any]]:
    return mavlink.MAV_RESULT_DENIED, []


def _set_mode(core: DepthAutopilot, p: tuple[float, ...]) -> int:
    """MAV_CMD_DO_SET_MODE. p1: MAV_MODE_FLAG bits with CUSTOM_MODE_ENABLED; then either p2 = PX4
    main mode and p3 = sub mode (MAVSDK, pymavlink's ``set_mode_px4``; NaN p3 = 0), or p2 = the whole
    custom_mode as HEARTBEAT and AVAILABLE_MODES carry it (docs/protocol.md, "Modes")."""
    flags, number = whole_number(p[0]), whole_number(p[1])
    if flags is None or number is None or not 0 <= flags <= BASE_MODE_MAX \
            or not flags & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or number < 0:
        return mavlink.MAV_RESULT_DENIED
    if number <= PX4_MODE_BYTE_MAX:
        sub = 0 if math.isnan(p[2]) else whole_number(p[2])
        if sub is None or not 0 <= sub <= PX4_MODE_BYTE_MAX:
            return mavlink.MAV_RESULT_DENIED
        number = px4_custom_mode(number, sub)
    mode = mode_from_custom(number)
    if mode is None or not mode_info(mode).selectable:
        return mavlink.MAV_RESULT_DENIED
    core.set_mode(mode)
    return mavlink.MAV_RESULT_ACCEPTED


def _command(core: DepthAutopilot, telemetry: TelemetryScheduler, cmd: int, p: tuple[float, ...],
             request: RequestFn) -> tuple[int, list[Any]]:
    """(MAV_RESULT, messages to send after the ACK) of command ``cmd`` with params ``p`` (7 floats;
    COMMAND_INT's x/y arrive as numbers, unused by every command here)."""
    if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        if p[0] == ARM_PARAM:
            core.arm()
        elif p[0] == DISARM_PARAM:
            core.disarm()
        else:
            return mavlink.MAV_RESULT_DENIED, []
        return mavlink.MAV_RESULT_ACCEPTED, []
    if cmd == mavlink.MAV_CMD_DO_SET_MODE:
        return _set_mode(core, p), []
    if cmd == mavlink.MAV_CMD_DO_SET_STANDARD_MODE:
        standard = whole_number(p[0])
        mode = mode_from_standard(standard) if standard is not None else None
        if mode is None:
            return mavlink.MAV_RESULT_DENIED, []
        core.set_mode(mode)
        return mavlink.MAV_RESULT_ACCEPTED, []
    if cmd == mavlink.MAV_CMD_MISSION_START:
        # p1, p2: first and last item. The whole mission is flown; the values must still be items.
        first, last = whole_number(p[0]), whole_number(p[1])
        if first is None or last is None or first < 0 or last < 0:
            return mavlink.MAV_RESULT_DENIED, []
        core.restart_mission()  # from the first item, even while flying (DO_SET_MODE AUTO resumes)
        return mavlink.MAV_RESULT_ACCEPTED, []
    if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
        msg_id, interval = whole_number(p[0]), p[1]
        valid = interval in (INTERVAL_OFF, INTERVAL_DEFAULT) or (
            math.isfinite(interval) and 0.0 < interval <= MAX_INTERVAL_US)
        if msg_id is None or not valid or not telemetry.set_interval(msg_id, interval):
            return mavlink.MAV_RESULT_DENIED, []
        return mavlink.MAV_RESULT_ACCEPTED, []
    if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
        msg_id = whole_number(p[0])
        if msg_id is None or not 0 <= msg_id <= MAX_MESSAGE_ID:
            return mavlink.MAV_RESULT_DENIED, []
        return request(msg_id, p[1])
    if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        if p[0] != 1.0:  # "1: request autopilot version"
            return mavlink.MAV_RESULT_DENIED, []
        return request(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0.0)
    if cmd == mavlink.MAV_CMD_GET_HOME_POSITION:  # deprecated form of REQUEST_MESSAGE 242
        return request(mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0.0)
    return mavlink.MAV_RESULT_UNSUPPORTED, []


def command_params(msg: Any) -> tuple[float, ...]:
    """param1..7 of a COMMAND_LONG, or of a COMMAND_INT (x, y as numbers; z as param7)."""
    if msg.get_type() == "COMMAND_INT":
        return (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
    return (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)


def handle_command(core: DepthAutopilot, telemetry: TelemetryScheduler, mav: mavlink.MAVLink, msg: Any,
                   request: RequestFn = _no_request) -> list[Any]:
    """Run one COMMAND_LONG or COMMAND_INT: its COMMAND_ACK (addressed back to the sender), then any
    message it asked for (MAV_CMD_REQUEST_MESSAGE and its kin: once, after an ACCEPTED ACK)."""
    try:
        result, out = _command(core, telemetry, msg.command, command_params(msg), request)
    except CommandRefusedError as exc:  # a refusal with a reason: say it (ArduPilot's habit)
        what = _COMMAND_NAMES.get(msg.command, "command")
        text = statustext_bytes(f"{what} refused: {exc}")
        return [command_ack(mav, msg, _RESULT[exc.reason]), mav.statustext_encode(Severity.WARNING, text)]
    return [command_ack(mav, msg, result), *(out if result == mavlink.MAV_RESULT_ACCEPTED else ())]


def handle_command_long(core: DepthAutopilot, telemetry: TelemetryScheduler, mav: mavlink.MAVLink,
                        msg: Any) -> Any:
    """The COMMAND_ACK of one COMMAND_LONG or COMMAND_INT (commands that request messages are
    refused: use :func:`handle_command`)."""
    return handle_command(core, telemetry, mav, msg)[0]


def command_ack(mav: mavlink.MAVLink, msg: Any, result: int) -> Any:
    """COMMAND_ACK of ``msg`` with ``result``, addressed back to its sender."""
    return mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())


GUIDED_Z_ONLY = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE


def handle_position_target(core: DepthAutopilot, msg: Any) -> bool:
    """SET_POSITION_TARGET_LOCAL_NED with a z position (MAV_FRAME_LOCAL_NED): guided depth.

    False (refused, nothing changed) for another frame, an ignored z, or a depth the core refuses
    (not finite, above the surface, beyond the depth limit, not armed).
    """
    if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED or msg.type_mask & GUIDED_Z_ONLY:
        return False
    try:
        core.set_guided_depth(msg.z)
    except CommandRefusedError:
        return False
    return True
