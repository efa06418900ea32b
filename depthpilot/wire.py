"""The wire contract: ids, modes, severities, flags, ports, Zenoh keys and every unit conversion.

Inside depthpilot everything is SI (Pa, m, m/s, m/s^2, N, s, degC). MAVLink carries hPa, mm,
cm/s, mG, cdegC, us, ms, degE7 and normalized actuator commands, mostly as float32. The
functions here are the only place such conversions happen (docs/protocol.md); the in-process
path calls them too, so it sees exactly the rounding the real link applies. Nothing outside
``depthpilot/`` writes a MAVLink number, an id or a unit factor.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass
from typing import Any

from depthpilot.dialect import mavlink

# --- physical constants shared by the simulator and the estimator --------------------------------

STANDARD_GRAVITY_M_S2 = 9.80665
STANDARD_ATMOSPHERE_PA = 101_325.0

# --- float32: the resolution of most MAVLink fields ---------------------------------------------

_F32 = struct.Struct("<f")


FLOAT32_MAX = 3.4028234663852886e38


def float32(value: float) -> float:
    """``value`` rounded to the float32 the wire carries (+-inf beyond float32's range)."""
    try:
        return float(_F32.unpack(_F32.pack(value))[0])
    except OverflowError:
        return math.copysign(math.inf, value)


def packable(value: float) -> float:
    """``value`` for a float32 field: itself, or +-inf beyond float32's range (pymavlink would
    raise on packing it). NaN passes. Cheap enough for every telemetry field."""
    if -FLOAT32_MAX <= value <= FLOAT32_MAX or value != value:
        return value
    return math.copysign(math.inf, value)


# --- units ---------------------------------------------------------------------------------------

PA_PER_HPA = 100.0
USEC_PER_S = 1_000_000
USEC_PER_MS = 1_000
MM_PER_M = 1000.0
CM_S_PER_M_S = 100.0
CM_PER_M = 100.0
MG_PER_M_S2 = 1000.0 / STANDARD_GRAVITY_M_S2
CDEG_PER_DEG = 100.0
DEG_E7_PER_DEG = 1e7
LOCAL_XY_PER_M = 1e4
"""MISSION_ITEM_INT x/y in local frames: metres * 1e4."""

_INT16 = (-(2**15), 2**15 - 1)
_INT32 = (-(2**31), 2**31 - 1)


def _clamp_int(value: float, bounds: tuple[int, int]) -> int:
    if not math.isfinite(value):
        return 0
    return max(bounds[0], min(bounds[1], round(value)))


def usec_to_s(time_usec: Any) -> Any:
    """Microseconds (``time_usec``, tlog stamps; int, float or numpy array) to seconds."""
    return time_usec / USEC_PER_S


def usec_to_boot_ms(time_usec: int) -> int:
    """``time_boot_ms`` (uint32, wraps after 49.7 days) from microseconds."""
    return (time_usec // USEC_PER_MS) & 0xFFFF_FFFF


def pressure_pa_to_wire_hpa(pressure_pa: float) -> float:
    """Absolute pressure (Pa) to the float32 hPa of HIL_SENSOR.abs_pressure / SCALED_PRESSURE."""
    return float32(pressure_pa / PA_PER_HPA)


def wire_hpa_to_pressure_pa(pressure_hpa: float) -> float:
    """HIL_SENSOR.abs_pressure (hPa) back to pascals."""
    return float(pressure_hpa) * PA_PER_HPA


def temperature_c_to_cdeg(temperature_c: float) -> int:
    """SCALED_PRESSURE.temperature (cdegC, int16); non-finite as 0."""
    return _clamp_int(temperature_c * CDEG_PER_DEG, _INT16)


def thrust_n_to_wire_control(thrust_n: float, full_thrust_n: float) -> float:
    """Heave thrust (N, + down) to the normalized float32 actuator value in [-1, 1].

    ``full_thrust_n`` is the thruster's full scale (the thrust at +1); non-finite thrust as 0.
    """
    if not math.isfinite(thrust_n):
        return 0.0
    return float32(max(-1.0, min(1.0, thrust_n / full_thrust_n)))


def wire_control_to_normalized(control: float) -> float:
    """A received normalized actuator value, clamped to [-1, 1]; non-finite as 0 (no thrust)."""
    if not math.isfinite(control):
        return 0.0
    return max(-1.0, min(1.0, control))


def depth_m_to_alt_mm(depth_m: float) -> int:
    """HIL_STATE_QUATERNION.alt (mm, up) from depth (m, down), clamped to int32."""
    return _clamp_int(-depth_m * MM_PER_M, _INT32)


def rate_m_s_to_vz_cm_s(rate_m_s: float) -> int:
    """HIL_STATE_QUATERNION.vz (cm/s, NED down) from heave rate (m/s, down), clamped to int16."""
    return _clamp_int(rate_m_s * CM_S_PER_M_S, _INT16)


def accel_m_s2_to_mg(accel_m_s2: float) -> int:
    """HIL_STATE_QUATERNION.zacc (mG) from acceleration (m/s^2), clamped to int16."""
    return _clamp_int(accel_m_s2 * MG_PER_M_S2, _INT16)


# --- ids -------------------------------------------------------------------------------------

VEHICLE_SYSID_DEFAULT = 1
AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
SITL_COMPID = 200
"""The simulator is a component of the vehicle's system (a user-range component id)."""
GROUND_SYSID = 255
"""The ground station's system id (MAVProxy's and QGroundControl's default)."""
GROUND_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER
BROADCAST = 0
"""target_system / target_component 0: every system / component."""


def addressed_to(msg: Any, sysid: int, compid: int) -> bool:
    """Whether ``msg`` is for (``sysid``, ``compid``): its targets are ours or broadcast (0).

    Messages without target fields (telemetry) count as broadcast.
    """
    system = getattr(msg, "target_system", BROADCAST)
    component = getattr(msg, "target_component", BROADCAST)
    return system in (BROADCAST, sysid) and component in (BROADCAST, compid)


# --- modes, failsafes, severities ----------------------------------------------------------------


class Mode(enum.Enum):
    """Flight modes. The values are the 'ctrl' array's ``mode`` codes; on the wire a mode is its
    HEARTBEAT custom_mode (:func:`custom_mode`), in PX4's layout (docs/protocol.md, "Modes").

    DISARMED (zero thrust), DEPTH_HOLD (hold the depth at entry), AUTO (fly the mission),
    GUIDED (go to an external depth setpoint), SURFACE (closed-loop ascent to 0 m, then hold it).
    """

    DISARMED = 0
    DEPTH_HOLD = 1
    AUTO = 2
    GUIDED = 3
    SURFACE = 4


# PX4's custom_mode layout (px4_custom_mode.h): main mode in bits 16-23, sub mode in bits 24-31.
# MAVSDK decodes any autopilot that is not ArduPilot this way and sets modes with DO_SET_MODE
# param2 = main, param3 = sub (docs/protocol.md, "Modes": why we use it).
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_AUTO_READY = 1
PX4_SUB_AUTO_LOITER = 3
PX4_SUB_AUTO_MISSION = 4
PX4_SUB_AUTO_RTL = 5


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of PX4 main mode ``main`` and sub mode ``sub``."""
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


@dataclass(frozen=True, slots=True)
class ModeInfo:
    """How one mode is named and numbered for ground stations (AVAILABLE_MODES, CURRENT_MODE)."""

    mode: Mode
    custom_mode: int
    """HEARTBEAT.custom_mode."""
    standard_mode: int
    """MAV_STANDARD_MODE (0: not a standard mode)."""
    selectable: bool
    """A ground station may select it by a mode command (else MAV_MODE_PROPERTY_NOT_USER_SELECTABLE)."""

    @property
    def name(self) -> str:
        return self.mode.name


MODES: tuple[ModeInfo, ...] = (
    ModeInfo(Mode.DEPTH_HOLD, px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER),
             mavlink.MAV_STANDARD_MODE_ALTITUDE_HOLD, True),
    ModeInfo(Mode.AUTO, px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_MISSION),
             mavlink.MAV_STANDARD_MODE_MISSION, True),
    ModeInfo(Mode.GUIDED, px4_custom_mode(PX4_MAIN_OFFBOARD), mavlink.MAV_STANDARD_MODE_NON_STANDARD, True),
    ModeInfo(Mode.SURFACE, px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL),
             mavlink.MAV_STANDARD_MODE_SAFE_RECOVERY, True),
    ModeInfo(Mode.DISARMED, px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_READY),
             mavlink.MAV_STANDARD_MODE_NON_STANDARD, False),
)
"""Every mode, in AVAILABLE_MODES order (mode_index = position + 1). DISARMED is reported but not
selectable: arming and disarming are MAV_CMD_COMPONENT_ARM_DISARM."""

_BY_MODE = {info.mode: info for info in MODES}
_BY_CUSTOM = {info.custom_mode: info for info in MODES}
_BY_STANDARD = {info.standard_mode: info for info in MODES
                if info.standard_mode != mavlink.MAV_STANDARD_MODE_NON_STANDARD}


def mode_info(mode: Mode) -> ModeInfo:
    return _BY_MODE[mode]


def custom_mode(mode: Mode) -> int:
    """HEARTBEAT.custom_mode of ``mode``."""
    return _BY_MODE[mode].custom_mode


def mode_from_custom(custom: float | int) -> Mode | None:
    """The mode a received custom_mode (HEARTBEAT, DO_SET_MODE) names, or None."""
    try:
        info = _BY_CUSTOM.get(int(custom))
    except (ValueError, OverflowError):
        return None
    return info.mode if info is not None else None


def mode_from_standard(standard_mode: int) -> Mode | None:
    """The mode implementing MAV_STANDARD_MODE ``standard_mode``, or None."""
    info = _BY_STANDARD.get(standard_mode)
    return info.mode if info is not None else None


LEGACY_CUSTOM_MODES = {0: Mode.DISARMED, 1: Mode.DEPTH_HOLD, 2: Mode.AUTO, 3: Mode.GUIDED}
"""custom_mode numbers before issue 11 (logs recorded then still name their modes)."""


def mode_name(custom: float | int) -> str:
    """The mode's name for a received custom_mode (also the pre-issue-11 numbers), or the number."""
    mode = mode_from_custom(custom)
    if mode is None:
        try:
            mode = LEGACY_CUSTOM_MODES.get(int(custom))
        except (ValueError, OverflowError, TypeError):
            mode = None
    return mode.name if mode is not None else str(custom)


def set_mode_params(mode: Mode) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE param1..3 selecting ``mode``: flags, PX4 main mode, sub mode (as MAVSDK)."""
    custom = custom_mode(mode)
    return (float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(custom >> 16 & 0xFF),
            float(custom >> 24 & 0xFF))


class Failsafe(enum.Flag):
    """Active failsafes; the value is the 'ctrl' array's ``failsafe`` field."""

    NONE = 0
    SENSOR = enum.auto()
    DEPTH_LIMIT = enum.auto()


class Severity(enum.IntEnum):
    """STATUSTEXT severities used here (MAV_SEVERITY)."""

    CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
    WARNING = mavlink.MAV_SEVERITY_WARNING
    NOTICE = mavlink.MAV_SEVERITY_NOTICE
    INFO = mavlink.MAV_SEVERITY_INFO


STATUSTEXT_MAX_LEN = 50


def statustext_bytes(text: str) -> bytes:
    """STATUSTEXT.text: ASCII (others replaced), at most 50 bytes."""
    return text.encode("ascii", "replace")[:STATUSTEXT_MAX_LEN]


def base_mode(mode: Mode) -> int:
    """HEARTBEAT base_mode flags for ``mode``."""
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if mode is not Mode.DISARMED:
        flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if mode in (Mode.AUTO, Mode.SURFACE):
        flags |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    if mode is Mode.GUIDED:
        flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    return flags


ARM_PARAM = 1.0
"""MAV_CMD_COMPONENT_ARM_DISARM param1: arm."""
DISARM_PARAM = 0.0
"""MAV_CMD_COMPONENT_ARM_DISARM param1: disarm."""


def is_armed(base_mode_flags: int) -> bool:
    """Whether a received HEARTBEAT.base_mode says armed."""
    return bool(base_mode_flags & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


VEHICLE_TYPE = mavlink.MAV_TYPE_SUBMARINE
AUTOPILOT_TYPE = mavlink.MAV_AUTOPILOT_GENERIC


def system_status(mode: Mode, failsafe: Failsafe) -> int:
    """HEARTBEAT system_status: CRITICAL in a failsafe, ACTIVE armed, STANDBY disarmed."""
    if failsafe:
        return int(mavlink.MAV_STATE_CRITICAL)
    return int(mavlink.MAV_STATE_ACTIVE if mode is not Mode.DISARMED else mavlink.MAV_STATE_STANDBY)


# --- the SITL <-> autopilot link (docs/protocol.md) ----------------------------------------------
# MAVLink 2, dialect "common", PX4's HIL message set. The autopilot binds the simulator port and
# answers whoever sent the last HIL_SENSOR, so either side can restart without the other.

SIM_PORT_DEFAULT = 14620
"""UDP port of the simulator link on loopback (PX4 uses TCP 4560, ArduPilot 5760/14550)."""
AUTOPILOT_SIM_URL_DEFAULT = f"udpin:127.0.0.1:{SIM_PORT_DEFAULT}"
SITL_URL_DEFAULT = f"udpout:127.0.0.1:{SIM_PORT_DEFAULT}"

HEAVE_CHANNEL = 0
"""HIL_ACTUATOR_CONTROLS.controls[0]: heave thrust, normalized to [-1, 1], +1 = full thrust down."""
ACTUATOR_CHANNELS = 16
"""HIL_ACTUATOR_CONTROLS.controls length."""
ACTUATOR_OUTPUTS = 32
"""ACTUATOR_OUTPUT_STATUS.actuator length."""
ACTUATOR_ACTIVE = 1 << HEAVE_CHANNEL
"""ACTUATOR_OUTPUT_STATUS.active bitmask: only the heave thruster."""
UNKNOWN_CURRENT = -1
"""SYS_STATUS current_battery / battery_remaining: not measured."""
UINT16_MAX = 0xFFFF
"""Where SYS_STATUS error counters saturate."""

MAX_PRESSURE_HPA = 1.2e6
"""Largest HIL_SENSOR.abs_pressure taken as a reading (hPa): ~11,900 m of sea water, deeper than
any ocean. Non-finite, negative or larger values are dropped and counted by the autopilot."""
MAX_HIL_TIME_USEC = 2**53
"""Largest HIL_SENSOR.time_usec taken as a time (~285 years; beyond it microseconds are no longer
exact as float seconds). A later stamp is garbage: the message is dropped and counted."""
HIL_SENSOR_ABS_PRESSURE = mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE
HIL_SENSOR_TEMPERATURE = mavlink.HIL_SENSOR_UPDATED_TEMPERATURE
HIL_SENSOR_RESET = mavlink.HIL_SENSOR_UPDATED_RESET
"""First message of a (re)started simulator."""
HIL_ACTUATOR_LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
LOCKSTEP_MESSAGES = (mavlink.MAVLink_hil_sensor_message, mavlink.MAVLink_hil_actuator_controls_message,
                     mavlink.MAVLink_hil_state_quaternion_message, mavlink.MAVLink_debug_float_array_message)
"""What crosses the simulator link every exchange (the lockstep pair) or every other (ground
truth): packed and parsed by :mod:`depthpilot.fastcodec`, bit for bit as pymavlink would."""

SIM_HEARTBEAT_TYPE = (mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID)
"""HEARTBEAT type and autopilot of the simulator component."""

# --- the ground link over Eclipse Zenoh (docs/protocol.md, "Ground link") ----------------------
# One raw MAVLink 2 frame per sample. The autopilot publishes on .../mavlink/out what it sends,
# takes frames for it from .../mavlink/in, and holds the liveliness token .../alive.

ZENOH_PREFIX = "depthpilot/vehicle"
ZENOH_PORT_DEFAULT = 7447
ZENOH_LISTEN_DEFAULT = f"tcp/127.0.0.1:{ZENOH_PORT_DEFAULT}"
"""Where the autopilot listens and the ground connects by default (loopback only)."""


def key_mavlink_out(sysid: int | str) -> str:
    """Frames the vehicle sends (telemetry, ACKs, mission and parameter replies)."""
    return f"{ZENOH_PREFIX}/{sysid}/mavlink/out"


def key_mavlink_in(sysid: int | str) -> str:
    """Frames for the vehicle (commands, mission and parameter requests)."""
    return f"{ZENOH_PREFIX}/{sysid}/mavlink/in"


def key_alive(sysid: int | str) -> str:
    """Liveliness token of a running autopilot."""
    return f"{ZENOH_PREFIX}/{sysid}/alive"


def sysid_from_key(key: str) -> int | None:
    """The sysid in a ``depthpilot/vehicle/<sysid>/...`` key, or None."""
    parts = key.split("/")
    if len(parts) >= 3 and parts[0] + "/" + parts[1] == ZENOH_PREFIX and parts[2].isdigit():
        return int(parts[2])
    return None
