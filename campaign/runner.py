"""One campaign run: the arm's configs with the sample's factors applied, flown in process.

Pure (no I/O, no clock but the run's own wall time): a Dask worker calls :func:`run_batch`; tests
and ``campaign replay`` call :func:`flown_configs` and :func:`fly`. A run is
:func:`harness.inprocess.run_inprocess`, the autopilot core the process runs (its bit-identity with
the stack is tested in tests/test_paper_stack.py). Whatever a run does (diverge, produce NaN,
trip a failsafe, raise), it returns a row with its status and reason; nothing propagates.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from autopilot.config import AutopilotConfig
from autopilot.param_store import ParamStore
from autopilot.param_table import ParamError
from autopilot.registry import ControllerKind, EstimatorKind
from autopilot.supervisor import Failsafe, Mission
from autopilot.telemetry import TelemetryRates
from campaign.spec import CampaignSettings, CampaignSpec
from depthpilot.config import ConfigError
from depthpilot.missions import MissionItemError, decode_items
from depthpilot.thrusters import ThrusterKind
from ground.metrics import converged_since_s, rmse, thrust_effort_n2_s, total_variation_per_s
from harness.inprocess import RunRecord, run_inprocess
from harness.presets import load_preset
from sitl.config import SitlConfig
from sitl.sensor import FaultKind, SensorFault


class Status(enum.Enum):
    """How a run ended; everything but ``ok`` counts as a failure, by this reason."""

    OK = "ok"
    NOT_CONVERGED = "not_converged"
    """|error| never stays inside the convergence band to the end."""
    DIVERGED = "diverged"
    """|error| exceeded ``divergence_m`` after the transient."""
    FAILSAFE = "failsafe"
    """The autopilot raised a failsafe (sensor, depth limit)."""
    NAN = "nan"
    """The state or the thrust became non-finite."""
    ERROR = "error"
    """The run raised (a bug, or configs the factors made invalid)."""


METRICS: dict[str, str] = {
    "t_converge_s": "convergence time: from when |error| (or its windowed RMS, convergence_window_s) stays "
                    "inside the band to the end, at least convergence_hold_s (s)",
    "rmse_converged_m": "RMSE of the error after convergence (m)",
    "rmse_m": "RMSE of the error after the transient (m)",
    "max_error_m": "largest |error| after the transient (m)",
    "peak_thrust_n": "largest |thrust| commanded (N)",
    "chattering_n_s": "total variation of the thrust per second (N/s)",
    "energy_n2_s": "control effort, integral of thrust^2 dt (N^2 s)",
}
"""Per-run metrics (error = true depth - desired depth), in report order."""

OPERATION: dict[str, str] = {
    "switching_share": "share of control steps the SMC spends outside its boundary layer, |s| > phi (the "
                       "law switches: sliding mode); 0: a linear PD law on s throughout (NaN: not an SMC)",
    "adaptive_range": "largest max - min of the ASMC's adapted theta_i over the run (N/(m/s); against "
                      "k1(0) = eta + mu_1 it says whether the law adapts at all; NaN: not an ASMC)",
}
"""What the controller did in operation (per run): names an arm for what it flies, not its class."""

ROW_KEYS = ("run_id", "arm", "sample", "seed", "sensor_seed")
"""Identity columns of a result row; then the factors, :data:`METRICS`, :data:`OPERATION`, status,
reason, wall_s."""


@dataclass(frozen=True, slots=True)
class ArmPlan:
    """An arm resolved to configs: its preset with the arm's controller, estimator and params."""

    name: str
    sitl: SitlConfig
    autopilot: AutopilotConfig


@dataclass(frozen=True, slots=True)
class CampaignPlan:
    """Everything a worker needs to fly any run of the campaign (pickled once, scattered)."""

    settings: CampaignSettings
    arms: tuple[ArmPlan, ...]
    factor_names: tuple[str, ...]
    mission: Mission


@dataclass(frozen=True, slots=True)
class RunTask:
    """One run: arm index, sample index, its disturbance seed, factor values (``factor_names``
    order) and sensor seed (None: ``seed + 1``)."""

    arm: int
    sample: int
    seed: int
    values: tuple[float, ...]
    sensor_seed: int | None = None


def run_id(arm: str, sample: int) -> str:
    """The id ``campaign replay --run`` takes: ``<arm>/<sample>``."""
    return f"{arm}/{sample}"


