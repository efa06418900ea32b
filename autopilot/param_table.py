"""The MAVLink parameter table: every tunable of the autopilot as a named, ranged parameter.

:data:`PARAMS` holds one :class:`ParamSpec` per tunable, with an ArduPilot-like name (<= 16
characters, the MAVLink ``param_id`` limit), a dotted path into
:class:`~autopilot.config.AutopilotConfig` or :class:`~autopilot.telemetry.TelemetryRates`, an
inclusive range, a unit and a description. The autopilot's own settings are listed here; each
controller's and estimator's come from the ``tunable`` fields of its params dataclass, prefixed by
its registry row (``autopilot/registry.py``), so adding a controller adds its parameters. Enum
settings map integer codes (definition order) to the Enum's *values*; CTRL_TYPE and EST_TYPE codes
are the registry positions. Pure data: the values in force are :mod:`autopilot.param_store`'s, the
wire protocol :mod:`autopilot.param_protocol`'s; docs/parameters.md is generated from this table
(``python -m tools.gen_docs``).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
import typing
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from autopilot.registry import CONTROLLERS, ESTIMATORS
from autopilot.tunable import tunables
from depthpilot import param_codec
from depthpilot.param_codec import ParamErrorCode

PARAM_ID_MAX_LEN = 16
"""MAVLink ``param_id`` is char[16], NUL-terminated only when shorter."""

_NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")


class ParamError(ValueError):
    """A parameter was refused: unknown name, bad value, rejected config, or a bad persisted file.

    ``name`` is the parameter name (or the file path for file errors); ``reason`` says why;
    ``error`` is the PARAM_ERROR code a request refused this way is answered with (None for the
    errors no request can cause: the table itself, and the persisted file read at start-up).
    """

    def __init__(self, name: str, reason: str, *, error: ParamErrorCode | None = None) -> None:
        super().__init__(f"{name}: {reason}")
        self.name = name
        self.reason = reason
        self.error = error


class ParamTarget(enum.Enum):
    """Which frozen object a parameter's path points into."""

    AUTOPILOT = "autopilot"
    """:class:`~autopilot.config.AutopilotConfig`."""
    TELEMETRY = "telemetry"
    """:class:`~autopilot.telemetry.TelemetryRates`."""


class ParamKind(enum.Enum):
    """Type of the setting behind a parameter; FLOAT travels as REAL32, the others as INT32
    (bytewise: :data:`PARAM_TYPES`)."""

    FLOAT = "float"
    INT = "int"
    """A whole number (a non-whole value is refused, never rounded)."""
    BOOL = "bool"
    """0 = false, 1 = true."""
    ENUM = "enum"
    """Integer code -> Enum value, from :attr:`ParamSpec.choices`."""


PARAM_TYPES: Mapping[ParamKind, int] = {
    ParamKind.FLOAT: param_codec.REAL32,
    ParamKind.INT: param_codec.INT32,
    ParamKind.BOOL: param_codec.INT32,
    ParamKind.ENUM: param_codec.INT32,
}
"""The MAV_PARAM_TYPE each kind is advertised with (MAVSDK handles only REAL32 and INT32)."""


@dataclass(frozen=True, kw_only=True, slots=True)
class ParamSpec:
    """One MAVLink parameter: name, where it lives, its range and meaning."""

    name: str
    """MAVLink param_id: upper-case, digits and '_', at most 16 characters."""
    target: ParamTarget
    path: str
    """Dotted path inside the target object, e.g. ``smc.gain_n``."""
    kind: ParamKind
    min_value: float
    max_value: float
    """Inclusive range, at least as strict as the dataclass validation (which still applies)."""
    unit: str
    description: str
    choices: tuple[tuple[int, str], ...] = ()
    """ENUM only: (code, Enum value) pairs, e.g. ((0, "smc"), (1, "asmc"), (2, "pid"))."""
    reboot_required: bool = False
    """The running autopilot reads it only at start-up (the caller applies it on restart)."""

    def __post_init__(self) -> None:
        if not (len(self.name) <= PARAM_ID_MAX_LEN and _NAME_RE.match(self.name)):
            raise ValueError(f"bad parameter name {self.name!r}")
        if not (math.isfinite(self.min_value) and math.isfinite(self.max_value)
                and self.min_value <= self.max_value):
            raise ValueError(f"{self.name}: bad range [{self.min_value}, {self.max_value}]")
        if (self.kind is ParamKind.ENUM) != bool(self.choices):
            raise ValueError(f"{self.name}: choices are required for, and only for, ENUM parameters")
        codes = [code for code, _ in self.choices]
        if len(set(codes)) != len(codes) or len({v for _, v in self.choices}) != len(codes):
            raise ValueError(f"{self.name}: duplicate codes or values in choices")

    @property
    def param_type(self) -> int:
        """The MAV_PARAM_TYPE it is advertised with: REAL32 for FLOAT, else INT32 (bytewise)."""
        return PARAM_TYPES[self.kind]

    @property
    def full_path(self) -> str:
        """``autopilot.smc.gain_n`` or ``telemetry.fast_hz``."""
        return f"{self.target.value}.{self.path}"

    def code_of(self, enum_value: str) -> int:
        """ENUM: the integer code of Enum value ``enum_value``."""
        for code, value in self.choices:
            if value == enum_value:
                return code
        raise ParamError(self.name, f"{enum_value!r} has no code")

    def range_text(self) -> str:
        """The range as the docs show it."""
        if self.kind is ParamKind.ENUM:
            return ", ".join(f"{code} {value}" for code, value in self.choices)
        if self.kind is ParamKind.BOOL:
            return "0 off, 1 on"
        return f"{_fmt(self.min_value)} .. {_fmt(self.max_value)}"


