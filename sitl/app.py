"""The SITL process: steps :class:`~sitl.sim.VehicleSim` against an autopilot over MAVLink.

Lockstep, as PX4 does it: at each sensor period the simulator sends ``HIL_SENSOR`` stamped with
simulated ``time_usec``, waits for the ``HIL_ACTUATOR_CONTROLS`` that echoes that time, applies
its heave channel, and only then advances physics by one sensor period. Simulated time comes
from the tick counter, never from the wall clock, so a seeded run is bit-identical however
loaded the machine is. ``speed`` paces the loop (1 = wall clock, 0 = as fast as possible).

If the autopilot stays silent for ``actuator_timeout_s`` (wall), the simulator applies zero
thrust and keeps running in real time, still sending ``HIL_SENSOR``; the first answer that echoes
the latest ``time_usec`` puts it back into lockstep (docs/protocol.md, "Recovery").
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from depthpilot.debug_arrays import SIM_TRUTH
from depthpilot.dialect import mavlink
from depthpilot.link import MavEndpoint, open_endpoint
from depthpilot.wire import (
    HEAVE_CHANNEL,
    HIL_SENSOR_ABS_PRESSURE,
    HIL_SENSOR_RESET,
    HIL_SENSOR_TEMPERATURE,
    SIM_HEARTBEAT_TYPE,
    SITL_COMPID,
    Severity,
    accel_m_s2_to_mg,
    depth_m_to_alt_mm,
    pressure_pa_to_wire_hpa,
    rate_m_s_to_vz_cm_s,
    statustext_bytes,
    wire_control_to_normalized,
)
from sitl.config import SitlConfig
from sitl.sim import VehicleSim

_NINE_ZEROS = (0.0,) * 9
ANSWER_ID = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
GRID_SAMPLES = 2
"""Samples per stage grid (m, c on the half-tick grid), each built while the autopilot computes
(``VehicleSim.prepare``): two samples' grid is built in the exchanges that send no ground truth
(truth goes every other exchange at 50 Hz), so no wait holds both. A second's grid (~0.2-0.3 ms)
stalled one exchange in a hundred; ten samples' (~30-80 us) one in ten (docs/benchmarks.md)."""
SPIN_S = 0.002
"""Busy-poll window while waiting for the lockstep answer (s)."""


@dataclass(kw_only=True)
class SitlOptions:
    """Process options (from the command line)."""

    link_url: str
    speed: float = 1.0
    duration_s: float = math.inf
    actuator_timeout_s: float = 1.0
    truth_rate_hz: float = 50.0
    monitor_url: str | None = None
    stats_path: Path | None = None
    sysid: int = 1
    wait_for_autopilot: bool = True


@dataclass
class SitlStats:
    """What the run measured (written as JSON with ``--stats``)."""

    latencies_ns: list[int] = field(default_factory=list)
    jitter_ns: list[int] = field(default_factory=list)
    exchanges: int = 0
    timeouts: int = 0
    invalid_controls: int = 0
    """Answers whose heave control was not finite or outside [-1, 1] (applied as 0, or clipped)."""
    faults: int = 0
    """Exceptions caught while handling a received message (0 unless there is a bug)."""
    sim_s: float = 0.0
    wall_s: float = 0.0

    def summary(self, sim: VehicleSim) -> dict[str, Any]:
        lat = np.array(self.latencies_ns, dtype=float) / 1000.0
        jit = np.array(self.jitter_ns, dtype=float) / 1000.0
        return {
            "sim_s": self.sim_s,
            "wall_s": self.wall_s,
            "rtf": self.sim_s / self.wall_s if self.wall_s > 0 else math.nan,
            "exchanges": self.exchanges,
            "actuator_timeouts": self.timeouts,
            "invalid_controls": self.invalid_controls,
            "faults": self.faults,
            "step_latency_us_p50": float(np.percentile(lat, 50)) if lat.size else math.nan,
            "step_latency_us_p99": float(np.percentile(lat, 99)) if lat.size else math.nan,
            "jitter_us_p50": float(np.percentile(jit, 50)) if jit.size else math.nan,
            "jitter_us_p99": float(np.percentile(jit, 99)) if jit.size else math.nan,
            "physics_rate_hz": sim.physics_rate_hz,
            "sensor_rate_hz": sim.config.sensor.rate_hz,
            "final_depth_m": sim.plant.depth_m,
        }


