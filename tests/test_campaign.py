"""Campaigns (issue 12): SPEC validation, sampling, every factor read back from the flown run's
ground truth, statuses, statistics against references, Dask (local cluster and a separately
started scheduler and workers), determinism, resume after Ctrl-C and a killed worker, report, replay.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy import stats

from campaign.engine import EngineOptions, run_campaign
from campaign.report import write_report
from campaign.runner import (
    METRICS,
    RunTask,
    Status,
    classify,
    flown_configs,
    fly,
    make_plan,
    metrics,
    run_one,
    tasks_of,
)
from campaign.spec import FACTORS, Sampler, sample_unit, spec_from_toml
from campaign.stats import (
    bootstrap_median_ci,
    logrank_p,
    mcnemar_p,
    paired,
    rank_sensitivity,
    spearman,
    survival,
)
from campaign.store import PARTS, RUNS, columns
from depthpilot.config import ConfigError
from harness.inprocess import RunRecord
from harness.stack import free_tcp_port
from tests.conftest import kill_processes, live_descendants

BIN = Path(sys.executable).parent

SMALL = """
[campaign]
runs = 4
seed = 3
sampler = "lhs"
duration_s = 6
transient_s = 2
worst_runs = 1

[[arm]]
name = "pid"
preset = "paper"
controller = "pid"

[[arm]]
name = "tuned"
preset = "tuned"
controller = "asmc"
params = { ASMC_LAMBDA = 1.1 }

