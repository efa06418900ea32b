"""SITL configuration: the ``[sitl]`` table of a TOML config or preset."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from depthpilot.config import from_mapping, require
from sitl.disturbance import DisturbanceParams
from sitl.plant import PlantParams
from sitl.sensor import SensorParams
from sitl.thruster import ThrusterParams


@dataclass(frozen=True, kw_only=True, slots=True)
class SitlConfig:
    """Everything the simulator needs: plant, disturbance, thruster, sensor, initial state."""

    plant: PlantParams = field(default_factory=PlantParams)
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    thruster: ThrusterParams = field(default_factory=ThrusterParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    initial_depth_m: float = 0.0
    """z(0) (m, positive down)."""
    initial_heave_rate_m_s: float = 0.0

    def __post_init__(self) -> None:
        ratio = self.plant.physics_rate_hz / self.sensor.rate_hz
        require(abs(ratio - round(ratio)) < 1e-9,
                "physics_rate_hz must be a whole multiple of sensor.rate_hz")


def sitl_config_from_toml(doc: Mapping[str, Any]) -> SitlConfig:
    """Build from a parsed TOML document (its ``[sitl]`` table; other tables are ignored)."""
    return from_mapping(SitlConfig, doc.get("sitl", {}), "sitl")
