"""Autopilot configuration: the ``[autopilot]`` table of a TOML config or preset.

:class:`AutopilotConfig` holds what every autopilot has plus one section per controller of the
registry (``[autopilot.smc]``, ``[autopilot.asmc]``...), and :class:`EstimatorConfig` one per
estimator that has settings of its own (``[autopilot.estimator.eso]``). The sections are declared
here, not generated, so that the type checker sees every config path (a typo fails mypy); when
this module is imported, :func:`_check_sections` compares them with the registry's rows, so a
controller added to the registry without its section fails at once, naming the field to add.
"""

from __future__ import annotations

import dataclasses
import enum
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from autopilot.control.ardusub import ArduSubParams
from autopilot.control.asmc import AsmcParams
from autopilot.control.base import ModelParams
from autopilot.control.pid import PidParams
from autopilot.control.smc import SmcParams
from autopilot.control.sta import StaParams
from autopilot.estimation.base import EstimatorParams
from autopilot.estimation.eso import EsoParams
from autopilot.estimation.kalman_input import KalmanInputParams
from autopilot.governor import GovernorParams
from autopilot.registry import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    DEFAULT_ESTIMATOR,
    ESTIMATORS,
    ControllerKind,
    EstimatorKind,
)
from autopilot.trajectory import TrajectoryLimits
from depthpilot.config import from_mapping, merged, require
from depthpilot.thrusters import ThrusterKind
from depthpilot.vehicle import VehicleSpec, load_vehicle

DEFAULT_VEHICLE = "paper-auv"


class SensorFailsafeAction(enum.Enum):
    """What the sensor failsafe does with the thruster."""

    ZERO_THRUST = "zero_thrust"
    SURFACE = "surface"


@dataclass(frozen=True, kw_only=True, slots=True)
class FailsafeParams:
    """Failsafe thresholds and actions."""

    sensor_timeout_s: float = 0.5
    """Simulated seconds without a pressure sample before the sensor failsafe."""
    sensor_action: SensorFailsafeAction = SensorFailsafeAction.ZERO_THRUST
    surface_thrust_n: float = 10.0
    """SURFACE action: open-loop upward thrust magnitude (N)."""
    link_timeout_s: float = 0.5
    """Wall-clock seconds without any simulator message before the link counts as lost."""
    stuck_timeout_s: float = 0.0
    """Simulated seconds of bit-identical pressure samples before the sensor counts as stuck
    (stale); 0 disables it. Only meaningful with a noisy sensor: a noise-free one at rest repeats
    its value legitimately."""

    def __post_init__(self) -> None:
        require(0.02 <= self.sensor_timeout_s <= 60, "sensor_timeout_s must be in [0.02, 60]")
        require(0 <= self.surface_thrust_n <= 1000, "surface_thrust_n must be in [0, 1000]")
        require(0.05 <= self.link_timeout_s <= 60, "link_timeout_s must be in [0.05, 60]")
        require(self.stuck_timeout_s == 0 or 0.05 <= self.stuck_timeout_s <= 60,
                "stuck_timeout_s must be 0 (off) or in [0.05, 60]")


@dataclass(frozen=True, kw_only=True, slots=True)
class EstimatorConfig(EstimatorParams):
    """Estimator settings (``[autopilot.estimator]``): the shared ones, ``kind``, and one section per
    estimator of the registry that has settings of its own."""

    kind: EstimatorKind = DEFAULT_ESTIMATOR
    eso: EsoParams = field(default_factory=EsoParams)
    """``[autopilot.estimator.eso]``."""
    kalman_input: KalmanInputParams = field(default_factory=KalmanInputParams)
    """``[autopilot.estimator.kalman_input]``."""


@dataclass(frozen=True, kw_only=True, slots=True)
class AutopilotConfig:
    """Estimator, controller choice and each controller's section, trajectory limits, failsafes,
    loop rate. Copy with :func:`dataclasses.replace` (checked by the type checker)."""

    control_rate_hz: float = 100.0
    controller: ControllerKind = DEFAULT_CONTROLLER
    model: ModelParams = field(default_factory=ModelParams)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    governor: GovernorParams = field(default_factory=GovernorParams)
    """Reference governor between the mission and the controller (docs/tuned.md); off by default."""
    trajectory: TrajectoryLimits = field(default_factory=TrajectoryLimits)
    failsafe: FailsafeParams = field(default_factory=FailsafeParams)
    depth_limit_m: float = 100.0
    """Deepest allowed depth (m); deeper setpoints are refused, deeper estimates surface."""
    smc: SmcParams = field(default_factory=SmcParams)
    """``[autopilot.smc]``: boundary-layer sliding-mode control."""
    asmc: AsmcParams = field(default_factory=AsmcParams)
    """``[autopilot.asmc]``: the paper's adaptive sliding-mode control."""
    pid: PidParams = field(default_factory=PidParams)
    """``[autopilot.pid]``: the depth P / heave-rate PID cascade."""
    sta: StaParams = field(default_factory=StaParams)
    """``[autopilot.sta]``: super-twisting sliding mode."""
    ardusub: ArduSubParams = field(default_factory=ArduSubParams)
    """``[autopilot.ardusub]``: ArduSub's depth hold, re-implemented with its default gains."""

    def __post_init__(self) -> None:
        require(1 <= self.control_rate_hz <= 1000, "control_rate_hz must be in [1, 1000]")
        require(self.depth_limit_m > 0, "depth_limit_m must be > 0")
        require(not self.governor.enabled or self.governor.thrust_budget_n <= self.model.thrust_limit_n,
                "governor thrust_budget_n must be <= model thrust_limit_n")