[factors]
mass_scale = [0.8, 1.2]
noise_m = [0.01, 0.03]
initial_depth_m = [-0.3, 0.3]
disturbance_n = 2.0
"""


def _spec(text: str = SMALL, base: Path | None = None):  # type: ignore[no-untyped-def]
    return spec_from_toml(text, base or Path("."))


def _rows(out: Path) -> list[dict[str, object]]:
    table = pq.read_table(out / RUNS)
    rows = table.to_pylist()
    for r in rows:
        r.pop("wall_s")
    return rows


def _same_rows(a: list[dict[str, object]], b: list[dict[str, object]]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for k in x:
            vx, vy = x[k], y[k]
            if isinstance(vx, float) and math.isnan(vx):
                assert isinstance(vy, float) and math.isnan(vy), (k, x["run_id"])
            else:
                assert vx == vy, (k, x["run_id"], vx, vy)


# -- SPEC validation ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("change", "named"), [
    (("runs = 4", "runs = 4\nbogus = 1"), "campaign: unknown key(s) bogus"),
    (("runs = 4", "runs = 0"), "campaign.runs"),
    (('sampler = "lhs"', 'sampler = "halton"'), "campaign.sampler"),
    (("duration_s = 6", "duration_s = -1"), "campaign.duration_s"),
    (("transient_s = 2", "transient_s = 9"), "campaign.transient_s"),
    (('controller = "pid"', 'controller = "lqr"'), "arm[0].controller"),
    (('preset = "paper"', 'preset = "fast"'), "arm[0].preset"),
    (('name = "tuned"', 'name = "pid"'), "arm.name: duplicate pid"),
    (('name = "pid"\n', 'name = "pid"\ncolour = "red"\n'), "arm[0]: unknown key(s) colour"),
    (("mass_scale = [0.8, 1.2]", "mass_scale = [1.2, 0.8]"), "factors.mass_scale"),
    (("mass_scale = [0.8, 1.2]", "mass_scale = [0.8, 20.0]"), "factors.mass_scale[1]"),
    (("noise_m = [0.01, 0.03]", "noise_m = [0.01, 0.03, 0.05]"), "factors.noise_m"),
    (("disturbance_n = 2.0", "disturbance = 2.0"), "factors.disturbance: unknown factor"),
    (("disturbance_n = 2.0", 'disturbance_n = "big"'), "factors.disturbance_n"),
    (('mission = "paper"', 'mission = "nowhere.toml"'), "campaign.mission"),
    (("runs = 4", "runs = 4\nseed_pairs = [[1, 0], [2, 3]]"), "campaign.seed_pairs: 2 pairs for 4 runs"),
    (("runs = 4", "runs = 4\nseed_pairs = [[1, 0], [2], [3, 4], [5, 6]]"), "campaign.seed_pairs: expected"),
    (("runs = 4", "runs = 4\nseed_pairs = [[1, 0], [2, -3], [3, 4], [5, 6]]"), "campaign.seed_pairs[1][1]"),
])
def test_spec_refuses_bad_keys_and_ranges_naming_the_key(change: tuple[str, str], named: str) -> None:
    text = SMALL.replace("duration_s = 6", 'duration_s = 6\nmission = "paper"')
    assert change[0] in text
    with pytest.raises(ConfigError) as err:
        _spec(text.replace(change[0], change[1], 1))
    assert named in str(err.value)


@pytest.mark.parametrize(("params", "named"), [
    ("{ NO_SUCH = 1.0 }", "arm[1] (tuned).params"),
    ("{ ASMC_LAMBDA = -3.0 }", "arm[1] (tuned).params"),
])
def test_arm_params_are_validated_as_a_param_set_before_anything_runs(params: str, named: str) -> None:
    spec = _spec(SMALL.replace("{ ASMC_LAMBDA = 1.1 }", params))
    with pytest.raises(ConfigError) as err:
        make_plan(spec)
    assert named in str(err.value)


def test_arm_params_reach_the_flown_config() -> None:
    plan = make_plan(_spec())
    assert plan.arms[1].autopilot.asmc.lambda_per_s == pytest.approx(1.1, rel=1e-6)
    assert plan.arms[0].autopilot.controller.value == "pid"


def test_a_factor_range_that_makes_an_invalid_config_is_refused_up_front() -> None:
    # thrust_limit_n below the tuned governor's budget is fine (the budget scales); a mass
    # variation at its bound is refused by the factor's own range.
    with pytest.raises(ConfigError, match=r"factors\.mass_variation"):
        _spec(SMALL.replace("disturbance_n = 2.0", "mass_variation = [0.5, 1.0]"))


# -- sampling ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("sampler", list(Sampler))
def test_samples_fill_the_ranges_deterministically(sampler: Sampler) -> None:
    text = SMALL.replace('sampler = "lhs"', f'sampler = "{sampler.value}"').replace("runs = 4", "runs = 64")
    a, b = _spec(text).samples(), _spec(text).samples()
    assert np.array_equal(a, b)
    names = [f.name for f in _spec(text).factors]
    m = a[:, names.index("mass_scale")]
    assert m.min() >= 0.8 and m.max() <= 1.2 and np.ptp(m) > 0.3
    assert np.all(a[:, names.index("disturbance_n")] == 2.0)
    if sampler is Sampler.LHS:  # one sample per stratum of every sampled factor
        for name, lo, width in (("mass_scale", 0.8, 0.4), ("noise_m", 0.01, 0.02)):
            strata = np.floor((a[:, names.index(name)] - lo) / (width / 64)).astype(int)
            assert sorted(strata) == list(range(64)), name
    if sampler is Sampler.SOBOL:
        full = sample_unit(sampler, 64, 3, 3)
        assert stats.qmc.discrepancy(full) < stats.qmc.discrepancy(np.random.default_rng(0).random((64, 3)))


def test_every_arm_flies_the_same_samples_and_seeds() -> None:
    spec = _spec()
    tasks = tasks_of(spec)
    assert len(tasks) == 8
    for i in range(4):
        pair = [t for t in tasks if t.sample == i]
        assert [t.arm for t in pair] == [0, 1]
        assert pair[0].seed == pair[1].seed and pair[0].values == pair[1].values
    assert len({t.seed for t in tasks}) == 4
    assert all(t.sensor_seed == t.seed + 1 for t in tasks)  # as depthpilot-sitl --seed


def test_explicit_seed_pairs_are_flown_as_given_and_stored() -> None:
    """``seed_pairs``: each sample's [sensor, disturbance] seeds, in every arm (e.g. re-flying the
    seeds a controller was tuned on); the factor design still comes from ``seed``."""
    pairs = [[1, 0], [2, 3], [7, 11], [42, 5]]
    spec = _spec(SMALL.replace("runs = 4", f"runs = 4\nseed_pairs = {pairs}"))
    tasks = tasks_of(spec)
    assert [[t.sensor_seed, t.seed] for t in tasks if t.arm == 1] == pairs
    assert np.array_equal(spec.samples(), _spec().samples())
    plan = make_plan(spec)
    task = tasks[2]
    sitl, _, _ = flown_configs(plan.arms[0], plan.factor_names, task.values, task.seed, task.sensor_seed)
    assert (sitl.sensor.seed, sitl.disturbance.seed) == (2, 3)
    row = run_one(plan, tasks[2])
    assert (row["sensor_seed"], row["seed"]) == (2, 3)


# -- every factor reaches the plant, sensor or thruster (read back from the run) --------------------

def _fly_fixed(factors: dict[str, float], duration_s: float = 20.0, preset: str = "paper",
               controller: str = "pid"):  # type: ignore[no-untyped-def]
    lines = "\n".join(f"{k} = {v!r}" for k, v in factors.items())
    text = (f"[campaign]\nruns = 1\nduration_s = {duration_s}\ntransient_s = 5\n\n[[arm]]\nname = \"a\"\n"
            f"preset = \"{preset}\"\ncontroller = \"{controller}\"\n\n[factors]\n{lines}\n")
    spec = _spec(text)
    plan = make_plan(spec)
    task = tasks_of(spec)[0]
    return fly(plan, task)


def _applied_thrust_n(record, sitl):  # type: ignore[no-untyped-def]
    """Force balance of eq. (1) on the ground truth at each control instant: the thrust the plant
    felt over the last physics tick, u = m a + c w|w| + d + b."""
    p = sitl.plant
    t, w, a = record.time_s, record.rate_true_m_s, record.accel_true_m_s2
    m = p.mass_kg * (1 + p.mass_variation * np.sin(2 * np.pi * p.mass_variation_freq_hz * t))
    c = p.drag_kg_m * (1 + p.drag_variation * np.sin(2 * np.pi * p.drag_variation_freq_hz * t))
    return m * a + c * w * np.abs(w) + record.disturbance_n + p.net_buoyancy_n


TESTED: set[str] = set()


def _tested(*names: str) -> None:
    TESTED.update(names)


def test_plant_factors_read_back_by_regression_on_the_ground_truth() -> None:
    f = {"mass_scale": 1.2, "drag_scale": 0.8, "buoyancy_n": 3.0, "mass_variation": 0.2,
         "mass_variation_freq_hz": 0.3, "drag_variation": 0.15, "drag_variation_freq_hz": 0.2,
         "disturbance_n": 2.0, "noise_m": 0.0}
    record, *_ = _fly_fixed(f)
    t, w, a = record.time_s[1:], record.rate_true_m_s[1:], record.accel_true_m_s2[1:]
    u_prev = record.thrust_n[:-1]  # the command held over the period that ends at t
    d = record.disturbance_n[1:]

    def fit(fm: float, fc: float) -> tuple[np.ndarray, float]:
        x = np.column_stack([a, a * np.sin(2 * np.pi * fm * t), w * np.abs(w),
                             w * np.abs(w) * np.sin(2 * np.pi * fc * t), np.ones_like(t)])
        coef, *_ = np.linalg.lstsq(x, u_prev - d, rcond=None)
        return coef, float(np.sqrt(np.mean((x @ coef - (u_prev - d)) ** 2)))

    coef, resid = fit(0.3, 0.2)
    m0, m_amp, c0, c_amp, b = coef  # u - d = m a + c w|w| + b (eq. (1) with buoyancy)
    assert m0 == pytest.approx(55.0 * 1.2, rel=1e-6)
    assert m_amp / m0 == pytest.approx(0.2, rel=1e-5)
    assert c0 == pytest.approx(250.0 * 0.8, rel=1e-5)
    assert c_amp / c0 == pytest.approx(0.15, rel=1e-4)
    assert b == pytest.approx(3.0, rel=1e-5)
    assert resid < 1e-6
    assert fit(0.33, 0.2)[1] > 100 * resid and fit(0.3, 0.22)[1] > 100 * resid  # the frequencies flown
    # The disturbance: bounded by the factor, close to it, in the force balance (resid above).
    assert 1.9 < np.max(np.abs(record.disturbance_n)) <= 2.0
    _tested("mass_scale", "drag_scale", "buoyancy_n", "mass_variation", "mass_variation_freq_hz",
            "drag_variation", "drag_variation_freq_hz", "disturbance_n")


def test_disturbance_hold_read_back() -> None:
    record, sitl, _, _ = _fly_fixed({"disturbance_n": 2.0, "disturbance_hold_s": 0.5, "noise_m": 0.0})
    d, t = record.disturbance_n, record.time_s
    on = (t > sitl.disturbance.start_s + 0.02) & (t < sitl.disturbance.stop_s - 0.02)
    changes = t[1:][on[1:] & (np.diff(d) != 0)]
    assert changes.size > 5
    phase = (changes - sitl.disturbance.start_s) / 0.5
    assert np.allclose(phase, np.round(phase), atol=0.011 / 0.5)
    _tested("disturbance_hold_s")


def test_thrust_limit_read_back_from_the_force_balance() -> None:
    record, sitl, ap, _ = _fly_fixed({"thrust_limit_n": 20.0, "initial_depth_m": -1.0, "noise_m": 0.0})
    u = _applied_thrust_n(record, sitl)[1:]
    assert np.max(np.abs(u)) <= 20.0 + 1e-6
    assert np.max(np.abs(u)) > 19.99  # it saturates: the limit is what the plant got
    assert ap.model.full_thrust_n == 20.0 and ap.model.thrust_limit_n == 20.0
    assert np.allclose(u, record.thrust_n[:-1], atol=1e-4)  # the command's full scale matches the thruster
    _tested("thrust_limit_n", "initial_depth_m")
    assert record.depth_true_m[0] == -1.0


def test_thruster_lag_and_slew_read_back() -> None:
    tau = 0.3
    record, sitl, _, _ = _fly_fixed({"thruster_lag_s": tau, "noise_m": 0.0, "initial_depth_m": -0.5})
    u = _applied_thrust_n(record, sitl)
    cmd = record.thrust_n
    k = math.exp(-0.01 / tau)
    predicted = cmd[:-1] + (u[:-1] - cmd[:-1]) * k  # exact discretization, 10 ticks of 1 ms
    assert np.allclose(u[1:], predicted, atol=1e-5)
    assert not np.allclose(u[1:], cmd[:-1], atol=1e-2)
    slew = 20.0
    record, sitl, _, _ = _fly_fixed({"thruster_slew_n_s": slew, "noise_m": 0.0, "initial_depth_m": -0.5})
    du = np.diff(_applied_thrust_n(record, sitl))
    assert np.max(np.abs(du)) <= slew * 0.01 + 1e-6
    assert np.max(np.abs(du)) > 0.999 * slew * 0.01
    _tested("thruster_lag_s", "thruster_slew_n_s")


def test_initial_rate_read_back() -> None:
    record, *_ = _fly_fixed({"initial_rate_m_s": 0.2, "noise_m": 0.0}, duration_s=6.0)
    assert record.rate_true_m_s[0] == 0.2
    _tested("initial_rate_m_s")


def _sensor_error(factors: dict[str, float]) -> tuple[np.ndarray, RunRecord, dict[str, float]]:
    record, _, _, flown = _fly_fixed(factors)
    return record.depth_measured_m - record.depth_true_m, record, flown


def test_sensor_noise_read_back() -> None:
    err, _, _ = _sensor_error({"noise_m": 0.04})
    assert np.nanstd(err) == pytest.approx(0.04, rel=0.05)
    _tested("noise_m")


def test_sensor_delay_read_back() -> None:
    _, record, flown = _sensor_error({"noise_m": 0.0, "sensor_delay_s": 0.05, "initial_depth_m": 0.5})
    z, y = record.depth_true_m, record.depth_measured_m
    lags = {lag: float(np.nanmax(np.abs(y[lag:] - z[:z.size - lag]))) for lag in range(0, 10)}
    assert min(lags, key=lags.__getitem__) == 5
    assert lags[5] < 1e-5
    assert flown["sensor_delay_s"] == 0.05
    _tested("sensor_delay_s")


def test_sensor_rate_read_back_and_snapped() -> None:
    # In lockstep the autopilot steps once per sample, so the sensor rate is also the control rate.
    record, _, ap, flown = _fly_fixed({"noise_m": 0.0, "sensor_rate_hz": 25.0})
    assert np.isfinite(record.depth_measured_m).all()
    assert np.allclose(np.diff(record.time_s), 0.04)
    assert flown["sensor_rate_hz"] == 25.0 and ap.control_rate_hz == 25.0
    _, _, _, flown = _fly_fixed({"noise_m": 0.0, "sensor_rate_hz": 30.0}, duration_s=6.0)
    assert flown["sensor_rate_hz"] == pytest.approx(1000.0 / 33)
    record, _, _, flown = _fly_fixed({"noise_m": 0.0, "sensor_rate_hz": 400.0}, duration_s=6.0)
    assert flown["sensor_rate_hz"] == 500.0 and np.allclose(np.diff(record.time_s), 0.002)
    _tested("sensor_rate_hz")


def test_sensor_bias_drift_read_back() -> None:
    err, _, _ = _sensor_error({"noise_m": 0.0, "bias_drift_m_sqrt_s": 0.01})
    steps = np.diff(err[np.isfinite(err)])
    assert np.std(steps) == pytest.approx(0.01 * math.sqrt(0.01), rel=0.06)
    _tested("bias_drift_m_sqrt_s")


def test_sensor_spikes_read_back() -> None:
    err, _, _ = _sensor_error({"noise_m": 0.0, "spike_rate": 0.1, "spike_m": 0.3})
    big = np.abs(err[np.isfinite(err)]) > 0.1
    assert big.mean() == pytest.approx(0.1, abs=0.015)
    assert np.allclose(np.abs(err[np.isfinite(err)][big]), 0.3, atol=1e-4)
    _tested("spike_rate", "spike_m")


def test_sensor_dropouts_read_back() -> None:
    _, record, _ = _sensor_error({"noise_m": 0.0, "dropout_rate": 0.3})
    assert np.isnan(record.depth_measured_m).mean() == pytest.approx(0.3, abs=0.025)
    _tested("dropout_rate")


def _fly_vehicle(factors: dict[str, float], mission: str, tmp_path: Path, duration_s: float = 60.0,
                 controller: str = "pid", preset: str = "bluerov2"):  # type: ignore[no-untyped-def]
    """One run of ``preset`` on the BlueROV2 (the preset's vehicle) over a mission file."""
    (tmp_path / "m.toml").write_text(mission)
    lines = "\n".join(f"{k} = {v!r}" for k, v in factors.items())
    text = (f"[campaign]\nruns = 1\nduration_s = {duration_s}\ntransient_s = 5\nmission = \"m.toml\"\n\n"
            f"[[arm]]\nname = \"a\"\npreset = \"{preset}\"\ncontroller = \"{controller}\"\n"
            f"vehicle = \"bluerov2\"\n\n[factors]\n{lines}\n")
    spec = _spec(text, tmp_path)
    return fly(make_plan(spec), tasks_of(spec)[0])


DEEP = ('[mission]\n[[mission.item]]\nkind = "waypoint"\ndepth_m = 6.0\nhold_s = 5.0\n'
        '[[mission.item]]\nkind = "waypoint"\ndepth_m = 3.0\nhold_s = 5.0\n'
        '[[mission.item]]\nkind = "waypoint"\ndepth_m = 7.0\nhold_s = 5.0\n')


def test_vehicle_factors_read_back_from_the_v1_force_balance(tmp_path: Path) -> None:
    # On the BlueROV2, fully submerged (s = 1): u - d = (m + m_a) a + c w|w| + d_l w + b, by least
    # squares on the ground truth; the thrust is the curve's at the plant's supply voltage (no lag).
    f = {"payload_kg": 1.5, "buoyancy_offset_n": -0.7, "mass_scale": 1.1, "drag_scale": 0.9, "noise_m": 0.0,
         "thruster_lag_s": 0.0, "disturbance_n": 0.0, "initial_depth_m": 3.0, "supply_v": 13.0}
    record, sitl, ap, _ = _fly_vehicle(f, DEEP, tmp_path)
    deep = record.depth_true_m[1:] > 0.254
    t, w, a = record.time_s[1:], record.rate_true_m_s[1:], record.accel_true_m_s2[1:]
    u = record.thrust_n[:-1] - record.disturbance_n[1:]
    x = np.column_stack([a, w * np.abs(w), w, np.ones_like(t)])[deep]
    coef, *_ = np.linalg.lstsq(x, u[deep], rcond=None)
    assert float(np.sqrt(np.mean((x @ coef - u[deep]) ** 2))) < 1e-6
    inertia, quad, lin, b = coef
    assert inertia == pytest.approx(11.5 * 1.1 + 1.5 + 18.68 * 1.1, rel=1e-6)
    assert quad == pytest.approx(190.0 * 0.9, rel=1e-5) and lin == pytest.approx(33.0 * 0.9, rel=1e-5)
    g = sitl.plant.gravity_m_s2
    assert b == pytest.approx(5.181588693750005 - 0.7 - 1.5 * g, rel=1e-6)  # sea water; the payload's weight
    # The factors change the plant, never the autopilot's model (a mismatch): 14.8 V, 30.18 kg.
    assert ap.model.supply_v == 14.8 and ap.model.mass_kg == pytest.approx(30.18)
    assert sitl.thruster.supply_v == 13.0
    _tested("payload_kg", "buoyancy_offset_n")


def test_supply_voltage_read_back_from_the_thrust_of_each_command(tmp_path: Path) -> None:
    from autopilot.control.ardusub import THROTTLE_FILTERED
    from depthpilot.thrusters import CurveThrust, load_table
    from depthpilot.wire import float32

    for volts in (12.0, 16.8):
        # ArduSub's output is the motor command itself (its filtered throttle, an internal): the plant's
        # force for it is the T200 sheet at the factor's voltage, not the model's 14.8 V.
        record, *_ = _fly_vehicle({"supply_v": volts, "noise_m": 0.0, "initial_depth_m": 2.0}, DEEP, tmp_path,
                                  duration_s=20.0, controller="ardusub")
        command = -2.0 * (record.internals[THROTTLE_FILTERED] - 0.5)
        flying = np.isfinite(command)
        table = load_table("t200-2019")
        curve, model = CurveThrust(table, volts, count=2), CurveThrust(table, 14.8, count=2)

        want = np.array([curve.thrust_n(float32(float(c))) for c in command[flying]])
        assert np.allclose(record.thrust_n[flying], want, rtol=1e-12, atol=1e-12)
        assert np.max(np.abs(want - [model.thrust_n(float(c)) for c in command[flying]])) > 1.0
    _tested("supply_v")


def test_a_factor_that_does_not_fit_the_vehicles_thrusters_is_refused_up_front(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="thrust_limit_n: the vehicle's thrusters are a curve"):
        _fly_vehicle({"thrust_limit_n": 50.0}, DEEP, tmp_path)
    with pytest.raises(ConfigError, match="supply_v: the vehicle's thrusters are linear"):
        _fly_fixed({"supply_v": 14.0})


def test_waves_read_back_from_the_pressure_sensor(tmp_path: Path) -> None:
    from sitl.environment import WaveField, WaveParams

    hold = '[mission]\n[[mission.item]]\nkind = "waypoint"\ndepth_m = 1.5\nhold_s = 100.0\n'
    record, sitl, _, _ = _fly_vehicle({"waves_hs_m": 0.3, "waves_tp_s": 4.0, "noise_m": 0.0,
                                       "initial_depth_m": 1.5}, hold, tmp_path, duration_s=60.0)
    assert sitl.environment.waves == WaveParams(significant_height_m=0.3, peak_period_s=4.0,
                                                seed=sitl.disturbance.seed)
    field = WaveField(sitl.environment.waves, sitl.plant.gravity_m_s2)
    ok = np.isfinite(record.depth_measured_m)
    head = np.array([field.at(float(t), float(z))[3] for t, z in zip(record.time_s[ok], record.depth_true_m[ok],
                                                                       strict=True)])
    seen = record.depth_measured_m[ok] - record.depth_true_m[ok]  # the sensor's dynamic head and its own noise
    assert float(np.std(head)) > 0.02
    assert float(np.sqrt(np.mean((seen - head) ** 2))) < 0.01  # Bar30 at OSR 1024: 5.4 mm RMS, 1 mm LSB
    _tested("waves_hs_m", "waves_tp_s")


def test_current_read_back_from_the_disturbance(tmp_path: Path) -> None:
    record, *_ = _fly_vehicle({"current_sigma_n": 2.0, "current_time_constant_s": 1.0, "disturbance_n": 0.0,
                               "noise_m": 0.0, "initial_depth_m": 3.0}, DEEP, tmp_path, duration_s=200.0)
    d = record.disturbance_n
    assert float(np.std(d)) == pytest.approx(2.0, rel=0.15)  # 200 correlation times
    lag = 100  # 1 s at 100 Hz: exp(-1)
    assert float(np.corrcoef(d[:-lag], d[lag:])[0, 1]) == pytest.approx(math.exp(-1.0), abs=0.1)
    _tested("current_sigma_n", "current_time_constant_s")


def test_arm_vehicles_resolve_against_the_spec_and_a_bad_one_is_refused_naming_the_arm(tmp_path: Path) -> None:
    bad = tmp_path / "mine.toml"
    bad.write_text("[vehicle]\nname = \"mine\"\n")
    text = SMALL.replace('controller = "pid"\n', 'controller = "pid"\nvehicle = "mine.toml"\n', 1)
    with pytest.raises(ConfigError, match=r"arm\[0\]\.vehicle: .*mine\.toml: vehicle\.hull.*missing|"
                                          r"arm\[0\]\.vehicle: .*mine\.toml.*hull"):
        _spec(text, tmp_path)
    from importlib import resources

    good = (resources.files("depthpilot") / "vehicles" / "bluerov2.toml").read_text()
    bad.write_text(good)
    spec = _spec(text.replace('name = "pid"', 'name = "pid"\nmodel_vehicle = "bluerov2-heavy"', 1), tmp_path)
    assert spec.arms[0].vehicle == str(bad.resolve()) and spec.arms[0].model_vehicle == "bluerov2-heavy"
    plan = make_plan(spec)
    assert plan.arms[0].sitl.plant.added_mass_kg == 18.68 and plan.arms[0].autopilot.model.thruster_count == 4
    before = spec.fingerprint
    bad.write_text(good.replace("mass_kg = 11.5 ", "mass_kg = 11.6 ", 1))  # an edited file is another vehicle
    assert _spec(text.replace('name = "pid"', 'name = "pid"\nmodel_vehicle = "bluerov2-heavy"', 1),
                 tmp_path).fingerprint != before


def test_the_windowed_convergence_criterion_tolerates_noise() -> None:
    from ground.metrics import converged_since_s, time_to_converge_s

    rng = np.random.default_rng(1)
    t = np.arange(0.0, 60.0, 0.01)
    err = np.where(t < 20.0, 0.5 * np.exp(-(t - 0.0) / 4.0), 0.0) + 0.015 * rng.standard_normal(t.size)
    # Pointwise, a 2 cm band on 1.5 cm of noise: |error| leaves it until the last moments (inside the
    # campaign's 5 s hold: not converged), though the decay ended at 20 s.
    assert time_to_converge_s(t, err, 0.02) > 55.0
    # On the 5 s RMS: converged once the decay's RMS is under the band, and the noise's RMS stays there.
    since = converged_since_s(t, err, 0.02, 5.0)
    assert 10.0 < since < 20.0
    window = (t >= since) & (t < since + 5.0)
    assert float(np.sqrt(np.mean(err[window] ** 2))) < 0.02
    earlier = (t >= since - 0.5) & (t < since + 4.5)
    assert float(np.sqrt(np.mean(err[earlier] ** 2))) >= 0.02 - 1e-3
    assert converged_since_s(t, err, 0.02, 0.0) == time_to_converge_s(t, err, 0.02)
    assert math.isnan(converged_since_s(t, err + 0.1, 0.02, 5.0))


def test_every_factor_is_read_back() -> None:
    """Runs last in this file's order: each factor of FACTORS was checked on a flown run above."""
    assert sorted(set(FACTORS) - TESTED) == []


# -- statuses ---------------------------------------------------------------------------------------

def _one(factors: dict[str, float], duration_s: float = 30.0, preset: str = "paper",
         controller: str = "pid") -> dict[str, object]:
    lines = "\n".join(f"{k} = {v!r}" for k, v in factors.items())
    text = (f"[campaign]\nruns = 1\nduration_s = {duration_s}\ntransient_s = 10\ndivergence_m = 2\n\n"
            f"[[arm]]\nname = \"a\"\npreset = \"{preset}\"\ncontroller = \"{controller}\"\n\n"
            f"[factors]\n{lines}\n")
    spec = _spec(text)
    return run_one(make_plan(spec), tasks_of(spec)[0])


def test_statuses_ok_diverged_failsafe_and_error_are_recorded_not_raised() -> None:
    ok = _one({"noise_m": 0.005}, preset="tuned", controller="asmc")
    assert ok["status"] == "ok" and ok["reason"] == ""
    assert math.isfinite(ok["t_converge_s"])  # type: ignore[arg-type]
    late = _one({"noise_m": 0.005}, controller="smc")  # enters the 2 cm band only in the last 0.2 s
    assert late["status"] == "not_converged" and math.isnan(late["t_converge_s"])  # type: ignore[arg-type]
    weak = _one({"thrust_limit_n": 0.5, "buoyancy_n": 20.0})  # cannot hold against 20 N of buoyancy
    assert weak["status"] == "diverged" and "> 2 m" in str(weak["reason"])
    blind = _one({"dropout_rate": 0.995})  # the sensor goes silent: the autopilot's failsafe
    assert blind["status"] == "failsafe" and "sensor" in str(blind["reason"])
    spec = _spec()
    bad = run_one(make_plan(spec), RunTask(0, 0, 1, (1.0,)))  # wrong number of factor values: raises inside
    assert bad["status"] == "error" and "ValueError" in str(bad["reason"])
    assert all(math.isnan(bad[m]) for m in METRICS)  # type: ignore[arg-type]


def test_nan_and_not_converged_are_classified() -> None:
    spec = _spec()
    record, *_ = fly(make_plan(spec), tasks_of(spec)[0])
    values = metrics(record, spec.settings)
    object.__setattr__(record, "thrust_n", record.thrust_n.copy())
    record.thrust_n[300] = math.nan
    assert classify(record, values, spec.settings)[0] is Status.NAN
    record.thrust_n[300] = 0.0
    assert classify(record, {**values, "t_converge_s": math.nan}, spec.settings)[0] is Status.NOT_CONVERGED


# -- statistics against references -------------------------------------------------------------------

def test_rank_sensitivity_is_salib_rbd_fast_on_ranks_and_survives_a_heavy_tail() -> None:
    from SALib.analyze import rbd_fast
    from scipy.stats import rankdata

    rng = np.random.default_rng(5)
    x = rng.uniform(-np.pi, np.pi, (2048, 3))
    y = np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])
    got = rank_sensitivity(x, y)
    # The library's own numbers on the ranks, bit for bit.
    problem = {"num_vars": 3, "names": ["x0", "x1", "x2"],
               "bounds": [[float(c.min()), float(c.max())] for c in x.T]}
    ref = rbd_fast.analyze(problem, x, rankdata(y), M=6, num_resamples=200, conf_level=0.95, seed=0)
    assert got == [(float(a), float(b)) for a, b in zip(ref["S1"], ref["S1_conf"], strict=True)]
    # Ishigami's order (analytic first-order indices of y: 0.314, 0.442, 0): x1 > x0 > x2 ~ 0, and
    # rank-invariant (a monotone transform of y leaves them exactly).
    assert got[1][0] > got[0][0] > 0.15 and abs(got[2][0]) < got[2][1] + 0.02
    assert rank_sensitivity(x, np.exp(y / 3.0)) == got
    # One heavy-tailed run (a divergence among small errors): the variance-based index on the raw
    # metric collapses to ~0 for every factor; on ranks it barely moves.
    y_tail = y.copy()
    y_tail[0] = 1e6
    raw = rbd_fast.analyze(problem, x, y_tail, M=6, num_resamples=20, seed=0)["S1"]
    assert max(abs(float(v)) for v in raw) < 0.01
    assert all(abs(a[0] - b[0]) < 0.01 for a, b in zip(rank_sensitivity(x, y_tail), got, strict=True))
    # Too few rows or a constant metric: no index.
    assert all(math.isnan(v[0]) for v in rank_sensitivity(x[:10], y[:10]))


