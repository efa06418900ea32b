"""A tuning SPEC: a campaign SPEC (what is flown, over which dispersions) plus a ``[tune]`` table.

::

    [campaign]  runs per trial, seed, duration_s, mission...   (campaign/spec.py)
    [factors]   the distribution the controller is tuned over
    [tune]      trials, sampler, seed, heldout_runs, heldout_seed
    [tune.arm]  name, preset, controller, estimator, vehicle, model_vehicle, params (fixed)
    [tune.params]      NAME = { lo, hi, scale = "linear" | "log" }   the MAVLink parameters searched
    [tune.objective]   metric, statistic (mean | median | quantile | cvar), level, failure_penalty
    [[tune.constraint]] metric, statistic, level, max

Validation refuses what a campaign SPEC refuses, plus a parameter that is not a real or integer
MAVLink parameter, a range outside the parameter's own, and a range end that PARAM_SET would refuse
with the others at their start (each end is applied through the autopilot's ``ParamStore``), before
anything runs. Pure: no I/O but reading the files the SPEC names.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.param_store import ParamStore
from autopilot.param_table import PARAMS, ParamError, ParamKind
from autopilot.telemetry import TelemetryRates
from campaign.runner import METRICS, Status
from campaign.spec import ArmSpec, CampaignSpec, parse_toml, spec_from_doc
from depthpilot.config import ConfigError

SPECS = {p.name: p for p in PARAMS}

TUNE_ARM = "tuned"
"""Name of the arm inside each trial's campaign."""


class SamplerKind(enum.Enum):
    """Optuna's sampler driving the search."""

    TPE = "tpe"
    """Tree-structured Parzen estimator (``optuna.samplers.TPESampler``, multivariate); constraints
    are passed to it as well as added to the value."""
    CMAES = "cmaes"
    """CMA-ES (``optuna.samplers.CmaEsSampler``): its distribution starts at the centre of the box
    (Optuna 5 deprecates ``x0``); trial 0, the start, is flown as the reference all the same."""


class StatisticKind(enum.Enum):
    """How the per-run values of a trial become one number."""

    MEAN = "mean"
    MEDIAN = "median"
    QUANTILE = "quantile"
    """The ``level`` quantile (linear interpolation, numpy's default)."""
    CVAR = "cvar"
    """Conditional value at risk over whole runs: the mean of the worst ceil((1 - level) n) runs, i.e.
    the CVaR at the level whose tail is a whole number of runs, at least the stated share (24 runs at
    level 0.9: the worst 3, 12.5 %); a tail measure that, unlike a quantile, sees how bad the tail is.
    (Rockafellar-Uryasev's fractional form would weight the third run 0.4 instead of 1.)"""


FAILED_DEFAULT = (Status.ERROR.value, Status.NAN.value, Status.FAILSAFE.value, Status.DIVERGED.value)
"""Statuses whose runs count as failed (the penalty replaces their metric); a run that flew to the
end but did not converge keeps its own metric (the RMSE says how far off it held)."""


@dataclass(frozen=True, slots=True)
class Statistic:
    kind: StatisticKind
    level: float = 0.9

    def of(self, values: np.ndarray) -> float:
        """The statistic of ``values`` (finite, at least one)."""
        if values.size == 0:
            return math.nan
        if self.kind is StatisticKind.MEAN:
            return float(values.mean())
        if self.kind is StatisticKind.MEDIAN:
            return float(np.median(values))
        if self.kind is StatisticKind.QUANTILE:
            return float(np.quantile(values, self.level))
        k = max(1, math.ceil((1.0 - self.level) * values.size - 1e-9))
        return float(np.sort(values)[-k:].mean())

    def label(self) -> str:
        if self.kind in (StatisticKind.MEAN, StatisticKind.MEDIAN):
            return self.kind.value
        tag = "p" if self.kind is StatisticKind.QUANTILE else "CVaR"
        return f"{tag}{100 * self.level:g}"


@dataclass(frozen=True, slots=True)
class Objective:
    """Minimized: the statistic of the metric over the trial's runs, failed runs at the penalty."""

    metric: str = "rmse_m"
    statistic: Statistic = Statistic(StatisticKind.CVAR, 0.9)
    failure_penalty: float = 5.0
    """The value a failed run counts as (metric units; default: the campaign's ``divergence_m``
    for a metric in m; required for the others)."""
    failed_statuses: tuple[str, ...] = FAILED_DEFAULT
    constraint_penalty: float = 1.0
    """Added to the value per unit of relative constraint violation, (value - max) / max."""


