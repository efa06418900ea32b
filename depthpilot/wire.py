"""Unit conversions at the MAVLink boundary, shared by every side of the link.

Inside depthpilot everything is SI (Pa, m, N, s). MAVLink carries pressure in hPa and actuator
commands as normalized floats, both as float32. These functions are the only place such
conversions happen; the in-process (``--fast``) path calls them too, so it sees exactly the
float32 rounding the real link applies.
"""

from __future__ import annotations

import math

import numpy as np

PA_PER_HPA = 100.0


def pressure_pa_to_wire_hpa(pressure_pa: float) -> float:
    """Absolute pressure (Pa) to the float32 hPa value HIL_SENSOR.abs_pressure carries."""
    return float(np.float32(pressure_pa / PA_PER_HPA))


def wire_hpa_to_pressure_pa(pressure_hpa: float) -> float:
    """HIL_SENSOR.abs_pressure (hPa) back to pascals."""
    return float(pressure_hpa) * PA_PER_HPA


def thrust_n_to_wire_control(thrust_n: float, max_thrust_n: float) -> float:
    """Heave thrust (N, + down) to the normalized float32 HIL_ACTUATOR_CONTROLS value in [-1, 1]."""
    return float(np.float32(max(-1.0, min(1.0, thrust_n / max_thrust_n))))


# --- The SITL <-> autopilot link (docs/protocol.md) ----------------------------------------------
# MAVLink 2, dialect "common", PX4's HIL message set. The autopilot binds the simulator port and
# answers whoever sent the last HIL_SENSOR, so either side can restart without the other.

MAVLINK_DIALECT = "common"
SIM_PORT_DEFAULT = 14620
"""UDP port of the simulator link on loopback (PX4 uses TCP 4560, ArduPilot 5760/14550)."""
AUTOPILOT_SIM_URL_DEFAULT = f"udpin:127.0.0.1:{SIM_PORT_DEFAULT}"
SITL_URL_DEFAULT = f"udpout:127.0.0.1:{SIM_PORT_DEFAULT}"

VEHICLE_SYSID_DEFAULT = 1
AUTOPILOT_COMPID = 1  # MAV_COMP_ID_AUTOPILOT1
SITL_COMPID = 200
"""The simulator is a component of the vehicle's system."""
GROUND_SYSID = 255

HEAVE_CHANNEL = 0
"""HIL_ACTUATOR_CONTROLS.controls[0]: heave thrust, normalized to [-1, 1], +1 = full thrust down."""

HIL_SENSOR_ABS_PRESSURE = 1 << 9  # HIL_SENSOR_UPDATED_ABS_PRESSURE
HIL_SENSOR_TEMPERATURE = 1 << 12  # HIL_SENSOR_UPDATED_TEMPERATURE
HIL_SENSOR_RESET = 1 << 31  # HIL_SENSOR_UPDATED_RESET: first message of a (re)started simulator
HIL_ACTUATOR_LOCKSTEP = 1  # HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP

SIM_TRUTH_NAME = b"sim_truth"
"""DEBUG_FLOAT_ARRAY the SITL sends next to HIL_STATE_QUATERNION, float32 ground truth:
[depth_m, heave_rate_m_s, heave_accel_m_s2, thrust_applied_n, disturbance_n]. For logs only."""
SIM_TRUTH_ARRAY_ID = 1

CTRL_ARRAY_NAME = b"ctrl"
CTRL_ARRAY_ID = 2
CTRL_FIELDS = ("thrust_n", "s", "s_dot", "k1", "k2", "theta1", "theta2", "depth_est_m",
               "rate_est_m_s", "accel_est_m_s2", "depth_ref_m", "rate_ref_m_s", "accel_ref_m_s2",
               "mode", "failsafe", "var_depth_m2", "var_rate_m2_s2", "var_accel_m2_s4")
"""DEBUG_FLOAT_ARRAY 'ctrl' data[0..17] (float32); NaN where not flying (variances: NaN without a
covariance, e.g. the ESO)."""

TRUTH_FIELDS = ("depth_m", "heave_rate_m_s", "heave_accel_m_s2", "thrust_applied_n", "disturbance_n")
"""DEBUG_FLOAT_ARRAY 'sim_truth' data[0..4] (float32), see SIM_TRUTH_NAME."""

M_TO_MM = 1000.0
M_S_TO_CM_S = 100.0
MG_PER_M_S2 = 1000.0 / 9.80665


def depth_m_to_alt_mm(depth_m: float) -> int:
    """HIL_STATE_QUATERNION.alt (mm, up) from depth (m, down), clamped to int32."""
    return max(-(2**31), min(2**31 - 1, round(-depth_m * M_TO_MM)))


def rate_m_s_to_vz_cm_s(rate_m_s: float) -> int:
    """HIL_STATE_QUATERNION.vz (cm/s, NED down) from heave rate (m/s, down), clamped to int16."""
    return max(-32768, min(32767, round(rate_m_s * M_S_TO_CM_S)))


def accel_m_s2_to_mg(accel_m_s2: float) -> int:
    """HIL_STATE_QUATERNION.zacc (mG) from acceleration (m/s^2), clamped to int16."""
    return max(-32768, min(32767, round(accel_m_s2 * MG_PER_M_S2)))


def wire_control_to_thrust_n(control: float, max_thrust_n: float) -> float:
    """Normalized HIL_ACTUATOR_CONTROLS value to thrust (N); non-finite counts as 0."""
    if not math.isfinite(control):
        return 0.0
    return max(-1.0, min(1.0, control)) * max_thrust_n


# --- The ground link over Eclipse Zenoh (docs/protocol.md, "Ground link") ----------------------
# One raw MAVLink 2 frame per sample. The autopilot publishes on .../mavlink/out what it sends,
# takes frames for it from .../mavlink/in, and holds the liveliness token .../alive.

ZENOH_PREFIX = "depthpilot/vehicle"
ZENOH_LISTEN_DEFAULT = "tcp/127.0.0.1:7447"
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
