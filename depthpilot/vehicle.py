"""A vehicle is a file: what is flown, apart from the scenario and the controller settings.

A vehicle file (TOML; the shipped ones in ``depthpilot/vehicles/``: ``paper-auv``, ``bluerov2``,
``bluerov2-heavy``, every number sourced in docs/vehicles.md) holds one ``[vehicle]`` table::

    [vehicle]
    name = "bluerov2"
    description = "..."

    [vehicle.hull]        mass, added mass, linear and quadratic heave damping, buoyancy, height
    [vehicle.thrusters]   the vertical thrusters: linear, or a published table at a supply voltage
    [vehicle.sensor]      the pressure sensor: gaussian, or an MS5837 at an oversampling ratio

The simulator builds its plant, thrusters and sensor from it (``depthpilot-sitl --vehicle``) and the
autopilot its model of the vehicle (``depthpilot-autopilot --vehicle``, which may be another file:
a deliberate mismatch); a config's ``[sitl.*]`` and ``[autopilot.model]`` tables override what
they name. Buoyancy is given either fixed (``net_buoyancy_n``, independent of the water: the
paper's) or by the displaced volume (``displaced_volume_m3``: rho g V - m g in the water flown).

A bad file is refused in one line naming the file and the field: unknown key, missing field, out
of range, or physically inconsistent (thrusters that cannot hold the net buoyancy at the supply
voltage in fresh or sea water, a sensor whose conversion time cannot keep its rate, a volume
lighter than water that could not float its own mass...).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from depthpilot.config import ConfigError, from_mapping, load_toml, require
from depthpilot.sensors import OSRS, SensorKind, sheet
from depthpilot.thrusters import (
    ESC_DEADBAND_US,
    CurveThrust,
    LinearThrust,
    ThrusterKind,
    ThrustMap,
    load_table,
    scaled,
)
from depthpilot.wire import STANDARD_GRAVITY_M_S2

FRESH_WATER_KG_M3 = 997.0
SEA_WATER_KG_M3 = 1025.0
VEHICLES = ("paper-auv", "bluerov2", "bluerov2-heavy")
"""The shipped vehicle files, by name."""
HOLD_MARGIN = 1.25
"""The thrusters must hold the net buoyancy with this much to spare (a vehicle that can only just
hold its depth cannot also move)."""


class BuoyancyBasis(enum.Enum):
    """How the file gives buoyancy."""

    FIXED = "fixed"
    VOLUME = "volume"


@dataclass(frozen=True, kw_only=True, slots=True)
class HullSpec:
    """The hull in heave. SI units; damping as magnitudes (Fossen's -Z_w, -Z_w|w|)."""

    mass_kg: float
    """Rigid-body mass in air (kg), ballast and battery included; the paper's includes added mass."""
    added_mass_kg: float = 0.0
    """Heave added mass -Z_wdot (kg)."""
    linear_damping_kg_s: float = 0.0
    """-Z_w (N s/m = kg/s)."""
    quadratic_damping_kg_m: float = 0.0
    """-Z_w|w| (N s^2/m^2 = kg/m)."""
    net_buoyancy_n: float | None = None
    """Fixed net buoyancy (N, + up), whatever the water; give this or ``displaced_volume_m3``."""
    displaced_volume_m3: float | None = None
    """Volume the submerged hull displaces (m^3): buoyancy rho g V in the water flown."""
    height_m: float = 0.0
    """Hull height for the free surface (m); 0 = always fully submerged (no surface)."""
    mass_variation: float = 0.0
    """Relative amplitude of m(t) = m (1 + a sin(2 pi f t)) (the paper's parameter uncertainty)."""
    mass_variation_freq_hz: float = 0.0
    drag_variation: float = 0.0
    """Relative amplitude of the quadratic damping's variation c(t)."""
    drag_variation_freq_hz: float = 0.0

    def __post_init__(self) -> None:
        require(0 < self.mass_kg <= 10_000, "mass_kg must be in (0, 10000]")
        require(0 <= self.added_mass_kg <= 10_000, "added_mass_kg must be in [0, 10000]")
        require(0 <= self.linear_damping_kg_s <= 1e5, "linear_damping_kg_s must be in [0, 100000]")
        require(0 <= self.quadratic_damping_kg_m <= 1e6, "quadratic_damping_kg_m must be in [0, 1000000]")
        require((self.net_buoyancy_n is None) != (self.displaced_volume_m3 is None),
                "give exactly one of net_buoyancy_n and displaced_volume_m3")
        if self.net_buoyancy_n is not None:
            require(math.isfinite(self.net_buoyancy_n), "net_buoyancy_n must be finite")
        if self.displaced_volume_m3 is not None:
            require(0 < self.displaced_volume_m3 <= 100, "displaced_volume_m3 must be in (0, 100]")
            density = self.mass_kg / self.displaced_volume_m3
            require(density < 3 * SEA_WATER_KG_M3, f"a mean density of {density:.0f} kg/m^3 (mass over volume) "
                    "is not a vehicle")
        require(0 <= self.height_m <= 10, "height_m must be in [0, 10] (0: no free surface)")
        if self.net_buoyancy_n is not None and self.height_m > 0:
            require(self.net_buoyancy_n >= -self.mass_kg * STANDARD_GRAVITY_M_S2,
                    "net_buoyancy_n below -weight: the hull would displace a negative volume")
        require(0 <= self.mass_variation < 1 and 0 <= self.drag_variation < 1,
                "mass_variation and drag_variation must be in [0, 1)")

    @property
    def basis(self) -> BuoyancyBasis:
        return BuoyancyBasis.FIXED if self.net_buoyancy_n is not None else BuoyancyBasis.VOLUME

    def net_buoyancy_in(self, water_density_kg_m3: float, gravity_m_s2: float = STANDARD_GRAVITY_M_S2) -> float:
        """Net buoyancy fully submerged (N, + up) in water of ``water_density_kg_m3``."""
        if self.net_buoyancy_n is not None:
            return self.net_buoyancy_n
        assert self.displaced_volume_m3 is not None
        return (water_density_kg_m3 * self.displaced_volume_m3 - self.mass_kg) * gravity_m_s2


@dataclass(frozen=True, kw_only=True, slots=True)
class ThrustersSpec:
    """The vertical thrusters on the one heave command."""

    kind: ThrusterKind
    full_scale_n: float = 0.0
    """``linear``: force at command 1 (N)."""
    table: str = "t200-2019"
    """``curve``: the published table (``depthpilot/components/<table>.csv``)."""
    count: int = 1
    supply_v: float = 14.8
    """``curve``: the supply voltage (V)."""
    deadband_us: float = ESC_DEADBAND_US
    time_constant_s: float = 0.0
    """First-order lag of the force (s); 0 = none."""
    rate_limit_n_s: float = 0.0
    """Slew limit of the force (N/s); 0 = none."""
    gain_down: float = 1.0
    """Force pushing down relative to the curve (or ``full_scale_n``): 1 = as published."""
    gain_up: float = 1.0
    """Force pushing up relative to the curve: with ``gain_down``, the forward/reverse asymmetry
    ``depthpilot-ground identify`` measures (docs/identification.md)."""

    def __post_init__(self) -> None:
        require(0.05 <= self.gain_down <= 20 and 0.05 <= self.gain_up <= 20,
                "gain_down and gain_up must be in [0.05, 20]")
        if self.kind is ThrusterKind.LINEAR:
            require(0 < self.full_scale_n <= 1e5, "full_scale_n must be in (0, 100000] for linear thrusters")
        else:
            require(1 <= self.count <= 16, "count must be in [1, 16]")
            try:
                self.thrust_map()
            except ValueError as exc:
                require(False, str(exc))
        require(0 <= self.time_constant_s <= 10, "time_constant_s must be in [0, 10]")
        require(0 <= self.rate_limit_n_s <= 1e6, "rate_limit_n_s must be in [0, 1000000]")
        require(0 <= self.deadband_us <= 400, "deadband_us must be in [0, 400]")

    def thrust_map(self, supply_v: float | None = None) -> ThrustMap:
        """Command <-> steady total force (N, + down), at ``supply_v`` (default: the file's)."""
        if self.kind is ThrusterKind.LINEAR:
            return scaled(LinearThrust(self.full_scale_n), self.gain_down, self.gain_up)
        return scaled(CurveThrust(load_table(self.table), self.supply_v if supply_v is None else supply_v,
                                  count=self.count, deadband_us=self.deadband_us), self.gain_down, self.gain_up)


@dataclass(frozen=True, kw_only=True, slots=True)
class SensorSpec:
    """The pressure (depth) sensor."""

    kind: SensorKind
    noise_depth_m: float = 0.0
    """White noise (m of water): the whole noise of ``gaussian``; on top of an MS5837's own."""
    osr: int = 1024
    """MS5837: oversampling ratio."""
    rate_hz: float = 100.0
    delay_s: float = 0.0
    """Transport delay of the reading (s; the simulator rounds it to whole sample periods)."""

    def __post_init__(self) -> None:
        require(0 <= self.noise_depth_m <= 1, "noise_depth_m must be in [0, 1]")
        require(0 <= self.delay_s <= 1, "delay_s must be in [0, 1]")
        require(0 < self.rate_hz <= 1000, "rate_hz must be in (0, 1000]")
        if self.kind is not SensorKind.GAUSSIAN:
            require(self.osr in OSRS, f"osr must be one of {', '.join(map(str, OSRS))}")
            top = sheet(self.kind.value).max_rate_hz(self.osr)
            require(self.rate_hz <= top, f"rate_hz {self.rate_hz:g} exceeds the {self.kind.value}'s "
                    f"{top:.1f} Hz at OSR {self.osr}")

    def noise_m(self, water_density_kg_m3: float = SEA_WATER_KG_M3,
                gravity_m_s2: float = STANDARD_GRAVITY_M_S2) -> float:
        """The reading's noise sigma in metres of water (the datasheet's RMS and ``noise_depth_m``)."""
        if self.kind is SensorKind.GAUSSIAN:
            return self.noise_depth_m
        rms_m = sheet(self.kind.value).noise_rms_pa[self.osr] / (water_density_kg_m3 * gravity_m_s2)
        return math.hypot(self.noise_depth_m, rms_m)


@dataclass(frozen=True, kw_only=True, slots=True)
class VehicleSpec:
    """One vehicle file."""

    name: str
    description: str = ""
    hull: HullSpec
    thrusters: ThrustersSpec
    sensor: SensorSpec
    source: str = field(default="", compare=False)
    """Where it was read from (a path, or ``<name>`` for a shipped file)."""

    def __post_init__(self) -> None:
        require(bool(self.name.strip()), "name must not be empty")
        for density, water in ((FRESH_WATER_KG_M3, "fresh"), (SEA_WATER_KG_M3, "sea")):
            b = self.hull.net_buoyancy_in(density)
            tm = self.thrusters.thrust_map()
            can = tm.max_down_n if b > 0 else tm.max_up_n
            at = f" at {self.thrusters.supply_v:g} V" if self.thrusters.kind is ThrusterKind.CURVE else ""
            require(abs(b) * HOLD_MARGIN <= can,
                    f"the thrusters cannot hold the net buoyancy of {b:+.1f} N in {water} water with "
                    f"{HOLD_MARGIN:g}x to spare: they push {'down' if b > 0 else 'up'} at most {can:.1f} N{at}")


_THRUSTER_KEYS = {"linear": {"table", "count", "supply_v", "deadband_us"}, "curve": {"full_scale_n"}}
"""Keys of the other thruster kind: refused, not silently ignored."""
_SENSOR_KEYS = {"gaussian": {"osr"}}


def vehicle_from_mapping(doc: dict[str, object], source: str) -> VehicleSpec:
    """A vehicle from a parsed TOML document (its ``[vehicle]`` table)."""
    extra = sorted(set(doc) - {"vehicle"})
    if extra:
        raise ConfigError(f"{source}: unknown table(s) {', '.join(extra)} (a vehicle file holds [vehicle])")
    table = doc.get("vehicle")
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: missing [vehicle] table")
    for section, kinds in (("thrusters", _THRUSTER_KEYS), ("sensor", _SENSOR_KEYS)):
        part = table.get(section)
        if isinstance(part, dict) and isinstance(part.get("kind"), str) and part["kind"] in kinds:
            stray = sorted(set(part) & kinds[part["kind"]])
            if stray:
                raise ConfigError(f"{source}: vehicle.{section}: {', '.join(stray)} do(es) not apply to "
                                  f"kind = {part['kind']!r}")
    try:
        spec = from_mapping(VehicleSpec, table, "vehicle")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return VehicleSpec(name=spec.name, description=spec.description, hull=spec.hull, thrusters=spec.thrusters,
                       sensor=spec.sensor, source=source)


def load_vehicle(name_or_path: str | Path) -> VehicleSpec:
    """A shipped vehicle by name (:data:`VEHICLES`) or a vehicle file by path."""
    text = str(name_or_path)
    if text in VEHICLES:
        with resources.as_file(resources.files("depthpilot") / "vehicles" / f"{text}.toml") as path:
            return vehicle_from_mapping(load_toml(Path(path)), text)
    path = Path(text)
    if not path.suffix and not path.exists():
        raise ConfigError(f"unknown vehicle {text!r}: a file, or one of {', '.join(VEHICLES)}")
    return vehicle_from_mapping(load_toml(path), str(path))
