"""Autopilot configuration: the ``[autopilot]`` table of a TOML config or preset.

:class:`AutopilotSettings` holds what every autopilot has; :data:`AutopilotConfig` adds one
section per controller of the registry (``[autopilot.smc]``, ``[autopilot.asmc]``...), generated
from ``autopilot/registry.py``, so a new controller needs no edit here.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from autopilot.control.base import ModelParams
from autopilot.governor import GovernorParams
from autopilot.registry import DEFAULT_CONTROLLER, ControllerKind, EstimatorConfig, autopilot_config_class
from autopilot.trajectory import TrajectoryLimits
from depthpilot.config import from_mapping, require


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
class AutopilotSettings:
    """Estimator, controller choice, trajectory limits, failsafes and loop rate (the controllers'
    sections are added by :data:`AutopilotConfig`)."""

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

    def __post_init__(self) -> None:
        require(1 <= self.control_rate_hz <= 1000, "control_rate_hz must be in [1, 1000]")
        require(self.depth_limit_m > 0, "depth_limit_m must be > 0")
        require(not self.governor.enabled or self.governor.thrust_budget_n <= self.model.thrust_limit_n,
                "governor thrust_budget_n must be <= model thrust_limit_n")


if TYPE_CHECKING:
    class AutopilotConfig(AutopilotSettings):
        """The autopilot config: :class:`AutopilotSettings` plus ``<controller>: <params>`` sections.

        (The type checker's view; the class is generated below. Copy with
        :func:`depthpilot.config.evolve`.)
        """

        def __init__(self, **fields: Any) -> None: ...

        def __getattr__(self, name: str) -> Any: ...
else:
    AutopilotConfig = autopilot_config_class(AutopilotSettings)
    AutopilotConfig.__doc__ = ("The autopilot config: AutopilotSettings plus one section per "
                               "controller of the registry (``config.smc``, ``config.asmc``...).")


def autopilot_config_from_toml(doc: Mapping[str, Any]) -> AutopilotConfig:
    """Build from a parsed TOML document (its ``[autopilot]`` table; other tables are ignored)."""
    return from_mapping(AutopilotConfig, doc.get("autopilot", {}), "autopilot")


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
