"""A campaign SPEC: what to fly (arms), over which dispersions (factors), how many samples.

A SPEC is a TOML file (docs/campaigns.md)::

    [campaign]   runs, seed, sampler, duration_s, mission, ... (see :class:`CampaignSettings`)
    [[arm]]      name, preset, controller, estimator (optional), params = {MAVLink name = value}
    [factors]    name = [lo, hi] (sampled uniformly) or a number (fixed); names in :data:`FACTORS`

Validation refuses unknown keys, wrong types and bad ranges with the key named
(:class:`~depthpilot.config.ConfigError`), before anything runs. Sampling is pure:
:func:`sample_unit` gives the unit-cube design of ``scipy.stats.qmc`` for the sampler and seed,
:meth:`CampaignSpec.samples` maps it onto the factor ranges. Every arm flies the same samples
with the same seeds (common random numbers), so arms are compared pair by pair.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import qmc

from depthpilot import kinds
from depthpilot.config import ConfigError
from depthpilot.presets import PRESETS
from depthpilot.vehicle import VEHICLES, load_vehicle


class Sampler(enum.Enum):
    """Design of the samples over the factor box (``scipy.stats.qmc``)."""

    SOBOL = "sobol"
    """Scrambled Sobol' sequence (low discrepancy; best with a power-of-two ``runs``)."""
    LHS = "lhs"
    """Latin hypercube: each factor's range cut into ``runs`` strata, one sample per stratum."""
    RANDOM = "random"
    """Independent uniform draws."""


@dataclass(frozen=True, slots=True)
class FactorDef:
    """A dispersion a SPEC may set: its unit, allowed range and what it changes in the run."""

    name: str
    unit: str
    lo: float
    hi: float
    applies_to: str
    """Where the value lands (documentation; :mod:`campaign.runner` applies it)."""
    hi_open: bool = False
    """The upper bound itself is not allowed (an amplitude < 1)."""

    def check(self, value: float, where: str) -> None:
        ok = self.lo <= value < self.hi if self.hi_open else self.lo <= value <= self.hi
        if not (math.isfinite(value) and ok):
            close = ")" if self.hi_open else "]"
            raise ConfigError(f"{where}: {value!r} is outside [{self.lo:g}, {self.hi:g}{close} ({self.unit})")


