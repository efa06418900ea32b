"""The autopilot process: :class:`~autopilot.supervisor.DepthAutopilot` on a MAVLink link.

It binds the simulator link, answers every ``HIL_SENSOR`` with ``HIL_ACTUATOR_CONTROLS`` stamped
with the same ``time_usec`` (lockstep), runs a control step whenever a control period of
simulated time has passed, and publishes telemetry (``--gcs``) scheduled on simulated time.
The ground-truth ``HIL_STATE_QUATERNION`` from the simulator is forwarded to telemetry and never
reaches the controller.

Wall clock is read here only for HEARTBEAT (1 Hz) and the link watchdog: no simulator message
for ``failsafe.link_timeout_s`` raises the sensor failsafe. A simulator restart (its time going
backwards, or the RESET flag) resets the estimator; the mode logic survives it.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from autopilot.commands import handle_command_long, handle_position_target
from autopilot.config import AutopilotConfig
from autopilot.mission_protocol import MissionServer
from autopilot.mission_store import load_mission_file, save_mission_file
from autopilot.params import PARAM_MESSAGES, ParamStore, handle_param_message
from autopilot.supervisor import CommandRefusedError, DepthAutopilot, Event, Failsafe, Mission, Mode, boot
from autopilot.telemetry import TelemetryRates, TelemetryScheduler, heartbeat
from depthpilot.debug_arrays import SIM_TRUTH
from depthpilot.files import PersistError
from depthpilot.link import MavEndpoint, open_endpoint
from depthpilot.missions import MissionItem, MissionItemError, MissionResult, decode_items
from depthpilot.wire import (
    ACTUATOR_CHANNELS,
    AUTOPILOT_COMPID,
    HEAVE_CHANNEL,
    HIL_ACTUATOR_LOCKSTEP,
    HIL_SENSOR_ABS_PRESSURE,
    HIL_SENSOR_RESET,
    USEC_PER_S,
    Severity,
    addressed_to,
    base_mode,
    statustext_bytes,
    thrust_n_to_wire_control,
    usec_to_s,
    wire_hpa_to_pressure_pa,
)
from depthpilot.zenoh_link import ZenohOptions, ZenohVehicleEndpoint

SPIN_S = 0.001
"""Busy-poll window before sleeping on the simulator link (s): in fast lockstep the next
HIL_SENSOR arrives within ~100 us; in real time this costs ~10 % of a core at 100 Hz."""


@dataclass(kw_only=True)
class AutopilotOptions:
    """Process options (from the command line)."""

    sim_url: str
    gcs_url: str | None = None
    zenoh: ZenohOptions | None = None
    """Ground link over Zenoh (None: no Zenoh session)."""
    sysid: int = 1
    arm: bool = False
    mode: Mode | None = None
    mission: Mission | None = None
    telemetry: TelemetryRates = field(default_factory=TelemetryRates)
    params_file: Path | None = None
    """Where accepted parameter changes persist (None: not persisted)."""
    mission_file: Path | None = None
    """Where the accepted mission persists, restored at start-up (None: not persisted)."""
    signing_key: bytes | None = None
    """MAVLink 2 signing key of the ground links: only correctly signed requests are accepted."""


class AutopilotApp:
    """One autopilot process; :meth:`run_once` handles whatever arrived within ``timeout_s``.

    ``sim_link`` and ``ground_links`` replace the links opened from ``options`` (the fuzz harness
    and tests inject :class:`~depthpilot.link.MemoryTransport` endpoints, so they run this class's
    own dispatch).
    """

    def __init__(self, config: AutopilotConfig, options: AutopilotOptions, *,
                 sim_link: MavEndpoint | None = None, ground_links: list[Any] | None = None) -> None:
        self.config = config
        self.options = options
        self.params = ParamStore(config, options.telemetry, options.params_file)
        config = self.config = self.params.config  # saved parameters apply from the start
        self._param_changes = self.params.change_count
        self.core: DepthAutopilot = boot(config, options.mission, arm=options.arm, mode=options.mode)
        self.sim = sim_link or open_endpoint(options.sim_url, sysid=options.sysid, compid=AUTOPILOT_COMPID)
        self.links: list[Any] = []
        """Ground links (Zenoh, plain MAVLink): telemetry goes to all, requests come from any."""
        if ground_links is not None:
            self.links.extend(ground_links)
        else:
            if options.zenoh is not None:
                self.links.append(ZenohVehicleEndpoint(options.zenoh, sysid=options.sysid,
                                                       compid=AUTOPILOT_COMPID,
                                                       signing_key=options.signing_key))
            if options.gcs_url:
                self.links.append(open_endpoint(options.gcs_url, sysid=options.sysid,
                                                compid=AUTOPILOT_COMPID, signing_key=options.signing_key))
        # A message is built once (with this encoder) and packed by each link with its own seq.
        self.mav = self.sim.mav
        self.telemetry = TelemetryScheduler(self.mav, self.params.telemetry, config.model.full_thrust_n)
        self._boot_events: list[Event] = []
        saved = load_mission_file(options.mission_file) if options.mission_file else ()
        self.missions = MissionServer(self.mav, system_id=options.sysid, component_id=AUTOPILOT_COMPID,
                                      commit=self._commit_mission, items=saved)
        if saved and options.mission is None:
            try:
                self.core.set_mission(Mission.from_legs(decode_items(saved, config.depth_limit_m)))
            except (MissionItemError, CommandRefusedError) as exc:
                self.core.drain_events()
                self._boot_events = [Event(Severity.WARNING, f"saved mission refused: {exc}"[:50])]
        self._mission_link: Any = None
        self.period_usec = round(USEC_PER_S / config.control_rate_hz)
        self.command = 0.0
        self._next_control_usec: int | None = None
        self._last_time_usec: int | None = None
        self._pending_pressure_pa: float | None = None
        self._pending_temperature_c = math.nan
        self._last_sim_wall: float | None = None
        self._sim_speed = 1.0
        """Moving average of simulated seconds per wall second, from HIL_SENSOR arrivals."""
        self._link_lost = False
        self._last_heartbeat = -math.inf
        self.steps = 0
        self._answer = self.sim.mav.hil_actuator_controls_encode(0, [0.0] * ACTUATOR_CHANNELS, 0,
                                                                 HIL_ACTUATOR_LOCKSTEP)
        self.stop = False

    # -- output ----------------------------------------------------------------------------------

    def publish(self, msg: Any) -> None:
        """Telemetry out, to every ground link."""
        for link in self.links:
            link.send(msg)

    def _announce(self, events: list[Event]) -> None:
        for event in events:
            self.publish(self.mav.statustext_encode(event.severity, statustext_bytes(event.text)))

    def _heartbeat(self, now: float) -> None:
        if now - self._last_heartbeat >= 1.0:
            self._last_heartbeat = now
            msg = heartbeat(self.mav, self.core.mode, self.core.failsafe)
            self.sim.send(msg)
            self.publish(msg)

    # -- simulator link --------------------------------------------------------------------------

    def _on_hil_sensor(self, msg: Any) -> None:
        t_usec = int(msg.time_usec)
        if (msg.fields_updated & HIL_SENSOR_RESET and self._last_time_usec is not None) or (
                self._last_time_usec is not None and t_usec < self._last_time_usec):
            self.core.reset_time()
            self.telemetry.reset()
            self._next_control_usec = None
        self._last_time_usec = t_usec
        if msg.fields_updated & HIL_SENSOR_ABS_PRESSURE and math.isfinite(msg.abs_pressure):
            self._pending_pressure_pa = wire_hpa_to_pressure_pa(msg.abs_pressure)
            self._pending_temperature_c = float(msg.temperature)
        step = None
        pressure = None
        if self._next_control_usec is None or t_usec >= self._next_control_usec:
            self._next_control_usec = t_usec + self.period_usec
            pressure = self._pending_pressure_pa
            self._pending_pressure_pa = None
            step = self.core.step(usec_to_s(t_usec), pressure)
            self.steps += 1
            self.command = thrust_n_to_wire_control(step.thrust_n, self.config.model.full_thrust_n)
        # Answer first: the simulator is waiting on it (lockstep); telemetry can follow.
        answer = self._answer  # one object, refilled: packing is the cost that remains
        answer.time_usec = t_usec
        answer.controls[HEAVE_CHANNEL] = self.command
        answer.mode = base_mode(self.core.mode)
        self.sim.send(answer)
        if step is not None:
            self._announce(step.events)
            for seq in self.core.reached:
                self.publish(self.mav.mission_item_reached_encode(seq))
            self.core.reached.clear()
            if self.links:
                for out in self.telemetry.messages(t_usec, step, pressure, self._pending_temperature_c,
                                                   self.sim.bad_frames, self.core.mission_seq,
                                                   sum(link.signing_rejects for link in self.links)):
                    self.publish(out)

    def _on_sim_message(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "HIL_SENSOR":
            now = time.monotonic()
            if self._last_sim_wall is not None and self._last_time_usec is not None:
                # Simulated seconds per wall second over the last messages: > 2 means lockstep
                # flat out, where busy-polling pays; ~1 means real time, where it only burns CPU.
                sim_gap_s = max(0.0, usec_to_s(msg.time_usec - self._last_time_usec))
                ratio = min(sim_gap_s / max(now - self._last_sim_wall, 1e-6), 1000.0)
                self._sim_speed += 0.1 * (ratio - self._sim_speed)
            self._last_sim_wall = now
            if self._link_lost:
                self._link_lost = False
            self._on_hil_sensor(msg)
        elif mtype == "HIL_STATE_QUATERNION" or (
                mtype == "DEBUG_FLOAT_ARRAY" and msg.name == SIM_TRUTH.name):
            self.publish(msg)  # ground truth: forwarded for logs, never used for control
        elif mtype == "STATUSTEXT":
            self.publish(msg)

    # -- loop ------------------------------------------------------------------------------------

    def run_once(self, timeout_s: float = 0.05) -> None:
        now = time.monotonic()
        self._heartbeat(now)
        if self._boot_events:
            self._announce(self._boot_events)
            self._boot_events = []
        if (self._last_sim_wall is not None and not self._link_lost
                and now - self._last_sim_wall > self.config.failsafe.link_timeout_s):
            self._link_lost = True
            self.core.link_lost()
            self._announce(self.core.drain_events())
        # Busy-poll only when the simulator runs much faster than real time (lockstep flat out).
        self.sim.wait(timeout_s, spin_s=SPIN_S if self._sim_speed > 2.0 else 0.0)
        for msg in self.sim.poll():
            self._on_sim_message(msg)
        for link in self.links:
            for msg in link.poll():
                self.on_gcs_message(link, msg)
        if self._mission_link is not None:
            for reply in self.missions.tick(time.monotonic()):
                self._mission_link.send(reply)

    def on_gcs_message(self, link: Any, msg: Any) -> None:
        """A request from a ground link; replies go back on the same link."""
        sysid, compid = self.options.sysid, AUTOPILOT_COMPID
        if not addressed_to(msg, sysid, compid):
            return
        mtype = msg.get_type()
        if mtype.startswith("MISSION_"):
            self._on_mission_message(link, msg)
        elif mtype in PARAM_MESSAGES:
            for reply in handle_param_message(self.params, self.mav, msg, system_id=sysid,
                                              component_id=compid):
                link.send(reply)
            if self.params.change_count != self._param_changes:
                self._param_changes = self.params.change_count
                self._apply_params()
        elif mtype == "COMMAND_LONG":
            link.send(handle_command_long(self.core, self.telemetry, self.mav, msg))
        elif mtype == "SET_POSITION_TARGET_LOCAL_NED" and not handle_position_target(self.core, msg):
            self._announce([Event(Severity.WARNING, f"guided depth {msg.z:.2f} m refused"[:50])])

    def _commit_mission(self, items: tuple[MissionItem, ...]) -> None:
        """MissionServer callback: validate, save, then install; raises MissionItemError to refuse.

        Saving comes before installing, so a failed write refuses the upload (MAV_MISSION_ERROR)
        with the core, the mission server and the file all still on the old mission.
        """
        mission = Mission.from_legs(decode_items(items, self.config.depth_limit_m)) if items else None
        if mission is not None:
            try:
                self.core.check_mission(mission)
            except CommandRefusedError as exc:
                raise MissionItemError(0, MissionResult.DENIED, str(exc)) from None
        if self.options.mission_file is not None:
            try:
                save_mission_file(self.options.mission_file, items)
            except PersistError as exc:
                raise MissionItemError(0, MissionResult.ERROR, f"not saved: {exc}") from None
        if mission is None:
            self.core.clear_mission()
        else:
            self.core.set_mission(mission)

    def _on_mission_message(self, link: Any, msg: Any) -> None:
        before = self.missions.current_seq
        self._mission_link = link
        for reply in self.missions.handle(msg, time.monotonic()):
            link.send(reply)
        if self.missions.current_seq != before and self.missions.items:
            # MISSION_SET_CURRENT: AUTO (re)starts from that item.
            with contextlib.suppress(MissionItemError, CommandRefusedError):
                self.core.set_mission(Mission.from_legs(decode_items(
                    self.missions.items, self.config.depth_limit_m, from_seq=self.missions.current_seq)))

    def _apply_params(self) -> None:
        """Parameters changed: new settings take effect from the next control step."""
        self.config = self.params.config
        self.core.reconfigure(self.config)
        self.telemetry.set_rates(self.params.telemetry)

    def run(self) -> None:
        while not self.stop:
            self.run_once()

    @property
    def failsafe(self) -> Failsafe:
        return self.core.failsafe

    def close(self) -> None:
        self.sim.close()
        for link in self.links:
            link.close()


__all__ = ["AutopilotApp", "AutopilotOptions"]