def _fmt(value: float) -> str:
    return f"{value:g}"


_A, _T = ParamTarget.AUTOPILOT, ParamTarget.TELEMETRY


def _real(name: str, path: str, lo: float, hi: float, unit: str, description: str, *,
          target: ParamTarget = _A, reboot: bool = False) -> ParamSpec:
    return ParamSpec(name=name, target=target, path=path, kind=ParamKind.FLOAT, min_value=lo,
                     max_value=hi, unit=unit, description=description, reboot_required=reboot)


def _int(name: str, path: str, lo: int, hi: int, unit: str, description: str) -> ParamSpec:
    return ParamSpec(name=name, target=_A, path=path, kind=ParamKind.INT, min_value=lo, max_value=hi,
                     unit=unit, description=description)


def _bool(name: str, path: str, description: str) -> ParamSpec:
    return ParamSpec(name=name, target=_A, path=path, kind=ParamKind.BOOL, min_value=0, max_value=1,
                     unit="", description=description)


def _enum(name: str, path: str, values: Sequence[str], description: str) -> ParamSpec:
    choices = tuple(enumerate(values))
    return ParamSpec(name=name, target=_A, path=path, kind=ParamKind.ENUM, min_value=0,
                     max_value=len(values) - 1, unit="", description=description, choices=choices)


def _section(prefix: str, path: str, cls: type) -> Iterator[ParamSpec]:
    """The parameters of the ``tunable`` fields of dataclass ``cls``, living at ``path``."""
    hints = typing.get_type_hints(cls)
    for field_name, meta in tunables(cls):
        name, full, hint = f"{prefix}_{meta.short_name}", f"{path}.{field_name}", hints[field_name]
        if isinstance(hint, type) and issubclass(hint, enum.Enum):
            values = [member.value for member in hint]
            if (meta.min_value, meta.max_value) != (0, len(values) - 1):
                raise ValueError(f"{name}: an Enum's range is 0 .. {len(values) - 1}")
            yield _enum(name, full, values, meta.description)
        elif hint is bool:
            yield _bool(name, full, meta.description)
        elif hint is int:
            yield _int(name, full, int(meta.min_value), int(meta.max_value), meta.unit, meta.description)
        else:
            yield _real(name, full, meta.min_value, meta.max_value, meta.unit, meta.description,
                        reboot=meta.reboot_required)


