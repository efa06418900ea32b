"""A tlog written from an in-process flight, frame for frame as the stack would log it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from autopilot.supervisor import AutopilotStep
from autopilot.telemetry import TelemetryRates, TelemetryScheduler, heartbeat
from depthpilot.debug_arrays import SIM_TRUTH
from depthpilot.dialect import mavlink
from depthpilot.wire import AUTOPILOT_COMPID, SITL_COMPID, USEC_PER_S, VEHICLE_SYSID_DEFAULT
from ground.tlog import TlogWriter
from sitl.sim import VehicleSim

TLOG_EPOCH_US = 1_767_225_600_000_000
"""Wall stamp of simulated t = 0 in a tlog written here (2026-01-01 UTC): fixed, so the same
flight writes the same file every time."""


class TlogSink:
    """``on_step`` of :func:`harness.inprocess.run_inprocess`: encodes each step with the autopilot's
    own telemetry encoder (the fast streams at the control rate: SCALED_PRESSURE,
    ACTUATOR_OUTPUT_STATUS, 'ctrl'...), HEARTBEAT at 1 Hz and the simulator's 'sim_truth' array."""

    def __init__(
        self,
        path: Path,
        control_rate_hz: float,
        sysid: int = VEHICLE_SYSID_DEFAULT,
        epoch_us: int = TLOG_EPOCH_US,
    ) -> None:
        self.writer = TlogWriter(path)
        self.epoch_us = epoch_us
        self.ap = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPID)
        self.ap.robust_parsing = True
        self.sim = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=SITL_COMPID)
        self.telemetry = TelemetryScheduler(self.ap, TelemetryRates(fast_hz=control_rate_hz))
        self._next_heartbeat_us = 0

    def _write(self, mav: Any, msg: Any, time_usec: int) -> None:
        self.writer.write(msg.pack(mav), self.epoch_us + time_usec)
        mav.seq = (mav.seq + 1) % 256  # as MAVLink.send does: readers count gaps by sequence

    def __call__(self, sim: VehicleSim, step: AutopilotStep, pressure_pa: float | None) -> None:
        t_usec = sim.time_usec
        truth = sim.truth()
        data = SIM_TRUTH.encode_row(
            (
                truth.depth_m,
                truth.heave_rate_m_s,
                truth.heave_accel_m_s2,
                sim.thruster.thrust_n,
                sim.last_disturbance_n,
            )
        )
        self._write(
            self.sim,
            self.sim.debug_float_array_encode(t_usec, SIM_TRUTH.wire_name, SIM_TRUTH.array_id, data),
            t_usec,
        )
        if t_usec >= self._next_heartbeat_us:
            self._write(self.ap, heartbeat(self.ap, step.mode, step.failsafe), t_usec)
            self._next_heartbeat_us = (t_usec // USEC_PER_S + 1) * USEC_PER_S
        for msg in self.telemetry.messages(t_usec, step, pressure_pa, 15.0, 0):
            self._write(self.ap, msg, t_usec)

    def close(self) -> None:
        self.writer.close()