def _arm_plan(spec: CampaignSpec, index: int) -> ArmPlan:
    arm = spec.arms[index]
    where = f"arm[{index}] ({arm.name})"
    try:
        preset = load_preset(arm.preset, arm.vehicle, arm.model_vehicle)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    # A campaign is a noisy scenario: the preset's noisy-scenario noise and estimator, z(0) = 0;
    # factors override the noise, arms the estimator.
    sc = preset.scenarios
    sitl = dataclasses.replace(preset.sitl, initial_depth_m=0.0,
                               sensor=dataclasses.replace(preset.sitl.sensor, noise_depth_m=sc.noise_m))
    est = EstimatorKind(arm.estimator) if arm.estimator is not None else sc.noisy_estimator
    ap = dataclasses.replace(preset.autopilot, controller=ControllerKind(arm.controller),
                estimator=dataclasses.replace(preset.autopilot.estimator, kind=est))
    if arm.params:
        store = ParamStore(ap, TelemetryRates())
        try:
            store.set_many(dict(arm.params))
        except ParamError as exc:
            raise ConfigError(f"{where}.params: {exc}") from None
        ap = store.config
    return ArmPlan(arm.name, sitl, ap)


def _mission(spec: CampaignSpec) -> Mission:
    path = spec.mission_path
    if path is None:
        return Mission.paper(spec.settings.duration_s)
    from ground.mission_files import MissionFileError, load_mission_file

    try:
        items = load_mission_file(path)
        return Mission.from_legs(decode_items(items, math.inf))
    except (MissionFileError, MissionItemError) as exc:
        raise ConfigError(f"campaign.mission: {exc}") from None


def make_plan(spec: CampaignSpec) -> CampaignPlan:
    """Resolve arms and mission; :class:`ConfigError` for a bad arm param or mission file. Each
    arm is also flown for one step with every factor at its lower and at its upper bound, so a
    range or a parameter that makes an invalid run is refused here, not in every worker."""
    plan = CampaignPlan(spec.settings, tuple(_arm_plan(spec, i) for i in range(len(spec.arms))),
                        tuple(f.name for f in spec.factors), _mission(spec))
    for arm in plan.arms:
        for corner in ((f.lo for f in spec.factors), (f.hi for f in spec.factors)):
            try:
                sitl, ap, _ = flown_configs(arm, plan.factor_names, tuple(corner), 0)
                run_inprocess(sitl, ap, plan.mission, 0.0)
            except Exception as exc:  # whatever a run would raise, said once with the arm's name
                raise ConfigError(f"arm {arm.name}: factors at their bounds or params give an invalid run: "
                                  f"{exc}") from None
    return plan


def tasks_of(spec: CampaignSpec) -> list[RunTask]:
    """Every run, sample-major (all arms of sample 0, then sample 1...): partial results are paired."""
    samples = spec.samples()
    out: list[RunTask] = []
    for i in range(spec.settings.runs):
        seed, values = spec.run_seed(i), tuple(float(v) for v in samples[i])
        out.extend(RunTask(a, i, seed, values, spec.sensor_seed(i)) for a in range(len(spec.arms)))
    return out