class SitlApp:
    """One simulator process. :meth:`run` returns when ``duration_s`` of simulated time passed."""

    def __init__(self, config: SitlConfig, options: SitlOptions, *, link: MavEndpoint | None = None) -> None:
        """``link`` replaces the endpoint opened from ``options.link_url`` (tests inject one)."""
        self.config = config
        self.options = options
        # Stage grids of GRID_SAMPLES samples, each built ahead while the autopilot computes.
        self.sim = VehicleSim(config, grid_ticks=GRID_SAMPLES * max(1, round(config.plant.physics_rate_hz
                                                                             / config.sensor.rate_hz)))
        self.link = link or open_endpoint(options.link_url, sysid=options.sysid, compid=SITL_COMPID)
        self.monitor = (open_endpoint(options.monitor_url, sysid=options.sysid, compid=SITL_COMPID)
                        if options.monitor_url else None)
        self.stats = SitlStats()
        self.command = 0.0
        self.autopilot_alive = False
        self._first = True
        self._last_heartbeat_wall = -math.inf
        # The per-exchange messages go through precompiled encoders (depthpilot.fastcodec: the
        # bytes pymavlink would send, ~3x cheaper); everything else through pymavlink.
        self._sensor_out = self.link.frame_encoder(mavlink.MAVLink_hil_sensor_message)
        self._last_sensor: tuple[Any, ...] = ()
        self._truth_out = [(ep.frame_encoder(mavlink.MAVLink_hil_state_quaternion_message),
                            ep.frame_encoder(mavlink.MAVLink_debug_float_array_message))
                           for ep in (self.link, self.monitor) if ep is not None]
        self._truth_every = max(1, round(config.sensor.rate_hz / options.truth_rate_hz))
        self.stop = False

    # -- messages ------------------------------------------------------------------------------

    def _send_all(self, msg: Any) -> None:
        self.link.send(msg)
        if self.monitor is not None:
            self.monitor.send(msg)

    def _statustext(self, severity: Severity, text: str) -> None:
        self._send_all(self.link.mav.statustext_encode(severity, statustext_bytes(text)))

    def _heartbeat(self, now: float) -> None:
        if now - self._last_heartbeat_wall >= 1.0:
            self._last_heartbeat_wall = now
            self._send_all(self.link.mav.heartbeat_encode(*SIM_HEARTBEAT_TYPE, 0, 0, mavlink.MAV_STATE_ACTIVE))

    def _send_sensor(self) -> int:
        sim = self.sim
        t_usec = sim.time_usec
        pressure_pa = sim.sense_pa()  # the reading's temperature is the configured one
        fields = HIL_SENSOR_TEMPERATURE
        pressure_hpa = math.nan
        temperature = self.config.sensor.temperature_c
        if pressure_pa is not None:
            fields |= HIL_SENSOR_ABS_PRESSURE
            pressure_hpa = pressure_pa_to_wire_hpa(pressure_pa)
        if self._first:
            fields |= HIL_SENSOR_RESET
        # HIL_SENSOR in wire order: time_usec, 9 IMU floats, abs_pressure, diff_pressure,
        # pressure_alt, temperature, fields_updated, id.
        values = (t_usec, *_NINE_ZEROS, pressure_hpa, 0.0, 0.0, temperature, fields, 0)
        self._sensor_out.send(*values)
        self._last_sensor = values
        return t_usec

    def _send_truth(self, t_usec: int) -> None:
        plant = self.sim.plant
        depth_m, rate_m_s, accel_m_s2 = plant.depth_m, plant.heave_rate_m_s, plant.heave_accel_m_s2
        # HIL_STATE_QUATERNION in wire order: time_usec, attitude_quaternion[4], roll/pitch/yaw
        # speed, lat, lon, alt, vx, vy, vz, ind/true airspeed, xacc, yacc, zacc.
        state = (t_usec, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, depth_m_to_alt_mm(depth_m),
                 0, 0, rate_m_s_to_vz_cm_s(rate_m_s), 0, 0, 0, 0, accel_m_s2_to_mg(accel_m_s2))
        # DEBUG_FLOAT_ARRAY in wire order: time_usec, array_id, name, data[58].
        row = (t_usec, SIM_TRUTH.array_id, SIM_TRUTH.wire_name,
               *SIM_TRUTH.encode_row((depth_m, rate_m_s, accel_m_s2, self.sim.thruster.thrust_n,
                                      self.sim.last_disturbance_n)))
        for state_out, row_out in self._truth_out:
            state_out.send(*state)
            row_out.send(*row)

    def _take_answer(self, msg: Any, t_usec: int) -> bool:
        """Whether ``msg`` is the lockstep answer to ``t_usec``; if so, take its heave command.

        Never raises: a malformed message is counted as a fault and ignored (docs/protocol.md).
        """
        try:
            if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
                return False
            if msg.time_usec != t_usec:
                return False  # an answer to an older request (e.g. from before a restart)
            raw = msg.controls[HEAVE_CHANNEL]
            if not -1.0 <= raw <= 1.0:  # also NaN
                self.stats.invalid_controls += 1
            self.command = wire_control_to_normalized(raw)
            return True
        except Exception:
            self.stats.faults += 1
            return False

    def _take_answer_fields(self, values: tuple[Any, ...], t_usec: int) -> bool:
        """:meth:`_take_answer` on HIL_ACTUATOR_CONTROLS' wire-order fields (time_usec, flags,
        controls[16], mode), as the lockstep's hot path reads them (``MavEndpoint.next_item``)."""
        if values[0] != t_usec:
            return False
        raw = values[2 + HEAVE_CHANNEL]
        if not -1.0 <= raw <= 1.0:  # also NaN
            self.stats.invalid_controls += 1
        self.command = wire_control_to_normalized(raw)
        return True

    def _await_answer(self, t_usec: int, sent_ns: int) -> bool:
        """Lockstep wait for the answer to ``t_usec``; False on timeout."""
        deadline = time.perf_counter() + self.options.actuator_timeout_s
        # Work that does not depend on the answer, done while the autopilot computes it.
        self.sim.prepare(self.sim.ticks_per_sample)
        next_item = self.link.next_item
        while True:
            while (item := next_item(ANSWER_ID)) is not None:
                if (self._take_answer_fields(item, t_usec) if type(item) is tuple
                        else self._take_answer(item, t_usec)):
                    self.stats.latencies_ns.append(time.perf_counter_ns() - sent_ns)
                    return True
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                return False
            # Busy-poll only flat out: in real time the answer's wake-up latency does not matter,
            # and a fleet of simulators spinning would eat the machine.
            self.link.wait(remaining, spin_s=SPIN_S if self.options.speed == 0.0 else 0.0)

    # -- main loop -----------------------------------------------------------------------------

    def _wait_for_first_answer(self) -> None:
        """Send the t = 0 sensor message, and repeat the same bytes, until an autopilot answers."""
        t_usec = self._send_sensor()
        while not self.stop:
            if self._await_answer_window(t_usec, 0.2):
                return
            self._heartbeat(time.monotonic())
            self._sensor_out.send(*self._last_sensor)

    def _await_answer_window(self, t_usec: int, window_s: float) -> bool:
        deadline = time.perf_counter() + window_s
        while time.perf_counter() < deadline:
            self.link.wait(deadline - time.perf_counter())
            for msg in self.link.poll():
                if self._take_answer(msg, t_usec):
                    return True
        return False

    def run(self) -> dict[str, Any]:
        """Simulate until ``duration_s``; return the stats summary."""
        opts, sim = self.options, self.sim
        if opts.wait_for_autopilot:
            self._wait_for_first_answer()
            self._send_truth(sim.time_usec)
            self.autopilot_alive = True
            self._first = False
            sim.advance(self.command, sim.ticks_per_sample)
        wall0 = time.perf_counter()
        sim_t0 = sim.time_s
        # Exchanges at t = 0 (above), dt, ..., duration: the same instants the in-process runner
        # records, so both paths can be compared row for row.
        while not self.stop and sim.time_s <= opts.duration_s + 1e-12:
            now = time.perf_counter()
            self._heartbeat(time.monotonic())
            if opts.speed > 0.0 or not self.autopilot_alive:
                speed = opts.speed if opts.speed > 0.0 else 1.0
                due = wall0 + (sim.time_s - sim_t0) / speed
                if due > now:
                    time.sleep(due - now)
                if opts.speed > 0.0:
                    self.stats.jitter_ns.append(int((time.perf_counter() - due) * 1e9))
            sent_ns = time.perf_counter_ns()
            t_usec = self._send_sensor()
            self._first = False
            if (sim.tick // sim.ticks_per_sample) % self._truth_every == 0:
                self._send_truth(t_usec)
            if self.autopilot_alive:
                if self._await_answer(t_usec, sent_ns):
                    self.stats.exchanges += 1
                else:
                    self.stats.timeouts += 1
                    self.autopilot_alive = False
                    self.command = 0.0
                    self._statustext(Severity.CRITICAL, "autopilot silent: zero thrust")
                    # Free-running from here: re-anchor the real-time pacing.
                    wall0, sim_t0 = time.perf_counter(), sim.time_s
            else:
                for msg in self.link.poll():
                    if self._take_answer(msg, t_usec):
                        self.autopilot_alive = True
                        self._statustext(Severity.NOTICE, "autopilot back: lockstep")
                        wall0, sim_t0 = time.perf_counter(), sim.time_s
                        break
            if sim.time_s >= opts.duration_s - 1e-12:
                break
            sim.advance(self.command, sim.ticks_per_sample)
        self.stats.sim_s = sim.time_s - sim_t0
        self.stats.wall_s = time.perf_counter() - wall0
        summary = self.stats.summary(sim)
        if opts.stats_path is not None:
            opts.stats_path.write_text(json.dumps(summary, indent=2))
        return summary

    def close(self) -> None:
        self.link.close()
        if self.monitor is not None:
            self.monitor.close()