def test_kaplan_meier_convergence_times_against_closed_forms() -> None:
    # No censoring: the curve is the empirical survival function, its median the sample's (the
    # first time it reaches 1/2).
    t = np.array([3.0, 1.0, 4.0, 2.0])
    km = survival(t, 10.0)
    assert km.time_s.tolist() == [1.0, 2.0, 3.0, 4.0] and km.surviving.tolist() == [0.75, 0.5, 0.25, 0.0]
    assert km.median_s == 2.0 and (km.converged, km.censored) == (4, 0)
    # Censoring: 1, 2 converged, two never (censored at 5): S = 3/4 after 1, 1/2 after 2.
    km = survival(np.array([1.0, np.nan, 2.0, np.nan]), 5.0)
    assert km.surviving.tolist()[:2] == [0.75, 0.5] and (km.converged, km.censored) == (2, 2)
    # Exponential times (mean 10 s) censored at 25 s: the median's 95 % interval covers 10 ln 2 in
    # about 95 % of 300 replications.
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(300):
        e = rng.exponential(10.0, 100)
        lo, hi = survival(np.where(e < 25.0, e, np.nan), 25.0).median_ci_s
        hits += lo <= 10 * math.log(2) <= hi
    assert 0.90 <= hits / 300 <= 0.99
    assert survival(np.full(5, np.nan), 5.0).median_s == math.inf
    assert logrank_p(e, e, 25.0) == pytest.approx(1.0)
    assert logrank_p(e, 3 * e, 100.0) < 1e-6