def flown_configs(arm: ArmPlan, names: Sequence[str], values: Sequence[float], seed: int,
                  sensor_seed: int | None = None) -> tuple[SitlConfig, AutopilotConfig, dict[str, float]]:
    """The SITL and autopilot configs of one run, and each factor's value as flown.

    The flown value differs from the sampled one where the simulator quantizes: the sensor rate
    snaps to ``physics_rate / n`` (at most the control rate), the delay to whole sample periods.
    Seeds: disturbance = ``seed``, sensor = ``sensor_seed``, by default ``seed + 1`` (as the SITL's
    ``--seed``).
    """
    f = dict(zip(names, values, strict=True))
    s, ap = arm.sitl, arm.autopilot
    plant, dist, thr, sen = s.plant, s.disturbance, s.thruster, s.sensor
    model, gov = ap.model, ap.governor
    # Scales apply to the arm's vehicle, whichever it is: inertia rigid and added, damping both terms.
    mass_scale, drag_scale = f.get("mass_scale", 1.0), f.get("drag_scale", 1.0)
    payload_kg = f.get("payload_kg", 0.0)
    buoyancy_n = (f.get("buoyancy_n", plant.net_buoyancy_n) + f.get("buoyancy_offset_n", 0.0)
                  - payload_kg * plant.gravity_m_s2)
    plant = dataclasses.replace(
        plant, mass_kg=plant.mass_kg * mass_scale + payload_kg,
        added_mass_kg=plant.added_mass_kg * mass_scale,
        drag_kg_m=plant.drag_kg_m * drag_scale, linear_drag_kg_s=plant.linear_drag_kg_s * drag_scale,
        net_buoyancy_n=buoyancy_n,
        mass_variation=f.get("mass_variation", plant.mass_variation),
        mass_variation_freq_hz=f.get("mass_variation_freq_hz", plant.mass_variation_freq_hz),
        drag_variation=f.get("drag_variation", plant.drag_variation),
        drag_variation_freq_hz=f.get("drag_variation_freq_hz", plant.drag_variation_freq_hz))
    dist = dataclasses.replace(dist, amplitude_n=f.get("disturbance_n", dist.amplitude_n),
                               hold_s=f.get("disturbance_hold_s", dist.hold_s), seed=seed,
                               slow_sigma_n=f.get("current_sigma_n", dist.slow_sigma_n),
                               slow_time_constant_s=f.get("current_time_constant_s", dist.slow_time_constant_s))
    env = s.environment
    if "waves_hs_m" in f or "waves_tp_s" in f:
        wp = env.waves
        waves = dataclasses.replace(wp, significant_height_m=f.get("waves_hs_m", wp.significant_height_m),
                                    peak_period_s=f.get("waves_tp_s", wp.peak_period_s), seed=seed)
        env = dataclasses.replace(env, waves=waves)
    pa_per_m = s.environment.pa_per_m
    rate_hz, control_hz = sen.rate_hz, ap.control_rate_hz
    if "sensor_rate_hz" in f:
        # In lockstep the autopilot steps once per HIL_SENSOR: the sample rate is the control rate
        # (the stack and this path then fly the same steps; --stack replays check it).
        rate_hz = plant.physics_rate_hz / max(1, round(plant.physics_rate_hz / f["sensor_rate_hz"]))
        control_hz = rate_hz
    delay_s = round(f.get("sensor_delay_s", sen.delay_s) * rate_hz) / rate_hz
    faults = sen.faults
    spike_rate = f.get("spike_rate", 0.0)
    if spike_rate > 0.0:
        faults = (*faults, SensorFault(kind=FaultKind.SPIKES, start_s=0.0, spike_probability=spike_rate,
                                       spike_pa=f.get("spike_m", 0.5) * pa_per_m))
    sen = dataclasses.replace(
        sen, rate_hz=rate_hz, noise_depth_m=f.get("noise_m", sen.noise_depth_m), delay_s=delay_s,
        bias_drift_pa_sqrt_s=f.get("bias_drift_m_sqrt_s", sen.bias_drift_pa_sqrt_s / pa_per_m) * pa_per_m,
        dropout_probability=f.get("dropout_rate", sen.dropout_probability), faults=faults,
        seed=seed + 1 if sensor_seed is None else sensor_seed)
    curve = thr.kind is ThrusterKind.CURVE
    if "thrust_limit_n" in f:
        if curve:
            raise ConfigError("factor thrust_limit_n: the vehicle's thrusters are a curve (their limits come "
                              "from the table and the supply voltage): vary supply_v instead")
        full = f["thrust_limit_n"]
        thr = dataclasses.replace(thr, max_thrust_n=full)
        clamp = min(model.thrust_limit_n, full)
        if gov.enabled:  # the plan's share of the clamp is kept
            gov = dataclasses.replace(gov, thrust_budget_n=gov.thrust_budget_n * clamp / model.thrust_limit_n)
        model = dataclasses.replace(model, full_thrust_n=full, thrust_limit_n=clamp)
    if "supply_v" in f:
        if not curve:
            raise ConfigError("factor supply_v: the vehicle's thrusters are linear (no supply voltage): "
                              "vary thrust_limit_n instead")
        thr = dataclasses.replace(thr, supply_v=f["supply_v"])
    thr = dataclasses.replace(thr, time_constant_s=f.get("thruster_lag_s", thr.time_constant_s),
                              rate_limit_n_s=f.get("thruster_slew_n_s", thr.rate_limit_n_s))
    sitl = dataclasses.replace(s, plant=plant, disturbance=dist, thruster=thr, sensor=sen, environment=env,
                               initial_depth_m=f.get("initial_depth_m", s.initial_depth_m),
                               initial_heave_rate_m_s=f.get("initial_rate_m_s", s.initial_heave_rate_m_s))
    ap = dataclasses.replace(ap, model=model, governor=gov, control_rate_hz=control_hz)
    flown = dict(f)
    if "sensor_rate_hz" in f:
        flown["sensor_rate_hz"] = rate_hz
    if "sensor_delay_s" in f:
        flown["sensor_delay_s"] = delay_s
    return sitl, ap, flown


def metrics(record: RunRecord, settings: CampaignSettings) -> dict[str, float]:
    """The :data:`METRICS` of one run (error against ground truth)."""
    t, err, u = record.time_s, record.error_m, record.thrust_n
    t_conv = converged_since_s(t, err, settings.convergence_band_m, settings.convergence_window_s)
    if t_conv > t[-1] - settings.convergence_hold_s:
        t_conv = math.nan  # inside the band only for the last moments: not converged
    after = t >= settings.transient_s
    converged = t >= t_conv if math.isfinite(t_conv) else np.zeros(t.size, dtype=bool)
    abs_after = np.abs(err[after])
    return {
        "t_converge_s": t_conv,
        "rmse_converged_m": rmse(err[converged]) if converged.any() else math.nan,
        "rmse_m": rmse(err[after]),
        "max_error_m": float(abs_after.max()) if abs_after.size else math.nan,
        "peak_thrust_n": float(np.abs(u).max()),
        "chattering_n_s": total_variation_per_s(t, u),
        "energy_n2_s": thrust_effort_n2_s(t, u),
    }


