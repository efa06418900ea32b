"""Read depthpilot telemetry back from a tlog with pymavlink (the demo's quick analysis).

Rows come from the float32 DEBUG_FLOAT_ARRAY streams ``ctrl`` (autopilot internals, 50 Hz)
and ``sim_truth`` (SITL ground truth, forwarded), joined on ``time_usec`` (simulated time).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from autopilot.telemetry import CTRL_FIELDS
from depthpilot.wire import SIM_TRUTH_NAME

TRUTH_FIELDS = ("depth_m", "heave_rate_m_s", "heave_accel_m_s2", "thrust_applied_n", "disturbance_n")


@dataclass(frozen=True)
class FlightLog:
    """Joined rows: ``time_s`` (simulated), ctrl fields and truth fields (NaN where missing)."""

    time_s: np.ndarray
    ctrl: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]


def read_flight(path: Path) -> FlightLog:
    """Parse ``path`` (tlog) and join the ctrl and truth streams of the (last) simulator run."""
    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    ctrl_rows: dict[int, list[float]] = {}
    truth_rows: dict[int, list[float]] = {}
    truth_name = SIM_TRUTH_NAME.decode()
    try:
        while True:
            msg = conn.recv_match(type="DEBUG_FLOAT_ARRAY")
            if msg is None:
                break
            if msg.name == "ctrl":
                ctrl_rows[msg.time_usec] = list(msg.data[:len(CTRL_FIELDS)])
            elif msg.name == truth_name:
                truth_rows[msg.time_usec] = list(msg.data[:len(TRUTH_FIELDS)])
    finally:
        conn.close()
    times = np.array(sorted(ctrl_rows), dtype=np.int64)
    ctrl = np.array([ctrl_rows[t] for t in times]).reshape(len(times), len(CTRL_FIELDS))
    truth = np.array([truth_rows.get(int(t), [np.nan] * len(TRUTH_FIELDS)) for t in times]).reshape(
        len(times), len(TRUTH_FIELDS))
    return FlightLog(times / 1e6, {name: ctrl[:, i] for i, name in enumerate(CTRL_FIELDS)},
                     {name: truth[:, i] for i, name in enumerate(TRUTH_FIELDS)})