@dataclass(frozen=True, slots=True)
class Constraint:
    """``statistic(metric) <= max_value`` over the runs that flew (not failed)."""

    metric: str
    statistic: Statistic
    max_value: float

    def label(self) -> str:
        return f"{self.statistic.label()} {self.metric} <= {self.max_value:g}"


@dataclass(frozen=True, slots=True)
class TunedParam:
    """A MAVLink parameter searched over ``[lo, hi]`` (log-uniform with ``log``)."""

    name: str
    lo: float
    hi: float
    log: bool
    integer: bool
    start: float
    """Its value in the arm as configured (the preset's, or the arm's ``params``): trial 0."""


@dataclass(frozen=True, kw_only=True, slots=True)
class TuneSettings:
    trials: int = 50
    """Trials in all (the start is trial 0)."""
    sampler: SamplerKind = SamplerKind.TPE
    seed: int = 0
    """Seeds the sampler; trial n's sampler is seeded from (seed, n), so a resumed study asks what an
    uninterrupted one would have."""
    startup_trials: int = 10
    """TPE: random trials before the model takes over."""
    heldout_runs: int = 0
    """Held-out samples (0: as many as ``[campaign] runs``)."""
    heldout_seed: int = 0
    """Design and run seeds of the held-out samples (0: ``[campaign] seed`` + 1,000,003)."""

    _KEYS = ("trials", "sampler", "seed", "startup_trials", "heldout_runs", "heldout_seed", "arm", "params",
             "objective", "constraint")


@dataclass(frozen=True, kw_only=True, slots=True)
class TuneSpec:
    """A validated tuning SPEC."""

    campaign: CampaignSpec
    """The training campaign, with the arm at its start values (one arm, :data:`TUNE_ARM`)."""
    arm: ArmSpec
    settings: TuneSettings
    params: tuple[TunedParam, ...]
    objective: Objective
    constraints: tuple[Constraint, ...]
    text: str

    @property
    def name(self) -> str:
        return self.arm.name

    def start(self) -> dict[str, float]:
        return {p.name: p.start for p in self.params}

    def trial_spec(self, values: Mapping[str, float]) -> CampaignSpec:
        """The training campaign with the arm's tuned parameters at ``values``."""
        arm = with_params(self.arm, values, TUNE_ARM)
        return dataclasses.replace(self.campaign, arms=(arm,))

    def heldout_spec(self, start: Mapping[str, float], best: Mapping[str, float]) -> CampaignSpec:
        """Start and winner on the held-out samples: the same distribution, other seeds, paired."""
        s = self.settings
        runs = s.heldout_runs or self.campaign.settings.runs
        seed = s.heldout_seed or (self.campaign.settings.seed + 1_000_003) % 2**32
        settings = dataclasses.replace(self.campaign.settings, runs=runs, seed=seed, seed_pairs=())
        arms = (with_params(self.arm, start, f"{self.name}-start"), with_params(self.arm, best, self.name))
        return dataclasses.replace(self.campaign, settings=settings, arms=arms)

    def training_seeds(self) -> set[int]:
        c = self.campaign
        return {x for i in range(c.settings.runs) for x in (c.run_seed(i), c.sensor_seed(i))}


def with_params(arm: ArmSpec, values: Mapping[str, float], name: str) -> ArmSpec:
    merged = {**dict(arm.params), **{k: float(v) for k, v in values.items()}}
    return dataclasses.replace(arm, name=name, params=tuple(merged.items()))


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _int(value: Any, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(f"{where}: expected an integer in [{lo}, {hi}], got {value!r}")
    return value


def _keys(table: Any, allowed: Sequence[str], where: str) -> Mapping[str, Any]:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table")
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(extra)} (allowed: {', '.join(allowed)})")
    return table


def _statistic(table: Mapping[str, Any], where: str, default: StatisticKind) -> Statistic:
    raw = table.get("statistic", default.value)
    try:
        kind = StatisticKind(raw)
    except ValueError:
        raise ConfigError(f"{where}.statistic: {raw!r} is not one of "
                          f"{', '.join(k.value for k in StatisticKind)}") from None
    level = _number(table.get("level", 0.9), f"{where}.level")
    if not 0.0 < level < 1.0:
        raise ConfigError(f"{where}.level: {level:g} must be in (0, 1)")
    return Statistic(kind, level)


def _metric(table: Mapping[str, Any], where: str, default: str | None = None) -> str:
    metric = table.get("metric", default)
    if metric not in METRICS:
        raise ConfigError(f"{where}.metric: {metric!r} is not one of {', '.join(METRICS)}")
    return str(metric)