PARAMS: tuple[ParamSpec, ...] = (
    # -- loop and controller choice
    _enum("CTRL_TYPE", "controller", [c.name for c in CONTROLLERS], "Depth controller"),
    _real("LOOP_RATE_HZ", "control_rate_hz", 1, 1000, "Hz",
          "Control loop rate; the sensor rate must be a multiple", reboot=True),
    # -- nominal model and thrust
    _real("MDL_MASS", "model.mass_kg", 0.1, 10000, "kg", "Nominal mass m^ of eq. (1), added mass included"),
    _real("MDL_DRAG", "model.drag_kg_m", 0, 100000, "kg/m", "Nominal quadratic drag c^ of eq. (1)"),
    _real("MDL_DRAG_LIN", "model.linear_drag_kg_s", 0, 100000, "kg/s", "Nominal linear damping d_l^ (V1)"),
    _real("MDL_BUOY", "model.net_buoyancy_n", -10000, 10000, "N",
          "Nominal net buoyancy b^ fully submerged, + up (the hover thrust)"),
    _real("MOT_THR_LIM", "model.thrust_limit_n", 0.1, 10000, "N",
          "Thrust command saturation; at most the thruster full scale"),
    _real("MOT_SUPPLY_V", "model.supply_v", 10, 20, "V",
          "Curve thrusters: the supply voltage the model's thrust curve assumes"),
    _real("MOT_GAIN_DN", "model.thrust_gain_down", 0.05, 20, "",
          "Thrust pushing down relative to the model's curve (an identified vehicle's gain_down)"),
    _real("MOT_GAIN_UP", "model.thrust_gain_up", 0.05, 20, "",
          "Thrust pushing up relative to the model's curve (an identified vehicle's gain_up)"),
    _bool("MOT_DB_COMP", "model.deadband_compensation",
          "Curve thrusters: invert the curve past the ESC deadband (0: command linear in force)"),
    # -- every controller of the registry: the tunable fields of its params
    *(p for c in CONTROLLERS for p in _section(c.param_prefix, c.name, c.params)),
    # -- estimator
    _enum("EST_TYPE", "estimator.kind", [e.name for e in ESTIMATORS], "Depth estimator"),
    _real("EST_R_M", "estimator.measurement_noise_m", 0.00001, 10, "m",
          "Kalman measurement noise sigma_z (R = sigma_z^2)"),
    _real("EST_Q", "estimator.jerk_psd_m2_s5", 1e-9, 1000, "m^2/s^5", "Kalman white-jerk PSD q"),
    _real("EST_P0_VZ", "estimator.initial_rate_sigma_m_s", 0.0001, 100, "m/s",
          "Kalman initial heave-rate sigma"),
    _real("EST_P0_AZ", "estimator.initial_accel_sigma_m_s2", 0.0001, 100, "m/s^2",
          "Kalman initial heave-acceleration sigma"),
    _real("EST_GATE", "estimator.gate_sigma", 0, 100, "sigma", "Kalman innovation gate: 0 off, else >= 2"),
    _int("EST_GATE_RST", "estimator.gate_reset_after", 1, 100000, "samples",
         "Consecutive gated samples before the Kalman filter re-initializes"),
    _real("EST_RHO", "estimator.water_density_kg_m3", 950, 1100, "kg/m^3",
          "Water density for pressure to depth (fresh 997, sea 1025)"),
    _real("EST_P_ATM", "estimator.atmospheric_pa", 50000, 120000, "Pa",
          "Surface pressure subtracted before pressure to depth"),
    # -- each estimator's own section
    *(p for e in ESTIMATORS if e.section is not None
      for p in _section(e.param_prefix, f"estimator.{e.name}", e.section)),
    # -- reference governor
    _bool("GOV_ENABLE", "governor.enabled", "Thrust-aware reference governor"),
    _real("GOV_THR_N", "governor.thrust_budget_n", 0.01, 10000, "N",
          "Governor thrust budget U_gov; at most MOT_THR_LIM when enabled"),
    _real("GOV_BRAKE", "governor.brake_accel_m_s2", 0.001, 10, "m/s^2", "Governor braking deceleration a_b"),
    _real("GOV_K", "governor.gain_per_s", 0.001, 100, "1/s", "Governor braking-law slope k"),
    _real("GOV_KV", "governor.rate_gain_per_s", 0.001, 100, "1/s", "Governor velocity-loop gain k_v"),
    _bool("GOV_REPLAN", "governor.replan_on_saturation", "Governor replans from the estimate when saturated"),
    # -- trajectory generator
    _real("TRAJ_VZ_DN", "trajectory.max_descent_rate_m_s", 0.001, 10, "m/s", "Setpoint descent-rate limit"),
    _real("TRAJ_VZ_UP", "trajectory.max_ascent_rate_m_s", 0.001, 10, "m/s", "Setpoint ascent-rate limit"),
    _real("TRAJ_ACC", "trajectory.max_accel_m_s2", 0.001, 10, "m/s^2", "Setpoint acceleration limit"),
    _enum("TRAJ_BLEND", "trajectory.blend", ("cosine", "minimum_jerk"), "Setpoint transition shape"),
    # -- failsafes and limits
    _real("DEPTH_LIMIT", "depth_limit_m", 0.1, 11000, "m",
          "Deepest allowed depth: deeper setpoints refused, deeper estimates surface"),
    _real("FS_SNS_TMO", "failsafe.sensor_timeout_s", 0.02, 60, "s",
          "Simulated time without a pressure sample before the sensor failsafe"),
    _enum("FS_SNS_ACT", "failsafe.sensor_action", ("zero_thrust", "surface"), "Sensor failsafe action"),
    _real("FS_SURF_THR", "failsafe.surface_thrust_n", 0, 1000, "N", "Sensor failsafe SURFACE: upward thrust"),
    _real("FS_LINK_TMO", "failsafe.link_timeout_s", 0.05, 60, "s",
          "Wall time without a simulator message before the link counts as lost"),
    _real("FS_STUCK_TMO", "failsafe.stuck_timeout_s", 0, 60, "s",
          "bit-identical pressure samples for this long count as a stuck sensor (0 = off)"),
    # -- telemetry
    _real("TLM_FAST_HZ", "fast_hz", 0, 1000, "Hz", "Fast telemetry streams rate; 0 off", target=_T),
    _real("TLM_STAT_HZ", "sys_status_hz", 0, 100, "Hz", "SYS_STATUS rate; 0 off", target=_T),
)
"""The table; its order is the MAVLink param_index (indices are not stable across versions: a new
controller inserts its parameters after the others'; GCSs address by name)."""


def resolve_path(obj: object, path: str) -> Any:
    """The value at dotted ``path`` inside ``obj``; :class:`AttributeError` when it does not exist."""
    for part in path.split("."):
        if not dataclasses.is_dataclass(obj) or part not in {f.name for f in dataclasses.fields(obj)}:
            raise AttributeError(f"no setting {path!r}")
        obj = getattr(obj, part)
    return obj