def test_paired_statistics_match_scipy_and_the_bootstrap_covers() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(0, 1, 300)
    b = a + 0.2 + rng.normal(0, 0.5, 300)
    r = paired(a, b)
    assert r.n == 300 and r.median_diff == pytest.approx(float(np.median(b - a)))
    assert r.wilcoxon_p == pytest.approx(float(stats.wilcoxon(b - a).pvalue))
    assert r.ci_lo < r.median_diff < r.ci_hi and r.ci_lo < 0.2 < r.ci_hi
    hits = 0
    for k in range(40):  # coverage of the 95 % interval of the median of N(0.2, 0.5)
        d = rng.normal(0.2, 0.5, 200)
        lo, hi = bootstrap_median_ci(d, resamples=400, seed=k)
        hits += lo <= 0.2 <= hi
    assert hits >= 34
    assert spearman(a, b) == pytest.approx(float(stats.spearmanr(a, b).statistic))
    only_a, only_b, p = mcnemar_p(np.array([1, 1, 1, 0, 0] * 10, bool), np.array([0, 0, 1, 0, 0] * 10, bool))
    assert (only_a, only_b) == (20, 0) and p == pytest.approx(2 * 0.5 ** 20)


# -- Dask: local cluster, external scheduler and workers, determinism, resume --------------------------