FACTORS: dict[str, FactorDef] = {f.name: f for f in (
    # Vehicle (the plant; the autopilot's nominal model is not changed: a mismatch).
    FactorDef("mass_scale", "x", 0.1, 10.0,
              "plant mass m (rigid and added) = the arm's vehicle's x value, at the same net buoyancy"),
    FactorDef("drag_scale", "x", 0.0, 10.0, "plant damping c (quadratic and linear) = the vehicle's x value"),
    FactorDef("buoyancy_n", "N", -500.0, 500.0, "net buoyancy b (N, + pushes up), instead of the vehicle's"),
    FactorDef("buoyancy_offset_n", "N", -500.0, 500.0,
              "added to the net buoyancy (N, + up): trim error, foam, a flooded tube"),
    FactorDef("payload_kg", "kg", -50.0, 50.0,
              "rigid mass added (kg, negative: removed); its weight lowers the net buoyancy by value x g"),
    FactorDef("mass_variation", "", 0.0, 1.0, "amplitude a_m of m(t) = m (1 + a_m sin 2 pi f_m t)", True),
    FactorDef("mass_variation_freq_hz", "Hz", 0.0, 10.0, "f_m of m(t)"),
    FactorDef("drag_variation", "", 0.0, 1.0, "amplitude a_c of c(t)", True),
    FactorDef("drag_variation_freq_hz", "Hz", 0.0, 10.0, "f_c of c(t)"),
    # Sea.
    FactorDef("disturbance_n", "N", 0.0, 1000.0, "bound of the random disturbance d (N)"),
    FactorDef("disturbance_hold_s", "s", 0.001, 10.0, "hold time of each disturbance draw"),
    FactorDef("current_sigma_n", "N", 0.0, 1000.0,
              "slow disturbance (current, tether pull; V7): stationary sigma of the Ornstein-Uhlenbeck force"),
    FactorDef("current_time_constant_s", "s", 0.1, 3600.0, "slow disturbance correlation time (default 30 s)"),
    FactorDef("waves_hs_m", "m", 0.0, 20.0, "surface waves' significant height H_s (m; V4-V6; 0 = flat)"),
    FactorDef("waves_tp_s", "s", 1.0, 30.0, "surface waves' peak period T_p (s; default 6 s)"),
    # Sensor (the autopilot's estimator settings are not changed).
    FactorDef("noise_m", "m", 0.0, 1.0, "pressure sensor noise sigma (m of water)"),
    FactorDef("sensor_delay_s", "s", 0.0, 10.0, "sensor transport delay (whole sample periods)"),
    FactorDef("sensor_rate_hz", "Hz", 1.0, 1000.0,
              "sample rate, snapped to physics_rate / n; also the control rate (lockstep steps once a sample)"),
    FactorDef("bias_drift_m_sqrt_s", "m/sqrt(s)", 0.0, 1.0, "random-walk bias intensity (m of water)"),
    FactorDef("spike_rate", "", 0.0, 1.0, "probability of an outlier per sample"),
    FactorDef("spike_m", "m", 0.0, 100.0, "outlier size (m of water; default 0.5)"),
    FactorDef("dropout_rate", "", 0.0, 1.0, "probability that a sample is lost", True),
    # Thruster.
    FactorDef("thrust_limit_n", "N", 0.1, 10_000.0,
              "linear thrusters' full scale (N); the autopilot's full scale follows, its clamp is "
              "min(preset, value)"),
    FactorDef("supply_v", "V", 10.0, 20.0,
              "curve thrusters' supply voltage (V); the autopilot's model keeps its own (a mismatch)"),
    FactorDef("thruster_lag_s", "s", 0.0, 10.0, "first-order thruster lag time constant"),
    FactorDef("thruster_slew_n_s", "N/s", 0.0, 1e6, "thrust slew-rate limit (0 = none)"),
    # Initial state.
    FactorDef("initial_depth_m", "m", -100.0, 100.0, "z(0) (m, + down); the mission starts at its own depth"),
    FactorDef("initial_rate_m_s", "m/s", -10.0, 10.0, "z'(0) (m/s)"),
)}
"""Every factor a SPEC may name (docs/campaigns.md lists them with their targets)."""

_ARM_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,39}$")


def _where(*parts: str) -> str:
    return ".".join(parts)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    return float(value)


