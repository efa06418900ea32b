"""Ground-station commands: COMMAND_LONG / SET_POSITION_TARGET_LOCAL_NED to the autopilot core.

Every COMMAND_LONG addressed to us is answered by one COMMAND_ACK; a refused command changes
nothing and carries the MAV_RESULT that says why:

* MAV_RESULT_ACCEPTED: done (or queued for the next control step).
* MAV_RESULT_TEMPORARILY_REJECTED: not now (no depth estimate yet, sensor failsafe active).
* MAV_RESULT_DENIED: not allowed (not armed, no mission, depth beyond the limit, bad mode).
* MAV_RESULT_UNSUPPORTED: a command this autopilot does not implement.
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
        flags, number = _whole(p[0]), _whole(p[1])
        if flags is None or number is None or not flags & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED
        try:
            mode = Mode(number)
        except ValueError:
            return mavlink.MAV_RESULT_DENIED
        core.set_mode(mode)
        return mavlink.MAV_RESULT_ACCEPTED
    if cmd == mavlink.MAV_CMD_MISSION_START:
        core.set_mode(Mode.AUTO)
        return mavlink.MAV_RESULT_ACCEPTED
    if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
        msg_id = _whole(p[0])
        if msg_id is None or not telemetry.set_interval(msg_id, p[1]):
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
    return mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())


GUIDED_Z_ONLY = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE


def handle_position_target(core: DepthAutopilot, msg: Any) -> bool:
    """SET_POSITION_TARGET_LOCAL_NED with a z position (MAV_FRAME_LOCAL_NED): guided depth."""
    if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED or msg.type_mask & GUIDED_Z_ONLY:
        return False
    try:
        core.set_guided_depth(msg.z)
    except CommandRefusedError:
        return False
    return True