def _check_sections() -> None:
    """Every registry row has its section here, of its params type (and no section is extra)."""
    sections = {"autopilot": (AutopilotConfig, {r.name: r.params for r in CONTROLLERS}),
                "autopilot.estimator": (EstimatorConfig, {r.name: r.section for r in ESTIMATORS if r.section})}
    for where, (cls, rows) in sections.items():
        hints = typing.get_type_hints(cls)
        for name, params in rows.items():
            if hints.get(name) is not params:
                raise RuntimeError(f"{cls.__name__} needs the field {name}: {params.__name__} "
                                   f"(the registry row's section [{where}.{name}])")
        section_types = set(rows.values())
        extra = [f.name for f in dataclasses.fields(cls)
                 if hints[f.name] in section_types and f.name not in rows]
        if extra:
            raise RuntimeError(f"{cls.__name__}: sections {extra} have no registry row")


_check_sections()


def model_tables(vehicle: VehicleSpec, water_density_kg_m3: float, gravity_m_s2: float) -> dict[str, Any]:
    """The ``[autopilot]`` tables a vehicle file stands for (its model and the estimator's
    measurement noise), for an autopilot that takes the water to be ``water_density_kg_m3``."""
    h, t = vehicle.hull, vehicle.thrusters
    model: dict[str, Any] = {
        "mass_kg": h.mass_kg + h.added_mass_kg, "drag_kg_m": h.quadratic_damping_kg_m,
        "linear_drag_kg_s": h.linear_damping_kg_s,
        "net_buoyancy_n": h.net_buoyancy_in(water_density_kg_m3, gravity_m_s2),
        "thruster_kind": t.kind.value, "thrust_gain_down": t.gain_down, "thrust_gain_up": t.gain_up}
    if t.kind is ThrusterKind.LINEAR:
        model.update(full_thrust_n=t.full_scale_n,
                     thrust_limit_n=t.full_scale_n * max(1.0, t.gain_down, t.gain_up))
    else:
        tm = t.thrust_map()
        model.update(thruster_table=t.table, thruster_count=t.count, supply_v=t.supply_v,
                     deadband_us=t.deadband_us, thrust_limit_n=max(tm.max_down_n, tm.max_up_n))
    noise_m = vehicle.sensor.noise_m(water_density_kg_m3, gravity_m_s2)
    return {"model": model, "estimator": {"measurement_noise_m": max(noise_m, 1e-4)}}


def autopilot_config_from_toml(doc: Mapping[str, Any], vehicle: VehicleSpec | None = None) -> AutopilotConfig:
    """Build from a parsed TOML document: the model of ``vehicle`` (default: the document's
    ``vehicle`` key, else ``paper-auv``) under the document's ``[autopilot]`` table (other tables
    are ignored). The model's buoyancy is taken in the water the estimator converts pressure with."""
    table = doc.get("autopilot", {})
    if vehicle is None:
        vehicle = load_vehicle(doc.get("vehicle", DEFAULT_VEHICLE))
    water = EstimatorParams()
    config = from_mapping(AutopilotConfig, merged(model_tables(vehicle, water.water_density_kg_m3,
                                                              water.gravity_m_s2), table), "autopilot")
    est = config.estimator
    if (est.water_density_kg_m3, est.gravity_m_s2) == (water.water_density_kg_m3, water.gravity_m_s2):
        return config
    tables = model_tables(vehicle, est.water_density_kg_m3, est.gravity_m_s2)
    return from_mapping(AutopilotConfig, merged(tables, table), "autopilot")


def controller_label(config: AutopilotConfig) -> str:
    """What the configured controller does in operation, for tables, plots and CLI output.

    The kind's name in upper case, then the layers the config switches on (docs/tuned.md): a
    reference governor ("governed": the controller tracks a thrust-bounded plan), observer
    compensation of the mismatch estimate ("compensated, kappa"), a low-pass on the feedback
    ("low-passed, tau"). E.g. ``ASMC`` or ``SMC governed, compensated 0.62, low-passed 0.54 s``.
    """
    kind = config.controller.value
    section = getattr(config, kind, None)
    layers = []
    if config.governor.enabled:
        layers.append(f"governed {config.governor.thrust_budget_n:g} N")
    kappa = float(getattr(section, "disturbance_compensation", 0.0))
    if kappa > 0.0:
        layers.append(f"compensated {kappa:.3g}")
    tau = float(getattr(section, "feedback_lowpass_s", 0.0))
    if tau > 0.0:
        layers.append(f"low-passed {tau:.3g} s")
    return kind.upper() + (" " + ", ".join(layers) if layers else "")
