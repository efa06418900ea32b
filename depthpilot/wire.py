"""Unit conversions at the MAVLink boundary, shared by every side of the link.

Inside depthpilot everything is SI (Pa, m, N, s). MAVLink carries pressure in hPa and actuator
commands as normalized floats, both as float32. These functions are the only place such
conversions happen; the in-process (``--fast``) path calls them too, so it sees exactly the
float32 rounding the real link applies.
"""

from __future__ import annotations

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