def operation(record: RunRecord) -> dict[str, float]:
    """The :data:`OPERATION` values of one run, from the controller's internals by role."""
    boundary = record.internals_with_role("boundary")
    adaptive = record.internals_with_role("adaptive")
    out = dict.fromkeys(OPERATION, math.nan)
    if boundary:
        b = next(iter(boundary.values()))
        b = b[np.isfinite(b)]
        out["switching_share"] = float(np.mean(np.abs(b) > 1.0)) if b.size else math.nan
    if adaptive:
        ranges = [float(np.nanmax(v) - np.nanmin(v)) for v in adaptive.values() if np.isfinite(v).any()]
        out["adaptive_range"] = max(ranges) if ranges else math.nan
    return out


def classify(record: RunRecord, values: Mapping[str, float], settings: CampaignSettings) -> tuple[Status, str]:
    """Status and a one-line reason, worst first: nan, failsafe, diverged, not converged."""
    t = record.time_s
    finite = np.isfinite(record.depth_true_m) & np.isfinite(record.thrust_n)
    if not finite.all():
        return Status.NAN, f"non-finite state or thrust from t = {t[np.argmin(finite)]:.2f} s"
    flags = np.asarray(record.failsafe, dtype=np.int64)
    if flags.any():
        first = int(np.argmax(flags != 0))
        raised = int(np.bitwise_or.reduce(flags))
        names = [str(f.name).lower() for f in Failsafe if f.value and raised & f.value]
        return Status.FAILSAFE, f"failsafe {'+'.join(names)} at t = {t[first]:.2f} s"
    after = t >= settings.transient_s
    big = after & (np.abs(record.error_m) > settings.divergence_m)
    if big.any():
        k = int(np.argmax(big))
        return Status.DIVERGED, (f"|error| {abs(record.error_m[k]):.4g} m > {settings.divergence_m:g} m "
                                 f"at t = {t[k]:.2f} s")
    if not math.isfinite(values["t_converge_s"]):
        what = (f"the error's {settings.convergence_window_s:g} s RMS" if settings.convergence_window_s
                else "|error|")
        return Status.NOT_CONVERGED, f"{what} not inside {settings.convergence_band_m:g} m at the end"
    return Status.OK, ""


def fly(plan: CampaignPlan, task: RunTask, *, on_step: Callable[..., None] | None = None
        ) -> tuple[RunRecord, SitlConfig, AutopilotConfig, dict[str, float]]:
    """Fly one run in process: its record, configs and factor values as flown."""
    arm = plan.arms[task.arm]
    sitl, ap, flown = flown_configs(arm, plan.factor_names, task.values, task.seed, task.sensor_seed)
    record = run_inprocess(sitl, ap, plan.mission, plan.settings.duration_s, on_step=on_step)
    return record, sitl, ap, flown


def run_one(plan: CampaignPlan, task: RunTask) -> dict[str, Any]:
    """The result row of one run; never raises."""
    arm = plan.arms[task.arm]
    row: dict[str, Any] = {"run_id": run_id(arm.name, task.sample), "arm": arm.name, "sample": task.sample,
                           "seed": task.seed,
                           "sensor_seed": task.seed + 1 if task.sensor_seed is None else task.sensor_seed}
    row.update(dict.fromkeys(plan.factor_names, math.nan))
    row.update(zip(plan.factor_names, task.values, strict=False))  # a malformed task fails below
    row.update(dict.fromkeys(METRICS, math.nan))
    row.update(dict.fromkeys(OPERATION, math.nan))
    t0 = time.perf_counter()
    try:
        record, _, _, flown = fly(plan, task)
        row.update(flown)
        with np.errstate(all="ignore"):
            values = metrics(record, plan.settings)
            row.update(values)
            row.update(operation(record))
            status, reason = classify(record, values, plan.settings)
    except Exception as exc:  # a run never stops the campaign: recorded, with where it raised
        where = traceback.extract_tb(exc.__traceback__)[-1]
        status = Status.ERROR
        reason = f"{type(exc).__name__}: {exc} ({where.filename.rsplit('/', 1)[-1]}:{where.lineno})"
    row["status"] = status.value
    row["reason"] = reason[:300]
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_batch(plan: CampaignPlan, tasks: Sequence[RunTask]) -> list[dict[str, Any]]:
    """Rows of several runs (one Dask task: scheduling overhead is paid once per batch)."""
    return [run_one(plan, task) for task in tasks]