def _integer(value: Any, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if not lo <= value <= hi:
        raise ConfigError(f"{where}: {value} is outside [{lo}, {hi}]")
    return value


def _unknown(table: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(extra)} (allowed: {', '.join(allowed)})")


@dataclass(frozen=True, kw_only=True, slots=True)
class CampaignSettings:
    """The ``[campaign]`` table."""

    runs: int
    """Samples per arm (each arm flies every sample)."""
    seed: int = 0
    """Seeds the design and, through :meth:`CampaignSpec.run_seed`, every run's random streams."""
    sampler: Sampler = Sampler.SOBOL
    duration_s: float = 60.0
    """Simulated seconds of each run."""
    mission: str = "paper"
    """``paper`` (the paper's trajectory) or a mission file (TOML or QGC WPL), relative to the SPEC."""
    convergence_band_m: float = 0.02
    """|true depth - desired depth| band of the convergence time (m)."""
    convergence_hold_s: float = 5.0
    """A run converged only if it then stays inside the band for at least this long before the end
    (with noise, a run that enters the band in its last steps by chance has not converged);
    default 5 s, or a quarter of ``duration_s`` if less."""
    convergence_window_s: float = 0.0
    """0: the band holds |error| at every step (the paper's sense). > 0: it holds the RMS of the error
    over every window of this length instead: under sensor noise a run whose error is a few mm of
    noise around the setpoint converged, though single steps leave a narrow band
    (:func:`converged_since_s`)."""
    transient_s: float = 20.0
    """RMSE and max error are taken over t >= transient_s (the paper's 20 s; default 20 s, or a
    third of ``duration_s`` if less)."""
    divergence_m: float = 5.0
    """A run whose |error| exceeds this after ``transient_s`` is recorded as diverged (m)."""
    worst_runs: int = 3
    """Worst runs of each arm re-flown and plotted in the report."""
    batch_size: int = 0
    """Runs per Dask task; 0 = automatic (about 8 tasks per worker, at most 25 runs each)."""
    seed_pairs: tuple[tuple[int, int], ...] = ()
    """Explicit ``[sensor seed, disturbance seed]`` of each sample, instead of the seeds drawn from
    ``seed`` (to re-fly runs known by their seeds, e.g. the seeds a controller was tuned on); as many
    as ``runs``. The design of the factor values still comes from ``seed``."""

    _KEYS = ("runs", "seed", "sampler", "duration_s", "mission", "convergence_band_m", "convergence_hold_s",
             "convergence_window_s", "transient_s", "divergence_m", "worst_runs", "batch_size", "seed_pairs")

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> CampaignSettings:
        w = "campaign"
        if not isinstance(table, Mapping):
            raise ConfigError("campaign: expected a table")
        _unknown(table, cls._KEYS, w)
        if "runs" not in table:
            raise ConfigError("campaign.runs: missing (samples per arm)")
        sampler_raw = table.get("sampler", "sobol")
        try:
            sampler = Sampler(sampler_raw)
        except ValueError:
            raise ConfigError(f"campaign.sampler: {sampler_raw!r} is not one of "
                              f"{', '.join(s.value for s in Sampler)}") from None
        mission = table.get("mission", "paper")
        if not isinstance(mission, str) or not mission:
            raise ConfigError(f"campaign.mission: expected 'paper' or a file name, got {mission!r}")
        pairs_raw = table.get("seed_pairs", [])
        if not isinstance(pairs_raw, list) or not all(isinstance(p, list) and len(p) == 2 for p in pairs_raw):
            raise ConfigError("campaign.seed_pairs: expected a list of [sensor seed, disturbance seed]")
        seed_pairs = tuple((_integer(p[0], f"campaign.seed_pairs[{i}][0]", 0, 2**31 - 2),
                            _integer(p[1], f"campaign.seed_pairs[{i}][1]", 0, 2**31 - 1))
                           for i, p in enumerate(pairs_raw))
        out = cls(
            seed_pairs=seed_pairs,
            runs=_integer(table["runs"], "campaign.runs", 1, 10_000_000),
            seed=_integer(table.get("seed", 0), "campaign.seed", 0, 2**32 - 1),
            sampler=sampler,
            duration_s=_number(table.get("duration_s", 60.0), "campaign.duration_s"),
            mission=mission,
            convergence_band_m=_number(table.get("convergence_band_m", 0.02), "campaign.convergence_band_m"),
            convergence_hold_s=_number(table.get("convergence_hold_s", min(5.0, 0.25 * _number(
                table.get("duration_s", 60.0), "campaign.duration_s"))), "campaign.convergence_hold_s"),
            convergence_window_s=_number(table.get("convergence_window_s", 0.0),
                                         "campaign.convergence_window_s"),
            transient_s=_number(table.get("transient_s", min(20.0, _number(
                table.get("duration_s", 60.0), "campaign.duration_s") / 3.0)), "campaign.transient_s"),
            divergence_m=_number(table.get("divergence_m", 5.0), "campaign.divergence_m"),
            worst_runs=_integer(table.get("worst_runs", 3), "campaign.worst_runs", 0, 100),
            batch_size=_integer(table.get("batch_size", 0), "campaign.batch_size", 0, 100_000),
        )
        if not 1.0 <= out.duration_s <= 86_400.0:
            raise ConfigError(f"campaign.duration_s: {out.duration_s!r} is outside [1, 86400] s")
        if not 0.0 <= out.transient_s < out.duration_s:
            raise ConfigError(f"campaign.transient_s: {out.transient_s!r} must be in [0, duration_s)")
        if not 0.0 < out.convergence_band_m <= 10.0:
            raise ConfigError("campaign.convergence_band_m: must be in (0, 10] m")
        if not 0.0 <= out.convergence_hold_s < out.duration_s:
            raise ConfigError(f"campaign.convergence_hold_s: {out.convergence_hold_s!r} "
                              "must be in [0, duration_s)")
        if not 0.0 <= out.convergence_window_s < out.duration_s:
            raise ConfigError(f"campaign.convergence_window_s: {out.convergence_window_s!r} "
                              "must be in [0, duration_s)")
        if not 0.0 < out.divergence_m <= 1000.0:
            raise ConfigError("campaign.divergence_m: must be in (0, 1000] m")
        if out.seed_pairs and len(out.seed_pairs) != out.runs:
            raise ConfigError(f"campaign.seed_pairs: {len(out.seed_pairs)} pairs for {out.runs} runs "
                              "(one [sensor, disturbance] pair per sample)")
        return out


@dataclass(frozen=True, kw_only=True, slots=True)
class ArmSpec:
    """One ``[[arm]]``: a controller configuration flown over every sample."""

    name: str
    preset: str
    controller: str
    estimator: str | None = None
    """Estimator kind; None keeps the preset's noisy-scenario estimator."""
    params: tuple[tuple[str, float], ...] = ()
    """Overrides by MAVLink parameter name, applied as a PARAM_SET would be (validated)."""
    vehicle: str | None = None
    """What the arm flies: a shipped vehicle's name or a vehicle file (resolved against the SPEC's
    folder); None: the preset's."""
    model_vehicle: str | None = None
    """The autopilot's model of the vehicle, if not ``vehicle`` itself (a deliberate mismatch)."""
    params_file: str | None = None
    """A parameter file (``{"version": 1, "params": {...}}``, what ``--params-file`` and ``tune``
    write), resolved against the SPEC's folder; its values apply first, then ``params``."""

    _KEYS = ("name", "preset", "controller", "estimator", "params", "vehicle", "model_vehicle", "params_file")

    @classmethod
    def from_table(cls, table: Any, index: int) -> ArmSpec:
        w = f"arm[{index}]"
        if not isinstance(table, Mapping):
            raise ConfigError(f"{w}: expected a table")
        _unknown(table, cls._KEYS, w)
        for key in ("name", "preset", "controller"):
            if key not in table:
                raise ConfigError(f"{w}.{key}: missing")
            if not isinstance(table[key], str):
                raise ConfigError(f"{w}.{key}: expected a string, got {table[key]!r}")
        name = table["name"]
        if not _ARM_NAME.match(name):
            raise ConfigError(f"{w}.name: {name!r} must be 1-40 letters, digits, '_', '-' or '.'")
        if table["preset"] not in PRESETS:
            raise ConfigError(f"{w}.preset: {table['preset']!r} is not one of {', '.join(PRESETS)}")
        ctrl_names = [k.name for k in kinds.controllers()]
        if table["controller"] not in ctrl_names:
            raise ConfigError(f"{w}.controller: {table['controller']!r} is not one of {', '.join(ctrl_names)}")
        estimator = table.get("estimator")
        est_names = [k.name for k in kinds.estimators()]
        if estimator is not None and estimator not in est_names:
            raise ConfigError(f"{w}.estimator: {estimator!r} is not one of {', '.join(est_names)}")
        raw = table.get("params", {})
        if not isinstance(raw, Mapping):
            raise ConfigError(f"{w}.params: expected a table of MAVLink parameter = number")
        params = tuple((str(k), _number(v, f"{w}.params.{k}")) for k, v in raw.items())
        vehicles = {}
        for key in ("vehicle", "model_vehicle"):
            value = table.get(key)
            if value is not None and (not isinstance(value, str) or not value):
                raise ConfigError(f"{w}.{key}: expected a vehicle name or file, got {value!r}")
            vehicles[key] = value
        params_file = table.get("params_file")
        if params_file is not None and (not isinstance(params_file, str) or not params_file):
            raise ConfigError(f"{w}.params_file: expected a file name, got {params_file!r}")
        return cls(name=name, preset=table["preset"], controller=table["controller"], estimator=estimator,
                   params=params, params_file=params_file, **vehicles)


@dataclass(frozen=True, slots=True)
class FactorRange:
    """A factor of the SPEC: sampled uniformly on [lo, hi], or fixed (lo == hi)."""

    name: str
    lo: float
    hi: float

    @property
    def sampled(self) -> bool:
        return self.hi > self.lo


@dataclass(frozen=True, kw_only=True, slots=True)
class CampaignSpec:
    """A validated SPEC. ``base_dir`` resolves a mission file named relative to the SPEC."""

    settings: CampaignSettings
    arms: tuple[ArmSpec, ...]
    factors: tuple[FactorRange, ...]
    base_dir: Path
    text: str = ""
    """The SPEC's TOML text (stored with the results; its hash guards ``--resume``)."""

    @property
    def fingerprint(self) -> str:
        """SHA-256 of the SPEC text and of the mission file it names: a resumed campaign must have
        the same (a changed mission would mix two missions in one table)."""
        digest = hashlib.sha256(self.text.encode())
        path = self.mission_path
        if path is not None:
            try:
                digest.update(b"\0mission\0" + path.read_bytes())
            except OSError as exc:
                raise ConfigError(f"campaign.mission: {path}: {exc.strerror}") from None
        for arm in self.arms:
            if arm.params_file is not None:
                try:
                    digest.update(b"\0params\0" + Path(arm.params_file).read_bytes())
                except OSError as exc:
                    raise ConfigError(f"arm {arm.name}: {arm.params_file}: {exc.strerror}") from None
            for source in (arm.vehicle, arm.model_vehicle):
                if source is None:
                    continue
                digest.update(b"\0vehicle\0" + source.encode())
                if source not in VEHICLES:  # a file edited between runs is another vehicle
                    try:
                        digest.update(Path(source).read_bytes())
                    except OSError as exc:
                        raise ConfigError(f"arm {arm.name}: {source}: {exc.strerror}") from None
        return digest.hexdigest()

    @property
    def sampled(self) -> tuple[FactorRange, ...]:
        """The factors that vary (the columns of the design)."""
        return tuple(f for f in self.factors if f.sampled)

    @property
    def mission_path(self) -> Path | None:
        m = self.settings.mission
        return None if m == "paper" else (self.base_dir / m)

    def arm(self, name: str) -> ArmSpec:
        for a in self.arms:
            if a.name == name:
                return a
        raise ConfigError(f"no arm {name!r} (arms: {', '.join(a.name for a in self.arms)})")

    def samples(self) -> np.ndarray:
        """(runs, len(factors)) factor values of every sample, in :attr:`factors` order."""
        n = self.settings.runs
        unit = sample_unit(self.settings.sampler, n, len(self.sampled), self.settings.seed)
        out = np.empty((n, len(self.factors)))
        col = 0
        for j, f in enumerate(self.factors):
            if f.sampled:
                out[:, j] = f.lo + unit[:, col] * (f.hi - f.lo)
                col += 1
            else:
                out[:, j] = f.lo
        return out

    def run_seed(self, sample: int) -> int:
        """The disturbance seed of sample ``sample`` (the sensor's is :meth:`sensor_seed`): the same in
        every arm (common random numbers), independent between samples; the pair's second number
        with ``seed_pairs``."""
        if self.settings.seed_pairs:
            return self.settings.seed_pairs[sample][1]
        state = np.random.SeedSequence([self.settings.seed, sample]).generate_state(1, np.uint32)
        return int(state[0]) & 0x7FFF_FFFF

    def sensor_seed(self, sample: int) -> int:
        """The sensor seed of sample ``sample``: :meth:`run_seed` + 1 (as ``depthpilot-sitl --seed``),
        or the pair's first number with ``seed_pairs``."""
        if self.settings.seed_pairs:
            return self.settings.seed_pairs[sample][0]
        return self.run_seed(sample) + 1


def sample_unit(sampler: Sampler, n: int, dims: int, seed: int) -> np.ndarray:
    """(n, dims) points in [0, 1)^dims from ``scipy.stats.qmc`` (deterministic in ``seed``)."""
    if dims == 0:
        return np.empty((n, 0))
    if sampler is Sampler.SOBOL:
        engine: qmc.QMCEngine = qmc.Sobol(d=dims, scramble=True, seed=seed)
        m = math.ceil(math.log2(n)) if n > 1 else 0
        return engine.random_base2(m)[:n]  # a prefix of a power-of-two set (balance warning avoided)
    if sampler is Sampler.LHS:
        return qmc.LatinHypercube(d=dims, seed=seed).random(n)
    return np.random.default_rng(seed).random((n, dims))


def _factor(name: str, value: Any) -> FactorRange:
    w = f"factors.{name}"
    if name not in FACTORS:
        raise ConfigError(f"{w}: unknown factor (known: {', '.join(FACTORS)})")
    fd = FACTORS[name]
    if isinstance(value, list):
        if len(value) != 2:
            raise ConfigError(f"{w}: expected [lo, hi] or a number")
        lo, hi = _number(value[0], f"{w}[0]"), _number(value[1], f"{w}[1]")
        fd.check(lo, f"{w}[0]")
        fd.check(hi, f"{w}[1]")
        if not hi > lo:
            raise ConfigError(f"{w}: [lo, hi] needs lo < hi, got [{lo:g}, {hi:g}]")
        return FactorRange(name, lo, hi)
    x = _number(value, w)
    fd.check(x, w)
    return FactorRange(name, x, x)


def _resolve_vehicles(arm: ArmSpec, index: int, base_dir: Path) -> ArmSpec:
    """The arm with its vehicle files resolved against the SPEC's folder, each loaded once to refuse
    a bad one here (one line naming the arm, the file and the field)."""
    resolved: dict[str, str | None] = {}
    for key in ("vehicle", "model_vehicle"):
        value: str | None = getattr(arm, key)
        if value is not None and value not in VEHICLES:
            value = str((base_dir / value).resolve())
        if value is not None:
            try:
                load_vehicle(value)
            except ConfigError as exc:
                raise ConfigError(f"arm[{index}].{key}: {exc}") from None
        resolved[key] = value
    arm = dataclasses.replace(arm, vehicle=resolved["vehicle"], model_vehicle=resolved["model_vehicle"])
    if arm.params_file is None:
        return arm
    path = (base_dir / arm.params_file).resolve()
    inline = dict(arm.params)
    saved = read_params_file(path, f"arm[{index}].params_file")
    merged = {**saved, **inline}
    return dataclasses.replace(arm, params_file=str(path), params=tuple(merged.items()))


def read_params_file(path: Path, where: str) -> dict[str, float]:
    """The ``params`` of a parameter file (``--params-file``'s JSON, version 1); names and values are
    checked when the arm is resolved, as PARAM_SET would check them."""
    import json

    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{where}: {path}: {exc.strerror}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{where}: {path}: not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("version") != 1 or not isinstance(doc.get("params"), dict):
        raise ConfigError(f"{where}: {path}: expected {{\"version\": 1, \"params\": {{NAME: value}}}}")
    return {str(k): _number(v, f"{where}: {path}: {k}") for k, v in doc["params"].items()}


def spec_from_toml(text: str, base_dir: Path, where: str = "<spec>") -> CampaignSpec:
    """Parse and validate a SPEC; :class:`ConfigError` names the first bad key."""
    return spec_from_doc(parse_toml(text, where), text, base_dir, where)


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """The TOML document, or :class:`ConfigError` naming ``where`` and the line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def spec_from_doc(doc: Mapping[str, Any], text: str, base_dir: Path, where: str = "<spec>") -> CampaignSpec:
    """Validate a parsed SPEC (``text`` is kept with it: its hash guards ``--resume``)."""
    _unknown(doc, ("campaign", "arm", "factors"), where)
    if "campaign" not in doc:
        raise ConfigError(f"{where}: missing [campaign] table")
    settings = CampaignSettings.from_table(doc["campaign"])
    arms_raw = doc.get("arm")
    if not isinstance(arms_raw, list) or not arms_raw:
        raise ConfigError(f"{where}: at least one [[arm]] is needed")
    arms = tuple(ArmSpec.from_table(t, i) for i, t in enumerate(arms_raw))
    names = [a.name for a in arms]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"arm.name: duplicate {', '.join(dup)}")
    factors_raw = doc.get("factors", {})
    if not isinstance(factors_raw, Mapping):
        raise ConfigError("factors: expected a table")
    factors = tuple(_factor(k, v) for k, v in factors_raw.items())
    arms = tuple(_resolve_vehicles(a, i, base_dir) for i, a in enumerate(arms))
    spec = CampaignSpec(settings=settings, arms=arms, factors=factors, base_dir=base_dir, text=text)
    if spec.mission_path is not None and not spec.mission_path.is_file():
        raise ConfigError(f"campaign.mission: no file {spec.mission_path}")
    return spec


def load_spec(path: Path) -> CampaignSpec:
    """Read and validate the SPEC file at ``path``."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: {exc.strerror}") from None
    return spec_from_toml(text, path.resolve().parent, str(path))
