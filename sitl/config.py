"""SITL configuration: the vehicle file's plant, thrusters and sensor under a config's ``[sitl]`` table.

The simulated vehicle comes from a vehicle file (:mod:`depthpilot.vehicle`; ``--vehicle``, or the
document's ``vehicle`` key, default ``paper-auv``); the document's ``[sitl.*]`` tables override what
they name, and hold the scenario (disturbance, environment, initial state, physics rate).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from depthpilot.config import from_mapping, merged, require
from depthpilot.thrusters import ThrusterKind
from depthpilot.vehicle import VehicleSpec, load_vehicle
from sitl.disturbance import DisturbanceParams
from sitl.environment import EnvironmentParams
from sitl.plant import PlantParams
from sitl.sensor import SensorParams
from sitl.thruster import ThrusterParams

DEFAULT_VEHICLE = "paper-auv"


@dataclass(frozen=True, kw_only=True, slots=True)
class SitlConfig:
    """Everything the simulator needs: plant, disturbance, thruster, sensor, water, initial state."""

    plant: PlantParams = field(default_factory=PlantParams)
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    thruster: ThrusterParams = field(default_factory=ThrusterParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    environment: EnvironmentParams = field(default_factory=EnvironmentParams)
    """The water: density, gravity, surface pressure, waves."""
    initial_depth_m: float = 0.0
    """z(0) (m, positive down)."""
    initial_heave_rate_m_s: float = 0.0

    def __post_init__(self) -> None:
        ratio = self.plant.physics_rate_hz / self.sensor.rate_hz
        require(abs(ratio - round(ratio)) < 1e-9,
                "physics_rate_hz must be a whole multiple of sensor.rate_hz")
        require(self.plant.gravity_m_s2 == self.environment.gravity_m_s2,
                "plant.gravity_m_s2 and environment.gravity_m_s2 must agree")


def vehicle_tables(vehicle: VehicleSpec, environment: EnvironmentParams) -> dict[str, Any]:
    """The ``[sitl]`` tables a vehicle file stands for, in the water of ``environment``."""
    h, t, s = vehicle.hull, vehicle.thrusters, vehicle.sensor
    plant = {"mass_kg": h.mass_kg, "added_mass_kg": h.added_mass_kg, "drag_kg_m": h.quadratic_damping_kg_m,
             "linear_drag_kg_s": h.linear_damping_kg_s, "hull_height_m": h.height_m,
             "net_buoyancy_n": h.net_buoyancy_in(environment.water_density_kg_m3, environment.gravity_m_s2),
             "mass_variation": h.mass_variation, "mass_variation_freq_hz": h.mass_variation_freq_hz,
             "drag_variation": h.drag_variation, "drag_variation_freq_hz": h.drag_variation_freq_hz,
             "gravity_m_s2": environment.gravity_m_s2}
    thruster: dict[str, Any] = {"kind": t.kind.value, "time_constant_s": t.time_constant_s,
                                "rate_limit_n_s": t.rate_limit_n_s, "gain_down": t.gain_down,
                                "gain_up": t.gain_up}
    if t.kind is ThrusterKind.LINEAR:
        thruster["max_thrust_n"] = t.full_scale_n
    else:
        thruster.update(table=t.table, count=t.count, supply_v=t.supply_v, deadband_us=t.deadband_us)
    sensor = {"kind": s.kind.value, "osr": s.osr, "rate_hz": s.rate_hz, "noise_depth_m": s.noise_depth_m,
              "delay_s": s.delay_s}
    return {"plant": plant, "thruster": thruster, "sensor": sensor}


def sitl_config_from_toml(doc: Mapping[str, Any], vehicle: VehicleSpec | None = None) -> SitlConfig:
    """Build from a parsed TOML document: ``vehicle`` (default: the document's ``vehicle`` key, else
    ``paper-auv``) under the document's ``[sitl]`` table (other tables are ignored)."""
    table = doc.get("sitl", {})
    if vehicle is None:
        vehicle = load_vehicle(doc.get("vehicle", DEFAULT_VEHICLE))
    environment = from_mapping(EnvironmentParams, table.get("environment", {}), "sitl.environment")
    return from_mapping(SitlConfig, merged(vehicle_tables(vehicle, environment), table), "sitl")
