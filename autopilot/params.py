"""MAVLink parameters: every tunable of the autopilot as a named, ranged, persistent parameter.

Pure logic, no sockets and no clock. Three parts:

* :data:`PARAMS`, the table: one :class:`ParamSpec` per tunable, with an ArduPilot-like name
  (<= 16 characters, the MAVLink ``param_id`` limit), a dotted path into
  :class:`~autopilot.config.AutopilotConfig` or :class:`~autopilot.telemetry.TelemetryRates`, an
  inclusive range, a unit and a description. The autopilot's own settings are listed here; each
  controller's and estimator's come from the ``tunable`` fields of its params dataclass, prefixed
  by its registry row (``autopilot/registry.py``), so adding a controller adds its parameters.
  Enum settings map integer codes (definition order) to the Enum's *values*; CTRL_TYPE and
  EST_TYPE codes are the registry positions.
* :class:`ParamStore`: the values in force. ``set`` checks the range, then builds the new frozen
  config with :func:`depthpilot.config.replace_path`, so every dataclass rule (including
  cross-field ones such as eq. (15), lambda < alpha) also refuses; nothing changes on error.
  Accepted values that differ from the base config are persisted atomically as JSON.
* :func:`param_value_msg` and :func:`handle_param_message`: the MAVLink parameter protocol
  (PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET -> PARAM_VALUE, PARAM_ERROR), on a pymavlink
  encoder.

Wire convention (the MAVLink standard's, bytewise, as MAVSDK, QGroundControl and PX4 use it;
:mod:`depthpilot.param_codec`): a FLOAT parameter is advertised as ``MAV_PARAM_TYPE_REAL32``, an
INT, BOOL or ENUM one as ``MAV_PARAM_TYPE_INT32`` whose ``param_value`` holds the int32's 4 bytes
(not the float nearest to it). A PARAM_SET is read by its ``param_type``: an integer type (INT32,
or INT8 .. UINT32) bytewise, for integer-valued parameters only (TYPE_MISMATCH for a FLOAT one);
REAL32 as a real for every parameter, which must be whole for integer-valued ones (C cast: what
MAVProxy and pymavlink send); any other type is a TYPE_MISMATCH. The resolution of a real is
float32, so a value whose float32 equals the one in force is a no-op, and one whose float32 equals
the base value restores the base value exactly (a GCS writing back what it displays changes
nothing). A refused request is answered with PARAM_ERROR (code in :attr:`ParamError.error`) before
the PARAM_VALUE in force.

docs/parameters.md holds :func:`markdown_table`'s output; a test keeps the two equal.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import re
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.config import AutopilotConfig
from autopilot.registry import CONTROLLERS, ESTIMATORS
from autopilot.telemetry import TelemetryRates
from autopilot.tunable import tunables
from depthpilot import param_codec
from depthpilot.config import ConfigError, replace_path
from depthpilot.dialect import mavlink
from depthpilot.files import PersistError, write_json_atomic
from depthpilot.param_codec import ParamErrorCode
from depthpilot.wire import Severity, addressed_to, float32, statustext_bytes

PARAM_FILE_VERSION = 1
"""``version`` field of the persisted JSON file."""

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
    _real("MOT_THR_LIM", "model.thrust_limit_n", 0.1, 10000, "N",
          "Thrust command saturation; at most the thruster full scale"),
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


@dataclass(frozen=True, kw_only=True, slots=True)
class ParamChange:
    """One accepted change, numbered by :attr:`ParamStore.change_count` after it."""

    name: str
    old_value: float
    new_value: float
    spec: ParamSpec
    count: int


class ParamStore:
    """The parameter values in force over a base config, with optional JSON persistence.

    ``config`` / ``telemetry`` are the current frozen objects; replace the running components when
    :attr:`change_count` moves (or from ``on_change``, called once per accepted change, after it is
    stored and persisted; an exception from it propagates but the change stands).

    With ``persist_path``, values saved there are applied at construction (order-independent:
    they are applied in whatever order the cross-field rules allow); a file that cannot be read,
    is not valid JSON of the expected shape, names an unknown parameter or holds a refused value
    raises :class:`ParamError` naming the path: nothing is ignored silently. A missing file means
    no overrides. Loading does not count as a change.
    """

    def __init__(self, config: AutopilotConfig, telemetry: TelemetryRates, persist_path: Path | None = None,
                 *, specs: Sequence[ParamSpec] = PARAMS,
                 on_change: Callable[[ParamChange], None] | None = None) -> None:
        self._specs = {spec.name: spec for spec in specs}
        if len(self._specs) != len(specs):
            raise ParamError("registry", "duplicate parameter names")
        self._names = tuple(self._specs)
        self._index = {name: i for i, name in enumerate(self._names)}
        self._base = (config, telemetry)
        self._current = (config, telemetry)
        self._base_values = {name: self._read(name, self._base) for name in self._names}
        self.persist_path = persist_path
        self.on_change = on_change
        self.change_count = 0
        self.loaded: tuple[str, ...] = ()
        """Names whose values came from the persisted file."""
        if persist_path is not None:
            saved = self._load_file(persist_path)
            try:
                self._current = self._apply_all(self._current, saved)
            except ParamError as exc:
                raise ParamError(str(persist_path), f"saved {exc}") from None
            self.loaded = tuple(saved)

    # -- queries ----------------------------------------------------------------------------------

    @property
    def config(self) -> AutopilotConfig:
        return self._current[0]

    @property
    def telemetry(self) -> TelemetryRates:
        return self._current[1]

    def names(self) -> tuple[str, ...]:
        """All names; position = MAVLink param_index."""
        return self._names

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def spec(self, name: str) -> ParamSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise ParamError(name, "unknown parameter", error=ParamErrorCode.DOES_NOT_EXIST) from None

    def index(self, name: str) -> int:
        """MAVLink param_index of ``name``."""
        self.spec(name)
        return self._index[name]

    def get(self, name: str) -> float:
        """Current value as the wire carries it (Enum code, 0/1, integer, or real)."""
        self.spec(name)
        return self._read(name, self._current)

    def overrides(self) -> dict[str, float]:
        """Values differing from the base config, in registry order (what is persisted)."""
        return self._overrides(self._current)

    def _overrides(self, state: tuple[AutopilotConfig, TelemetryRates]) -> dict[str, float]:
        return {name: value for name in self._names
                if (value := self._read(name, state)) != self._base_values[name]}

    # -- changes ----------------------------------------------------------------------------------

    def set(self, name: str, value: float) -> float:
        """Set ``name`` to ``value``; return the value stored (integers rounded, ranges float32-aware).

        Raises :class:`ParamError` for an unknown name, a non-finite or out-of-range value, a
        config the dataclass validation refuses, or a failed write of the persisted file; nothing
        changes then.
        """
        return self.set_many({name: value})[name]

    def set_many(self, values: Mapping[str, float]) -> dict[str, float]:
        """Set several parameters at once, all or nothing, in any order the cross-field rules allow."""
        old = {name: self.get(name) for name in values}
        new_state = self._apply_all(self._current, values)
        stored = {name: self._read(name, new_state) for name in values}
        changed = [name for name in values if stored[name] != old[name]]
        if not changed:
            return stored
        if self.persist_path is not None:
            self._write_file(self.persist_path, new_state)
        self._current = new_state
        records = [ParamChange(name=name, old_value=old[name], new_value=stored[name],
                               spec=self._specs[name], count=self.change_count + i)
                   for i, name in enumerate(changed, start=1)]
        self.change_count += len(records)
        if self.on_change is not None:
            for record in records:
                self.on_change(record)
        return stored

    # -- internals --------------------------------------------------------------------------------

    def _read(self, name: str, state: tuple[AutopilotConfig, TelemetryRates]) -> float:
        spec = self._specs[name]
        obj = state[0] if spec.target is ParamTarget.AUTOPILOT else state[1]
        try:
            raw = resolve_path(obj, spec.path)
        except AttributeError:
            raise ParamError(name, f"no setting {spec.full_path}") from None
        kind = spec.kind
        if kind is ParamKind.ENUM and isinstance(raw, enum.Enum) and isinstance(raw.value, str):
            return float(spec.code_of(raw.value))
        if kind is ParamKind.BOOL and isinstance(raw, bool):
            return float(raw)
        if kind is ParamKind.INT and isinstance(raw, int) and not isinstance(raw, bool):
            return float(raw)
        if kind is ParamKind.FLOAT and isinstance(raw, float):
            return raw
        raise ParamError(name, f"{spec.full_path} holds {raw!r}, not a {kind.value} setting")

    def _setting(self, spec: ParamSpec, value: float, current: float) -> tuple[float, Any]:
        """(wire value, config value) for ``value``; range-checked."""
        out_of_range = ParamErrorCode.VALUE_OUT_OF_RANGE
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParamError(spec.name, f"expected a number, got {value!r}", error=out_of_range)
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(spec.name, f"{value} is not finite", error=out_of_range)
        if spec.kind is ParamKind.FLOAT:
            if float32(value) == float32(current):
                return current, current
            base = self._base_values[spec.name]
            if float32(value) == float32(base):
                value = base
            if not float32(spec.min_value) <= float32(value) <= float32(spec.max_value):
                raise ParamError(spec.name, f"{_fmt(value)} outside {spec.range_text()}", error=out_of_range)
            value = min(max(value, spec.min_value), spec.max_value)
            return value, value
        if value != round(value):  # 1.6 is no controller code: refused, not rounded into one
            raise ParamError(spec.name, f"{_fmt(value)} is not a whole number", error=out_of_range)
        code = round(value)
        if spec.kind is ParamKind.ENUM:
            for c, enum_value in spec.choices:
                if c == code:
                    return float(code), enum_value
            raise ParamError(spec.name, f"{_fmt(value)} is not one of {spec.range_text()}", error=out_of_range)
        if not spec.min_value <= code <= spec.max_value:
            raise ParamError(spec.name, f"{_fmt(value)} outside {spec.range_text()}", error=out_of_range)
        return float(code), (bool(code) if spec.kind is ParamKind.BOOL else code)

    def _apply_one(self, state: tuple[AutopilotConfig, TelemetryRates], name: str,
                   value: float) -> tuple[AutopilotConfig, TelemetryRates]:
        spec = self.spec(name)
        wire, setting = self._setting(spec, value, self._read(name, state))
        if wire == self._read(name, state):
            return state
        config, telemetry = state
        try:
            if spec.target is ParamTarget.AUTOPILOT:
                return replace_path(config, spec.path, setting), telemetry
            return config, replace_path(telemetry, spec.path, setting)
        except ConfigError as exc:
            raise ParamError(name, f"refused by the config: {exc}",
                             error=ParamErrorCode.VALUE_OUT_OF_RANGE) from None

    def _apply_all(self, state: tuple[AutopilotConfig, TelemetryRates],
                   values: Mapping[str, float]) -> tuple[AutopilotConfig, TelemetryRates]:
        """Apply every value, retrying those a cross-field rule refuses until no progress."""
        pending = dict(values)
        for name, value in pending.items():  # fail fast on what no order can fix
            self._setting(self.spec(name), value, self._read(name, state))
        while pending:
            first_error: ParamError | None = None
            for name, value in list(pending.items()):
                try:
                    state = self._apply_one(state, name, value)
                except ParamError as exc:
                    first_error = first_error or exc
                else:
                    del pending[name]
            if first_error is not None and len(pending) == len(values):
                raise first_error
            values = dict(pending)
        return state

    def _load_file(self, path: Path) -> dict[str, float]:
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return {}
        except (OSError, UnicodeDecodeError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise ParamError(str(path), f"cannot read: {reason}") from None
        try:
            doc = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise ParamError(str(path), f"not valid JSON: {exc}") from None
        if not isinstance(doc, dict) or doc.get("version") != PARAM_FILE_VERSION:
            raise ParamError(str(path), f"expected an object with version {PARAM_FILE_VERSION}")
        unknown = sorted(set(doc) - {"version", "params"})
        if unknown:
            raise ParamError(str(path), f"unknown field(s) {', '.join(map(repr, unknown))}")
        params = doc.get("params")
        if not isinstance(params, dict):
            raise ParamError(str(path), "expected a 'params' object")
        for name, value in params.items():
            if name not in self._specs:
                raise ParamError(str(path), f"unknown parameter {name!r}")
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ParamError(str(path), f"{name}: expected a finite number, got {value!r}")
        return {name: float(value) for name, value in params.items()}

    def _write_file(self, path: Path, state: tuple[AutopilotConfig, TelemetryRates]) -> None:
        try:
            write_json_atomic(path, {"version": PARAM_FILE_VERSION, "params": self._overrides(state)})
        except PersistError as exc:
            raise ParamError(str(path), str(exc).removeprefix(f"{path}: "),
                             error=ParamErrorCode.PERMISSION_DENIED) from None


# -- MAVLink parameter protocol -------------------------------------------------------------------

PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})
"""Message types :func:`handle_param_message` answers; it returns [] for any other."""


def decode_param_id(raw: str | bytes) -> str:
    """A received ``param_id`` (char[16], NUL-padded or not) as a str."""
    text = raw.decode("ascii", errors="replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return text.split("\0", 1)[0]


def param_value_msg(store: ParamStore, mav: mavlink.MAVLink, name: str, *,
                    c_cast: bool = False) -> mavlink.MAVLink_param_value_message:
    """PARAM_VALUE for ``name``: typed by its kind (REAL32, or INT32 bytewise), count and index set.

    ``c_cast``: REAL32 carrying the value itself whatever the kind: the echo of a REAL32
    PARAM_SET, answered in the convention the client used (MAVProxy, pymavlink's ``mavset`` compare
    the echo with what they sent; docs/parameters.md). Packs bit-exactly
    (:func:`depthpilot.param_codec.param_value_message`); ``mav`` is the encoder it will be sent
    with (kept for the call shape, the message needs nothing from it).
    """
    spec = store.spec(name)
    param_type = param_codec.REAL32 if c_cast else spec.param_type
    return param_codec.param_value_message(name.encode("ascii"), store.get(name), param_type,
                                           len(store), store.index(name))


def param_set_value(spec: ParamSpec, msg: Any) -> float:
    """The value a PARAM_SET for ``spec`` asks for, read by its ``param_type``.

    REAL32: the real (C cast; refused later unless whole for integer-valued parameters). An integer type for
    an INT, BOOL or ENUM parameter: the integer in the 4 bytes (bytewise). Anything else (an
    integer type for a FLOAT parameter, REAL64, INT64, UINT64, unknown codes) raises
    :class:`ParamError` with TYPE_MISMATCH.
    """
    param_type = int(msg.param_type)
    if param_type == param_codec.REAL32:
        return float(msg.param_value)
    if param_codec.is_integer_type(param_type) and spec.kind is not ParamKind.FLOAT:
        return param_codec.decode_message(msg)
    raise ParamError(spec.name, f"sent as {param_codec.type_name(param_type)}, is "
                     f"{param_codec.type_name(spec.param_type)}", error=ParamErrorCode.TYPE_MISMATCH)


def _asked_id(msg: Any) -> bytes:
    """The ``param_id`` bytes of a request, as received (up to the first NUL)."""
    raw = getattr(msg, "_param_id_raw", None)  # pymavlink keeps the received bytes there
    if isinstance(raw, bytes | bytearray):
        return bytes(raw).split(b"\0", 1)[0][:PARAM_ID_MAX_LEN]
    return decode_param_id(msg.param_id).encode("ascii", errors="replace")[:PARAM_ID_MAX_LEN]


def param_error_msg(mav: mavlink.MAVLink, request: Any, param_id: bytes, param_index: int,
                    error: int) -> mavlink.MAVLink_param_error_message:
    """PARAM_ERROR answering ``request``, addressed to its sender."""
    return mav.param_error_encode(request.get_srcSystem(), request.get_srcComponent(), param_id,
                                  param_index, error)


def handle_param_message(store: ParamStore, mav: mavlink.MAVLink, msg: Any, *, system_id: int,
                         component_id: int, explain_refusals: bool = True) -> list[Any]:
    """The messages answering ``msg`` under the MAVLink parameter protocol ([] when none).

    * PARAM_REQUEST_LIST: one PARAM_VALUE per parameter, in index order.
    * PARAM_REQUEST_READ: PARAM_VALUE for ``param_index`` (or ``param_id`` when the index is
      negative); an unknown index or name gets PARAM_ERROR DOES_NOT_EXIST with the ``param_id``
      asked and the ``param_index`` asked (-1 when asked by name).
    * PARAM_SET (value read by :func:`param_set_value`): PARAM_VALUE with the value in force
      afterwards when accepted. When refused: PARAM_ERROR first (so that a
      client such as MAVSDK reports the error rather than resending on the unchanged value),
      then the PARAM_VALUE in force, then (``explain_refusals``) a STATUSTEXT warning with the
      reason. Codes: :class:`~depthpilot.param_codec.ParamErrorCode`. An unknown name gets
      PARAM_ERROR DOES_NOT_EXIST alone. PARAM_ERROR's ``param_index`` is -1 for a PARAM_SET.

    PARAM_ERROR goes to the requester (target = the request's source system and component).
    Messages addressed to another system or component (0 = broadcast is accepted) and other
    message types get no answer.
    """
    kind = msg.get_type()
    if kind not in PARAM_MESSAGES or not addressed_to(msg, system_id, component_id):
        return []
    if kind == "PARAM_REQUEST_LIST":
        return [param_value_msg(store, mav, name) for name in store.names()]
    missing = ParamErrorCode.DOES_NOT_EXIST
    if kind == "PARAM_REQUEST_READ":
        index = int(msg.param_index)
        if index >= 0:
            if index >= len(store):
                return [param_error_msg(mav, msg, _asked_id(msg), index, missing)]
            name = store.names()[index]
        else:
            name = decode_param_id(msg.param_id)
            if name not in store:
                return [param_error_msg(mav, msg, _asked_id(msg), -1, missing)]
        return [param_value_msg(store, mav, name)]
    name = decode_param_id(msg.param_id)
    if name not in store:
        return [param_error_msg(mav, msg, _asked_id(msg), -1, missing)]
    c_cast = int(msg.param_type) == param_codec.REAL32  # echo in the client's convention
    try:
        store.set(name, param_set_value(store.spec(name), msg))
    except ParamError as exc:
        error = exc.error if exc.error is not None else ParamErrorCode.VALUE_OUT_OF_RANGE
        replies = [param_error_msg(mav, msg, name.encode("ascii"), -1, error),
                   param_value_msg(store, mav, name, c_cast=c_cast)]
        if explain_refusals:
            text = statustext_bytes(f"{name} refused: {exc.reason}")
            replies.append(mav.statustext_encode(Severity.WARNING, text))
        return replies
    return [param_value_msg(store, mav, name, c_cast=c_cast)]


# -- documentation ---------------------------------------------------------------------------------


def markdown_table(specs: Sequence[ParamSpec] = PARAMS, config: AutopilotConfig | None = None,
                   telemetry: TelemetryRates | None = None) -> str:
    """The parameter table of docs/parameters.md (defaults from ``config`` / ``telemetry``)."""
    store = ParamStore(config or AutopilotConfig(), telemetry or TelemetryRates(), specs=specs)
    lines = ["| index | name | type | unit | range | default | meaning | config path |",
             "|---|---|---|---|---|---|---|---|"]
    for index, spec in enumerate(specs):
        value = store.get(spec.name)
        if spec.kind is ParamKind.ENUM:
            default = f"{int(value)} {dict(spec.choices)[int(value)]}"
        elif spec.kind is ParamKind.FLOAT:
            default = _fmt(value)
        else:
            default = str(int(value))
        meaning = spec.description + (" (applied at restart)" if spec.reboot_required else "")
        cells = [str(index), f"`{spec.name}`", param_codec.type_name(spec.param_type), spec.unit,
                 spec.range_text(), default, meaning, f"`{spec.full_path}`"]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines) + "\n"