@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """SMALL flown on a local cluster of one worker process: the reference rows."""
    out = tmp_path_factory.mktemp("campaign") / "ref"
    run = run_campaign(_spec(), out, EngineOptions(workers=1))
    assert run.flown == 8 and run.total == 8
    return out


def test_two_local_workers_give_the_same_rows_bit_for_bit(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "two"
    spec = _spec(SMALL.replace("worst_runs = 1", "worst_runs = 1\nbatch_size = 1"))
    run = run_campaign(spec, out, EngineOptions(workers=2))
    assert run.workers == 2 and run.batch == 1
    _same_rows(_rows(reference), _rows(out))


@pytest.fixture
def dask_cluster() -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A real `dask scheduler` and two `dask worker` processes on loopback."""
    port = free_tcp_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    quiet = subprocess.DEVNULL
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
                              stdout=quiet, stderr=quiet, env=env)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                 "--dashboard-address", "127.0.0.1:0", "--host", "127.0.0.1", "--no-nanny", "--memory-limit",
                 "0"], cwd=str(Path(__file__).resolve().parents[1]), stdout=quiet, stderr=quiet, env=env))
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address, procs
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)


@pytest.mark.timeout(180)
def test_an_external_dask_scheduler_and_workers_give_the_same_rows_and_survive_a_killed_worker(
        reference: Path, tmp_path: Path, dask_cluster: tuple[str, list[subprocess.Popen[bytes]]]) -> None:
    address, procs = dask_cluster
    out = tmp_path / "ext"
    run = run_campaign(_spec(), out, EngineOptions(scheduler=address))
    assert run.workers == 2
    _same_rows(_rows(reference), _rows(out))
    # A worker killed mid-campaign: Dask re-runs its batches on the other; nothing is lost.
    big = SMALL.replace("runs = 4", "runs = 12").replace("duration_s = 6", "duration_s = 4") \
        .replace("worst_runs = 1", "worst_runs = 1\nbatch_size = 1")
    out2 = tmp_path / "killed"
    killed: list[int] = []

    def on_progress(p):  # type: ignore[no-untyped-def]
        if p.done >= 3 and not killed:
            procs[1].kill()
            killed.append(p.done)

    run = run_campaign(_spec(big), out2, EngineOptions(scheduler=address), on_progress=on_progress)
    assert killed and run.flown == 24
    rows = _rows(out2)
    assert len(rows) == 24 and len({r["run_id"] for r in rows}) == 24
    assert all(r["status"] != "error" for r in rows)


def test_ctrl_c_keeps_what_finished_and_resume_flies_only_the_rest(reference: Path, tmp_path: Path) -> None:
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(SMALL.replace("worst_runs = 1", "worst_runs = 1\nbatch_size = 1"))
    out = tmp_path / "out"
    cmd = [str(BIN / "depthpilot-ground"), "campaign", str(spec_path), "--out", str(out), "--workers", "1",
           "--no-progress", "--no-plots"]
    # Its own process group, signalled as a terminal's Ctrl-C is: the driver and the workers get it.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not list((out / PARTS).glob("part-*.parquet")) if (out / PARTS).exists() else True:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    kill_processes(live_descendants(proc.pid) if proc.poll() is None else [])
    if proc.returncode == 0:
        pytest.skip("the campaign finished before Ctrl-C arrived")
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err, err  # the workers leave Ctrl-C to the driver
    stored = pq.read_table(out / RUNS).num_rows
    assert 1 <= stored < 8
    again = subprocess.run([*cmd[:-1], "--no-plots"], capture_output=True, text=True, timeout=60)
    assert again.returncode == 2 and "already holds a campaign" in again.stderr
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{8 - stored} of 8 runs to fly" in resumed.stderr
    _same_rows(_rows(reference), _rows(out))
    other = spec_path.with_name("other.toml")
    other.write_text(SMALL.replace("seed = 3", "seed = 4"))
    changed = subprocess.run([*cmd[:2], str(other), *cmd[3:], "--resume"], capture_output=True, text=True,
                             timeout=60)
    assert changed.returncode == 2 and "differs from this SPEC" in changed.stderr


# -- report and replay ---------------------------------------------------------------------------------

def test_report_numbers_match_the_rows(reference: Path) -> None:
    spec = _spec()
    cols = columns(pq.read_table(reference / RUNS))
    report = write_report(spec, cols, reference, plots=True)
    text = report.read_text()
    assert "## Headline" in text and "## Pairwise comparisons" in text and "What drives" in text
    for name in ("summary.csv", "pairs.csv", "drivers.csv", "cdfs.png", "failure_map.png",
                 "factors_max_error_m.png"):
        assert (reference / name).is_file(), name
    assert len(list((reference / "worst").glob("*.png"))) == 2
    import csv

    summary = {r["arm"]: r for r in csv.DictReader((reference / "summary.csv").open())}
    for arm in ("pid", "tuned"):
        sel = cols["arm"] == arm
        flew = ~np.isin(cols["status"][sel], ["error", "nan"])
        v = cols["peak_thrust_n"][sel][flew]
        assert float(summary[arm]["peak_thrust_n_p50"]) == pytest.approx(float(np.percentile(v, 50)), rel=1e-5)
        assert float(summary[arm]["peak_thrust_n_max"]) == pytest.approx(float(v.max()), rel=1e-5)
    pairs = list(csv.DictReader((reference / "pairs.csv").open()))
    row = next(r for r in pairs if r["metric"] == "energy_n2_s")
    a, b = cols["energy_n2_s"][cols["arm"] == "pid"], cols["energy_n2_s"][cols["arm"] == "tuned"]
    assert float(row["median_b_minus_a"]) == pytest.approx(float(np.median(b - a)), rel=1e-5)


def test_replay_in_process_reproduces_the_stored_run_and_its_tlog_reads_like_a_flight(reference: Path) -> None:
    out = subprocess.run([str(BIN / "depthpilot-ground"), "campaign", "replay", str(reference), "--run",
                          "tuned/2"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "are identical to the stored run" in out.stdout
    tlog = reference / "replay" / "tuned_2.tlog"
    from ground.logread import read_flight

    flight = read_flight(tlog)
    stored = next(r for r in pq.read_table(reference / RUNS).to_pylist() if r["run_id"] == "tuned/2")
    err = flight.truth["depth_m"] - flight.ctrl["depth_ref_m"]
    assert float(np.max(np.abs(err[flight.time_s >= 2.0]))) == pytest.approx(stored["max_error_m"], rel=1e-5)
    analyzed = subprocess.run([str(BIN / "depthpilot-ground"), "analyze", str(tlog), "--json"],
                              capture_output=True, text=True, timeout=120)
    assert analyzed.returncode == 0, analyzed.stderr
    import json

    report = json.loads(analyzed.stdout)
    assert report, analyzed.stdout
    assert "lost" not in analyzed.stderr, analyzed.stderr  # sequence numbers run on, as a live log's
    bad = subprocess.run([str(BIN / "depthpilot-ground"), "campaign", "replay", str(reference), "--run",
                          "nope/1"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "no arm 'nope'" in bad.stderr


@pytest.mark.timeout(180)
def test_replay_through_the_stack_flies_the_same_run(reference: Path) -> None:
    out = subprocess.run([str(BIN / "depthpilot-ground"), "campaign", "replay", str(reference), "--run",
                          "pid/1", "--stack"], capture_output=True, text=True, timeout=170)
    assert out.returncode == 0, out.stderr
    from paper.stack import record_from_tlog

    record = record_from_tlog(reference / "replay" / "pid_1_stack.tlog")
    stored = next(r for r in pq.read_table(reference / RUNS).to_pylist() if r["run_id"] == "pid/1")
    err = record.error_m[record.time_s >= 2.0]
    # The log carries float32: the same flight to float32 resolution.
    assert float(np.max(np.abs(err))) == pytest.approx(stored["max_error_m"], rel=1e-4, abs=1e-5)
    assert float(np.max(np.abs(record.thrust_n))) == pytest.approx(stored["peak_thrust_n"], rel=1e-4)


MISSION = """[mission]

[[mission.item]]
kind = "waypoint"
depth_m = 1.0
hold_s = 4.0

[[mission.item]]
kind = "speed"
rate_m_s = 0.15

[[mission.item]]
kind = "waypoint"
depth_m = 0.4
hold_s = 3.0
"""


@pytest.mark.timeout(180)
def test_a_mission_file_campaign_flies_and_replays_through_the_stack(tmp_path: Path) -> None:
    (tmp_path / "specs").mkdir()
    (tmp_path / "specs" / "m.toml").write_text(MISSION)
    spec_path = tmp_path / "specs" / "c.toml"
    spec_path.write_text('[campaign]\nruns = 2\nduration_s = 16\ntransient_s = 4\nmission = "m.toml"\n'
                         'worst_runs = 0\n\n[[arm]]\nname = "t"\npreset = "tuned"\ncontroller = "asmc"\n\n'
                         '[factors]\nmass_scale = [0.9, 1.1]\nnoise_m = 0.01\nsensor_rate_hz = 50.0\n')
    out = tmp_path / "out"
    ground = str(BIN / "depthpilot-ground")
    run = subprocess.run([ground, "campaign", str(spec_path), "--out", str(out), "--workers", "1",
                          "--no-progress"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    rows = pq.read_table(out / RUNS).to_pylist()
    assert len(rows) == 2 and all(r["status"] in ("ok", "not_converged") for r in rows)
    stack = subprocess.run([ground, "campaign", "replay", str(out), "--run", "t/1", "--stack"],
                           capture_output=True, text=True, timeout=170, cwd="/")
    assert stack.returncode == 0, stack.stderr
    from paper.stack import record_from_tlog

    record = record_from_tlog(out / "replay" / "t_1_stack.tlog")
    assert float(np.nanmax(record.depth_ref_m)) == pytest.approx(1.0, abs=1e-6)  # the file's mission
    err = record.error_m[record.time_s >= 4.0]
    assert float(np.max(np.abs(err))) == pytest.approx(rows[1]["max_error_m"], rel=1e-4, abs=1e-5)
    assert "agree with the stored run to float32 resolution" in stack.stdout  # 50 Hz: the control rate too
    # The mission file changed under a campaign: --resume refuses (it would mix two missions).
    (tmp_path / "specs" / "m.toml").write_text(MISSION.replace("depth_m = 0.4", "depth_m = 0.5"))
    again = subprocess.run([ground, "campaign", str(spec_path), "--out", str(out), "--workers", "1",
                            "--no-progress", "--resume"], capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "mission file m.toml changed" in again.stderr


def test_a_damaged_part_is_set_aside_and_its_runs_flown_again(reference: Path, tmp_path: Path) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(reference, out)
    parts = sorted((out / PARTS).glob("part-*.parquet"))
    lost = pq.read_table(parts[0]).num_rows
    parts[0].write_bytes(parts[0].read_bytes()[:100])  # truncated, as by a full disk
    (out / PARTS / "part-9-1-000001.parquet").write_text("hello")  # not a part at all
    warnings: list[str] = []
    run = run_campaign(_spec(), out, EngineOptions(workers=1), resume=True, on_warning=warnings.append)
    assert len(warnings) == 2 and all("set aside" in w for w in warnings)
    assert run.flown == lost >= 1 and len(list((out / PARTS).glob("*.damaged"))) == 2
    _same_rows(_rows(reference), _rows(out))


def test_no_converged_run_still_gives_a_report_with_plots(tmp_path: Path) -> None:
    text = ('[campaign]\nruns = 3\nduration_s = 8\nworst_runs = 1\n\n[[arm]]\nname = "a"\npreset = "tuned"\n'
            'controller = "asmc"\n\n[factors]\nnoise_m = [0.2, 0.3]\n')
    spec = _spec(text)
    out = tmp_path / "o"
    run_campaign(spec, out, EngineOptions(workers=1))
    cols = columns(pq.read_table(out / RUNS))
    assert set(cols["status"]) == {"not_converged"}
    write_report(spec, cols, out, plots=True)
    assert (out / "factors_rmse_converged_m.png").is_file() and (out / "cdfs.png").is_file()


def test_a_param_that_makes_every_run_fail_is_refused_up_front() -> None:
    spec = _spec(SMALL.replace("{ ASMC_LAMBDA = 1.1 }", "{ LOOP_RATE_HZ = 7 }"))
    with pytest.raises(ConfigError, match=r"arm tuned: .*physics_rate_hz"):
        make_plan(spec)


@pytest.mark.parametrize("address", ["nonsense://foo", "http://127.0.0.1:1"])
def test_a_scheduler_address_of_another_scheme_is_a_one_line_error(tmp_path: Path, address: str) -> None:
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(SMALL)
    out = subprocess.run([str(BIN / "depthpilot-ground"), "campaign", str(spec_path), "--out",
                          str(tmp_path / "o"), "--scheduler", address, "--no-progress"],
                         capture_output=True, text=True, timeout=90)
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr
    assert "no Dask scheduler at" in out.stderr
    assert not (tmp_path / "o").exists()  # a failed start leaves no half-made campaign


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path: Path) -> None:
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(SMALL)
    port = free_tcp_port()
    out = subprocess.run([str(BIN / "depthpilot-ground"), "campaign", str(spec_path), "--out",
                          str(tmp_path / "o"), "--scheduler", f"tcp://127.0.0.1:{port}", "--no-progress"],
                         capture_output=True, text=True, timeout=90)
    assert out.returncode == 1
    assert out.stderr.strip().splitlines()[-1].startswith("depthpilot-ground campaign: no Dask scheduler at")