def _objective(table: Any, campaign: CampaignSpec) -> Objective:
    w = "tune.objective"
    t = _keys(table, ("metric", "statistic", "level", "failure_penalty", "failed_statuses",
                      "constraint_penalty"), w)
    metric = _metric(t, w, "rmse_m")
    statistic = _statistic(t, w, StatisticKind.CVAR)
    if "failure_penalty" in t:
        penalty = _number(t["failure_penalty"], f"{w}.failure_penalty")
    elif metric.endswith("_m"):
        penalty = campaign.settings.divergence_m
    else:
        raise ConfigError(f"{w}.failure_penalty: needed for {metric} (no default in its unit)")
    if penalty <= 0:
        raise ConfigError(f"{w}.failure_penalty: must be > 0")
    statuses = t.get("failed_statuses", list(FAILED_DEFAULT))
    known = [s.value for s in Status if s is not Status.OK]
    if not isinstance(statuses, list) or not all(s in known for s in statuses):
        raise ConfigError(f"{w}.failed_statuses: expected a list of {', '.join(known)}")
    cpen = _number(t.get("constraint_penalty", penalty), f"{w}.constraint_penalty")
    if cpen < 0:
        raise ConfigError(f"{w}.constraint_penalty: must be >= 0")
    return Objective(metric, statistic, penalty, tuple(statuses), cpen)


