"""Ground-station commands: COMMAND_LONG / SET_POSITION_TARGET_LOCAL_NED to the autopilot core.

Every COMMAND_LONG addressed to us is answered by one COMMAND_ACK; a refused command changes
nothing and carries the MAV_RESULT that says why:

* MAV_RESULT_ACCEPTED: done (or queued for the next control step).
* MAV_RESULT_TEMPORARILY_REJECTED: not now (no depth estimate yet, sensor failsafe active).
* MAV_RESULT_DENIED: not allowed, or a parameter out of its domain (not armed, no mission, depth
  beyond the limit, an unknown mode, a non-finite or non-integer value where the protocol sends
  an integer, a negative item index).
* MAV_RESULT_UNSUPPORTED: a command this autopilot does not implement.

Each parameter a command uses is checked (docs/protocol.md, "Commands"); parameters a command does
not use are ignored, whatever they hold. SET_POSITION_TARGET_LOCAL_NED has no ACK: a refused one
is announced by STATUSTEXT.
"""

from __future__ import annotations

import math
from typing import Any

from autopilot.supervisor import CommandRefusedError, DepthAutopilot, Mode, Refusal
from autopilot.telemetry import TelemetryScheduler
from depthpilot.dialect import mavlink
from depthpilot.wire import ARM_PARAM, DISARM_PARAM

_RESULT = {Refusal.DENIED: mavlink.MAV_RESULT_DENIED,
           Refusal.TEMPORARILY_REJECTED: mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
           Refusal.INVALID: mavlink.MAV_RESULT_DENIED}

MAX_INTERVAL_US = 2**31 - 1
"""Longest MAV_CMD_SET_MESSAGE_INTERVAL accepted (MESSAGE_INTERVAL.interval_us is an int32)."""
BASE_MODE_MAX = 0xFF
"""DO_SET_MODE param1 is a MAV_MODE_FLAG bit set: a uint8."""
INTERVAL_OFF, INTERVAL_DEFAULT = -1.0, 0.0
"""MAV_CMD_SET_MESSAGE_INTERVAL param2: stop the stream, or restore its default rate."""


def _whole(value: float) -> int | None:
    """``value`` as an integer if it is a finite whole number (MAVLink sends integers as floats)."""
    if not math.isfinite(value) or value != round(value):
        return None
    return int(value)


def _command(core: DepthAutopilot, telemetry: TelemetryScheduler, msg: Any) -> int:
    cmd = msg.command
    p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
        if p[0] == ARM_PARAM:
            core.arm()
        elif p[0] == DISARM_PARAM:
            core.disarm()
        else:
            return mavlink.MAV_RESULT_DENIED
        return mavlink.MAV_RESULT_ACCEPTED
    if cmd == mavlink.MAV_CMD_DO_SET_MODE:
        # p1: MAV_MODE_FLAG bits (a uint8 in HEARTBEAT.base_mode), p2: custom mode (a Mode).
        flags, number = _whole(p[0]), _whole(p[1])
        if flags is None or number is None or not 0 <= flags <= BASE_MODE_MAX \
                or not flags & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED
        try:
            mode = Mode(number)
        except ValueError:
            return mavlink.MAV_RESULT_DENIED
        core.set_mode(mode)
        return mavlink.MAV_RESULT_ACCEPTED
    if cmd == mavlink.MAV_CMD_MISSION_START:
        # p1, p2: first and last item. The whole mission is flown; the values must still be items.
        first, last = _whole(p[0]), _whole(p[1])
        if first is None or last is None or first < 0 or last < 0:
            return mavlink.MAV_RESULT_DENIED
        core.set_mode(Mode.AUTO)
        return mavlink.MAV_RESULT_ACCEPTED
    if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
        msg_id, interval = _whole(p[0]), p[1]
        valid = interval in (INTERVAL_OFF, INTERVAL_DEFAULT) or (
            math.isfinite(interval) and 0.0 < interval <= MAX_INTERVAL_US)
        if msg_id is None or not valid or not telemetry.set_interval(msg_id, interval):
            return mavlink.MAV_RESULT_DENIED
        return mavlink.MAV_RESULT_ACCEPTED
    return mavlink.MAV_RESULT_UNSUPPORTED


def handle_command_long(core: DepthAutopilot, telemetry: TelemetryScheduler, mav: mavlink.MAVLink,
                        msg: Any) -> Any:
    """Run one COMMAND_LONG; return its COMMAND_ACK (addressed back to the sender)."""
    try:
        result = _command(core, telemetry, msg)
    except CommandRefusedError as exc:
        result = _RESULT[exc.reason]
    return command_ack(mav, msg, result)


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