def _constraints(raw: Any) -> tuple[Constraint, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ConfigError("tune.constraint: expected [[tune.constraint]] tables")
    out = []
    for i, table in enumerate(raw):
        w = f"tune.constraint[{i}]"
        t = _keys(table, ("metric", "statistic", "level", "max"), w)
        if "max" not in t:
            raise ConfigError(f"{w}.max: missing")
        cap = _number(t["max"], f"{w}.max")
        if cap <= 0:
            raise ConfigError(f"{w}.max: must be > 0")
        out.append(Constraint(_metric(t, w), _statistic(t, w, StatisticKind.QUANTILE), cap))
    return tuple(out)


def _store_of(campaign: CampaignSpec, arm: ArmSpec) -> ParamStore:
    """The arm's autopilot config as a parameter store (the campaign's resolution of the arm)."""
    from campaign.runner import _arm_plan

    plan = _arm_plan(dataclasses.replace(campaign, arms=(arm,)), 0)
    return ParamStore(plan.autopilot, TelemetryRates())


def _params(raw: Any, campaign: CampaignSpec, arm: ArmSpec, fixed: set[str]) -> tuple[TunedParam, ...]:
    """The searched parameters, their start the arm's value (``fixed``: the names set inline in
    [tune.arm] params; one from its params_file may be tuned, from the file's value)."""
    w = "tune.params"
    if not isinstance(raw, Mapping) or not raw:
        raise ConfigError(f"{w}: at least one parameter to tune: NAME = {{ lo = ..., hi = ... }}")
    base = _store_of(campaign, arm)
    out = []
    for name, table in raw.items():
        wp = f"{w}.{name}"
        spec = SPECS.get(name)
        if spec is None:
            raise ConfigError(f"{wp}: no such MAVLink parameter (docs/parameters.md)")
        if spec.kind not in (ParamKind.FLOAT, ParamKind.INT):
            raise ConfigError(f"{wp}: a {spec.kind.name.lower()} parameter cannot be searched; set it in "
                              "[tune.arm] params")
        if name in fixed:
            raise ConfigError(f"{wp}: also fixed in [tune.arm] params (tune it or fix it)")
        t = _keys(table, ("lo", "hi", "scale"), wp)
        for key in ("lo", "hi"):
            if key not in t:
                raise ConfigError(f"{wp}.{key}: missing")
        lo, hi = _number(t["lo"], f"{wp}.lo"), _number(t["hi"], f"{wp}.hi")
        if not lo < hi:
            raise ConfigError(f"{wp}: needs lo < hi, got [{lo:g}, {hi:g}]")
        if lo < spec.min_value or hi > spec.max_value:
            raise ConfigError(f"{wp}: [{lo:g}, {hi:g}] leaves the parameter's range {spec.range_text()}")
        scale = t.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise ConfigError(f"{wp}.scale: {scale!r} is not 'linear' or 'log'")
        if scale == "log" and lo <= 0:
            raise ConfigError(f"{wp}: a log scale needs lo > 0")
        integer = spec.kind is ParamKind.INT
        if integer and (lo != int(lo) or hi != int(hi)):
            raise ConfigError(f"{wp}: an integer parameter needs whole lo and hi")
        out.append(TunedParam(name, lo, hi, scale == "log", integer, base.get(name)))
    return tuple(out)


def _check_ends(params: tuple[TunedParam, ...], campaign: CampaignSpec, arm: ArmSpec) -> None:
    """Each range end, the others at their start, as PARAM_SET would take it (cross-field rules too)."""
    base = _store_of(campaign, arm).config
    start = {p.name: p.start for p in params}
    for p in params:
        for end in (p.lo, p.hi):
            store = ParamStore(base, TelemetryRates())
            try:
                store.set_many({**start, p.name: end})
            except ParamError as exc:
                raise ConfigError(f"tune.params.{p.name}: {end:g} is refused with the other parameters at "
                                  f"their start: {exc}") from None


def _start(raw: Any, params: tuple[TunedParam, ...]) -> tuple[TunedParam, ...]:
    """The start point: the arm's values, or ``[tune] start = { NAME = value }`` (a neutral start)."""
    if raw is None:
        out = params
    else:
        t = _keys(raw, [p.name for p in params], "tune.start")
        out = tuple(dataclasses.replace(p, start=_number(t[p.name], f"tune.start.{p.name}"))
                    if p.name in t else p for p in params)
    for p in out:
        if not p.lo <= p.start <= p.hi:
            raise ConfigError(f"tune.params.{p.name}: the start {p.start:g} is outside [{p.lo:g}, {p.hi:g}] "
                              "(widen the range or set [tune] start)")
    return out


def tune_spec_from_toml(text: str, base_dir: Path, where: str = "<spec>") -> TuneSpec:
    """Parse and validate a tuning SPEC; :class:`ConfigError` names the first bad key."""
    doc = dict(parse_toml(text, where))
    if "arm" in doc:
        raise ConfigError(f"{where}: a tuning SPEC has one arm, as [tune.arm] (not [[arm]])")
    if "tune" not in doc:
        raise ConfigError(f"{where}: missing [tune] table")
    tune = _keys(doc.pop("tune"), (*TuneSettings._KEYS, "start"), "tune")
    if "arm" not in tune:
        raise ConfigError("tune.arm: missing (preset, controller, ...)")
    arm_table = dict(_keys(tune["arm"], ArmSpec._KEYS, "tune.arm"))
    arm_table.setdefault("name", str(arm_table.get("controller", "arm")))
    doc["arm"] = [arm_table]
    try:
        campaign = spec_from_doc(doc, text, base_dir, where)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace("arm[0]", "tune.arm")) from None
    arm = campaign.arms[0]
    sampler_raw = tune.get("sampler", "tpe")
    try:
        sampler = SamplerKind(sampler_raw)
    except ValueError:
        raise ConfigError(f"tune.sampler: {sampler_raw!r} is not one of "
                          f"{', '.join(k.value for k in SamplerKind)}") from None
    settings = TuneSettings(
        trials=_int(tune.get("trials", 50), "tune.trials", 1, 100_000), sampler=sampler,
        seed=_int(tune.get("seed", 0), "tune.seed", 0, 2**32 - 1),
        startup_trials=_int(tune.get("startup_trials", 10), "tune.startup_trials", 0, 100_000),
        heldout_runs=_int(tune.get("heldout_runs", 0), "tune.heldout_runs", 0, 10_000_000),
        heldout_seed=_int(tune.get("heldout_seed", 0), "tune.heldout_seed", 0, 2**32 - 1))
    inline = arm_table.get("params", {})
    fixed = set(inline) if isinstance(inline, Mapping) else set()
    params = _start(tune.get("start"), _params(tune.get("params"), campaign, arm, fixed))
    _check_ends(params, campaign, arm)
    objective = _objective(tune.get("objective", {}), campaign)
    constraints = _constraints(tune.get("constraint"))
    start_arm = with_params(arm, {p.name: p.start for p in params}, TUNE_ARM)
    spec = TuneSpec(campaign=dataclasses.replace(campaign, arms=(start_arm,)), arm=arm, settings=settings,
                    params=params, objective=objective, constraints=constraints, text=text)
    held = spec.heldout_spec(spec.start(), spec.start())
    if held.settings.seed == campaign.settings.seed:
        raise ConfigError("tune.heldout_seed: equals [campaign] seed (held-out samples must be others)")
    common = spec.training_seeds() & {x for i in range(held.settings.runs)
                                      for x in (held.run_seed(i), held.sensor_seed(i))}
    if common:
        raise ConfigError(f"tune.heldout_seed: {len(common)} run seed(s) shared with the training samples "
                          "(choose another heldout_seed)")
    return spec


def load_tune_spec(path: Path) -> TuneSpec:
    """Read and validate the tuning SPEC at ``path``."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: {exc.strerror}") from None
    return tune_spec_from_toml(text, path.resolve().parent, str(path))
