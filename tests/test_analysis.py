"""Flight analysis metrics against known answers, and analyze_flight on synthetic streams."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from autopilot.trajectory import (
    Blend,
    DepthTrajectory,
    TrajectoryLimits,
    Waypoint,
    paper_trajectory,
    transition_time_s,
)
from depthpilot.debug_arrays import CTRL
from depthpilot.kinds import controllers
from ground import metrics as m
from ground.analysis import CORE_COLUMNS, analyze_flight, columns, compare, to_csv_rows, to_json


def test_rmse_iae_ise_of_simple_signals() -> None:
    t = np.linspace(0.0, 10.0, 10_001)
    assert m.nan_rmse(0.3 * np.sin(2 * np.pi * t)) == pytest.approx(0.3 / math.sqrt(2), rel=1e-3)
    e = np.full_like(t, -0.5)
    assert m.iae(t, e) == pytest.approx(5.0)
    assert m.ise(t, e) == pytest.approx(2.5)
    e[100:200] = np.nan  # a gap is bridged by the trapezoid
    assert m.iae(t, e) == pytest.approx(5.0)
    assert m.max_abs(np.array([np.nan, -3.0, 2.0])) == 3.0
    assert m.mean_abs(np.array([np.nan, -3.0, 1.0])) == 2.0
    assert math.isnan(m.iae(t[:1], e[:1])) and math.isnan(m.max_abs(np.array([np.nan])))


def test_thrust_effort_integrals() -> None:
    t = np.linspace(0.0, 4.0, 4001)
    u = np.where(t < 2.0, 3.0, -3.0)
    assert m.thrust_impulse_n_s(t, u) == pytest.approx(12.0, abs=1e-2)
    assert m.thrust_effort_n2_s(t, u) == pytest.approx(36.0, abs=1e-2)


def test_total_variation_of_a_square_wave() -> None:
    t = np.linspace(0.0, 4.0, 4001)
    u = np.where(np.floor(2 * t) % 2 == 0, 2.0, -2.0)  # edges at 0.5, 1.0, ..., 4.0: 8 of 4 N
    assert m.total_variation_per_s(t, u) == pytest.approx(8 * 4.0 / 4.0)


def test_settling_time_of_a_first_order_step_response() -> None:
    t = np.linspace(0.0, 21.0, 21_001)
    tau, t_change = 2.0, 1.0
    e = np.where(t < t_change, 5.0, np.exp(-(t - t_change) / tau))
    assert m.settling_time_s(t, e, t_change, 0.02) == pytest.approx(tau * math.log(50.0), abs=2e-3)
    assert m.settling_time_s(t, e, t_change, 0.05) == pytest.approx(tau * math.log(20.0), abs=2e-3)
    assert math.isnan(m.settling_time_s(t, np.ones_like(t), 0.0))
    assert m.settling_time_s(t, np.zeros_like(t), 3.0) == 0.0
    # The window ends at t_end_s: a later excursion does not count.
    assert m.settling_time_s(t, np.where(t > 15.0, 1.0, e), t_change, t_end_s=15.0) == pytest.approx(
        tau * math.log(50.0), abs=2e-3)


def test_overshoot_of_a_second_order_step_response() -> None:
    zeta, wn, step_m = 0.3, 2.0, 0.8
    t = np.linspace(0.0, 20.0, 20_001)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    z0 = 2.0
    down = z0 + step_m * y
    assert m.overshoot_m(t, down, z0 + step_m, 0.0, None, +1) == pytest.approx(step_m * expected, rel=1e-4)
    up = z0 - step_m * y  # an ascent overshoots upwards
    ref = np.full_like(t, z0 - step_m)
    assert m.overshoot_m(t, up, ref, 0.0, None, -1) == pytest.approx(step_m * expected, rel=1e-4)
    assert m.overshoot_m(t, z0 + step_m * (1 - np.exp(-t)), z0 + step_m, 0.0, None, +1) == 0.0
    assert math.isnan(m.overshoot_m(t, down, z0, 0.0, None, 0))


def test_high_frequency_power_share_of_two_sines() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    a_lo, a_hi = 2.0, 0.5
    x = 7.0 + a_lo * np.sin(2 * np.pi * 0.3 * t) + a_hi * np.sin(2 * np.pi * 7.0 * t + 0.4)
    share = m.high_frequency_power_share(t, x, 1.0)
    assert share == pytest.approx(a_hi**2 / (a_lo**2 + a_hi**2), abs=2e-3)
    # Non-uniform sampling and NaN samples: resampled first.
    rng = np.random.default_rng(1)
    tj = np.sort(rng.uniform(0.0, 20.0, 4000))
    xj = a_lo * np.sin(2 * np.pi * 0.3 * tj) + a_hi * np.sin(2 * np.pi * 7.0 * tj)
    xj[::97] = np.nan
    assert m.high_frequency_power_share(tj, xj, 1.0) == pytest.approx(share, abs=0.01)
    assert math.isnan(m.high_frequency_power_share(t, np.ones_like(t), 1.0))
    assert math.isnan(m.high_frequency_power_share(t, x, 60.0))  # above Nyquist


def test_nees_of_consistent_errors_is_near_the_state_count() -> None:
    rng = np.random.default_rng(7)
    n = 3000
    sigma = np.stack([np.full(n, 0.02), rng.uniform(0.01, 0.1, n), np.full(n, 0.5)], axis=1)
    errors = rng.standard_normal((n, 3)) * sigma
    value = m.mean_nees(errors, sigma**2)
    lo, hi = stats.chi2.ppf([0.001, 0.999], 3 * n) / n
    assert lo < value < hi and value == pytest.approx(3.0, abs=0.3)
    assert math.isnan(m.mean_nees(errors, np.full((n, 3), np.nan)))
    partial = sigma**2
    partial[: n // 2, 1] = np.nan  # samples without covariance are skipped
    assert np.isnan(m.nees(errors, partial)[: n // 2]).all()
    assert lo * 0.9 < m.mean_nees(errors, partial) < hi * 1.1


def _waypoint_starts(traj: DepthTrajectory) -> list[float]:
    starts, t = [], traj.start_s
    for i, wp in enumerate(traj.waypoints):
        starts.append(t)
        t = traj.reached_s(i) + wp.hold_s
    return starts


@pytest.mark.parametrize("blend", [Blend.COSINE, Blend.MINIMUM_JERK])
def test_setpoint_changes_of_a_waypoint_trajectory(blend: Blend) -> None:
    waypoints = [Waypoint(depth_m=2.0, hold_s=8.0), Waypoint(depth_m=1.0, hold_s=5.0),
                 Waypoint(depth_m=1.5, hold_s=6.0)]
    traj = DepthTrajectory(0.5, waypoints, TrajectoryLimits(blend=blend), start_s=3.0)
    dt = 0.02
    t = np.arange(0.0, traj.end_s + 5.0, dt)
    ref = np.array([traj.sample(x).depth_m for x in t], dtype=np.float32)  # as on the wire
    changes = m.setpoint_changes(t, ref)
    assert [c.start_s for c in changes] == pytest.approx(_waypoint_starts(traj), abs=dt)
    assert [c.to_m for c in changes] == pytest.approx([2.0, 1.0, 1.5], abs=1e-6)
    assert [c.from_m for c in changes] == pytest.approx([0.5, 2.0, 1.0], abs=1e-6)
    assert [c.direction for c in changes] == [1, -1, 1]
    assert [c.move_end_s for c in changes] == pytest.approx([traj.reached_s(i) for i in range(3)], abs=dt)
    assert changes[0].segment_end_s == changes[1].start_s and changes[-1].segment_end_s == t[-1]


def test_setpoint_changes_of_steps_and_reversals() -> None:
    t = np.arange(0.0, 20.0, 0.1)
    ref = np.where(t < 5.0, 0.0, np.where(t < 12.0, 1.0, 0.25))
    changes = m.setpoint_changes(t, ref)
    assert [(c.start_s, c.step, c.to_m) for c in changes] == [
        (pytest.approx(5.0), True, 1.0), (pytest.approx(12.0), True, 0.25)]
    paper = paper_trajectory(40.0)
    tp = np.arange(0.0, 40.0, 0.02)
    zp = np.array([paper.sample(x).depth_m for x in tp])
    assert [c.start_s for c in m.setpoint_changes(tp, zp)] == pytest.approx([0, 10, 20, 30], abs=0.02)


def _streams(*, truth: bool) -> dict[str, dict[str, np.ndarray]]:
    dt = 0.02
    t = np.arange(0.0, 40.0 + dt / 2, dt)
    usec = np.round(t * 1e6).astype(np.int64)
    traj = DepthTrajectory(0.0, [Waypoint(depth_m=1.0, hold_s=10.0), Waypoint(depth_m=0.5, hold_s=10.0)],
                           start_s=2.0)
    refs = [traj.sample(x) for x in t]
    ref = np.array([r.depth_m for r in refs])
    wobble = 0.015 * np.sin(2 * np.pi * 0.5 * t)
    z_true = ref + wobble
    rate_true = np.array([r.rate_m_s for r in refs]) + 0.015 * np.pi * np.cos(np.pi * t)
    accel_true = np.zeros_like(t)
    ctrl = {name: np.full(t.size, np.nan) for name in CTRL.fields}
    asmc = next(k for k in controllers() if k.name == "asmc")
    slot = {i.name: f"internal_{n}" for n, i in enumerate(asmc.internals)}
    ctrl.update({
        "time_usec": usec, "depth_ref_m": ref, "depth_est_m": z_true + 0.04,
        "rate_est_m_s": rate_true - 0.02, "accel_est_m_s2": accel_true + 0.1,
        "var_depth_m2": np.full(t.size, 0.04**2), "var_rate_m2_s2": np.full(t.size, 0.02**2),
        "var_accel_m2_s4": np.full(t.size, 0.1**2),
        "thrust_n": 10.0 + 2.0 * np.sin(2 * np.pi * 0.2 * t) + 0.5 * np.sin(2 * np.pi * 5.0 * t),
        "controller": np.full(t.size, float(asmc.code)),
        slot["k1"]: np.linspace(1.0, 4.0, t.size), slot["k2"]: np.full(t.size, 2.0),
        slot["theta1"]: np.linspace(0.0, -1.0, t.size), slot["theta2"]: np.where(t < 20.0, 0.5, 0.25),
        "mode": np.full(t.size, 3.0), "failsafe": np.where((t >= 30.0) & (t < 32.0), 1.0, 0.0),
        "wall_time_s": 100.0 + t,
    })
    streams: dict[str, dict[str, np.ndarray]] = {
        "ctrl": ctrl,
        "MISSION_ITEM_REACHED": {"seq": np.array([1, 2]), "wall_time_s": np.array([100.5, 120.5])},
        "HEARTBEAT": {"wall_time_s": 100.0 + np.arange(41.0)},
    }
    if truth:  # at twice the ctrl rate: every ctrl time has an exact match
        tt = np.arange(0.0, 40.0 + dt / 4, dt / 2)
        streams["sim_truth"] = {
            "time_usec": np.round(tt * 1e6).astype(np.int64),
            "depth_m": np.interp(tt, t, z_true), "heave_rate_m_s": np.interp(tt, t, rate_true),
            "heave_accel_m_s2": np.zeros_like(tt), "thrust_applied_n": np.interp(tt, t, ctrl["thrust_n"]),
            "disturbance_n": np.zeros_like(tt)}
    return streams


def test_analyze_flight_against_ground_truth() -> None:
    report = analyze_flight(_streams(truth=True), name="truth", counts={"HEARTBEAT": 40, "ctrl": 2001},
                            lost_frames=3, duration_s=40.0)
    assert report.truth and report.error_source == "ground truth" and report.truth_coverage == 1.0
    assert report.rmse_m == pytest.approx(0.015 / math.sqrt(2), rel=1e-3)
    assert report.max_abs_error_m == pytest.approx(0.015, rel=1e-6)
    assert report.iae_m_s == pytest.approx(40.0 * 0.015 * 2 / math.pi, rel=1e-3)
    second_start_s = 2.0 + transition_time_s(1.0, TrajectoryLimits()) + 10.0
    assert [c.start_s for c in report.changes] == pytest.approx([2.0, second_start_s], abs=0.02)
    assert [c.settle_s for c in report.changes] == [0.0, 0.0]
    assert [c.overshoot_m for c in report.changes] == pytest.approx([0.015, 0.015], abs=1e-4)
    assert report.est_depth_rmse_m == pytest.approx(0.04)
    assert report.est_rate_rmse_m_s == pytest.approx(0.02)
    assert report.nes == pytest.approx((1.0, 1.0, 1.0)) and report.nes_states == 3
    assert report.nes_diag_sum == pytest.approx(3.0)
    assert report.adaptive_range == pytest.approx(1.0)  # theta1 from 0 to -1
    assert math.isnan(report.switching_share)  # no boundary-layer controller flown
    assert report.thrust_hf_share == pytest.approx(0.25 / 4.25, abs=3e-3)
    assert report.thrust_peak_n == pytest.approx(12.5, abs=0.05)
    assert report.thrust_mean_abs_n == pytest.approx(10.0, abs=0.01)
    assert report.thrust_impulse_n_s == pytest.approx(400.0, abs=1.0)
    assert report.internals["asmc"]["k1"].max == 4.0 and report.internals["asmc"]["theta2"].final == 0.25
    assert report.failsafe_time_s == pytest.approx(2.0, abs=0.03)
    assert [(e.seq, e.sim_time_s, e.wall_time_s) for e in report.mission] == [
        (1, pytest.approx(0.5), 100.5), (2, pytest.approx(20.5), 120.5)]
    row = report.rows()
    assert row["rate_HEARTBEAT_hz"] == 1.0 and row["frames_lost"] == 3 and row["frames_total"] == 2041
    assert row["settle_worst_s"] == 0.0 and row["unsettled_changes"] == 0
    assert row["mission_seq"] == "1;2" and row["asmc_k1_final"] == 4.0 and row["controllers"] == "asmc"


def test_analyze_flight_falls_back_to_the_estimate() -> None:
    report = analyze_flight(_streams(truth=False), name="est", warnings=("short log",))
    assert not report.truth and report.error_source == "estimate"
    assert report.rmse_m == pytest.approx(math.sqrt(0.04**2 + 0.015**2 / 2), rel=1e-3)
    assert report.rows()["unsettled_changes"] == 2  # |error| >= 2.5 cm > 2 cm throughout
    assert math.isnan(float(report.rows()["settle_worst_s"]))
    assert math.isnan(report.est_depth_rmse_m) and math.isnan(report.nes_diag_sum) and report.nes_states == 0
    assert report.link_duration_s == 40.0  # span of the wall_time_s columns
    assert report.frames == {"ctrl": 2001, "MISSION_ITEM_REACHED": 2, "HEARTBEAT": 41}
    assert report.rows()["warnings"] == "short log"


def test_analyze_flight_without_streams_is_all_nan() -> None:
    report = analyze_flight({}, name="empty")
    row = report.rows()
    assert row["samples"] == 0 and math.isnan(float(row["rmse_m"])) and row["setpoint_changes"] == 0
    assert list(row) == [*CORE_COLUMNS, "warnings"]


def test_rows_compare_and_exports_have_a_stable_shape() -> None:
    a = analyze_flight(_streams(truth=True), name="run", duration_s=40.0)
    b = analyze_flight(_streams(truth=False), name="run", counts={"HEARTBEAT": 40, "EXTRA": 1},
                       duration_s=40.0)
    assert list(a.rows()) == list(analyze_flight(_streams(truth=True), name="x").rows())
    assert list(a.rows())[: len(CORE_COLUMNS)] == list(CORE_COLUMNS)
    cols = columns([a, b])
    assert cols[-1] == "warnings" and "frames_EXTRA" in cols and "frames_ctrl" in cols
    table = compare([a, b])
    assert len(table) == len(cols) - 1 and all(list(r) == ["metric", "run", "run#2"] for r in table)
    by_metric = {r["metric"]: r for r in table}
    assert by_metric["truth"] == {"metric": "truth", "run": True, "run#2": False}
    assert by_metric["frames_EXTRA"]["run"] == 0 and by_metric["frames_EXTRA"]["run#2"] == 1
    csv_rows = to_csv_rows([a, b])
    assert csv_rows[0] == cols and len(csv_rows) == 3 and all(len(r) == len(cols) for r in csv_rows)
    assert csv_rows[2][cols.index("settle_worst_s")] == "nan"
    data = json.loads(to_json([a, b]))
    assert [d["name"] for d in data] == ["run", "run"] and data[1]["settle_worst_s"] is None
    assert len(data[0]["changes"]) == 2 and data[0]["mission"][0]["seq"] == 1


def test_switching_share_is_the_time_outside_the_boundary_layer() -> None:
    """An SMC log: |s/phi| > 1 for a known share of the flying time; ASMC rows do not count."""
    dt = 0.01
    t = np.arange(0.0, 20.0, dt)
    ctrl = {name: np.full(t.size, np.nan) for name in CTRL.fields}
    smc = next(k for k in controllers() if k.name == "smc")
    asmc = next(k for k in controllers() if k.name == "asmc")
    s_phi = f"internal_{[i.name for i in smc.internals].index('s_phi')}"
    theta1 = f"internal_{[i.name for i in asmc.internals].index('theta1')}"
    is_smc = t < 10.0
    ctrl.update({"time_usec": np.round(t * 1e6).astype(np.int64), "depth_ref_m": np.zeros(t.size),
                 "controller": np.where(is_smc, float(smc.code), float(asmc.code)),
                 "thrust_n": np.zeros(t.size)})
    ctrl[s_phi] = np.where(is_smc, np.where(t < 3.0, 2.0, 0.5), np.nan)  # outside for 3 of 10 s
    ctrl[theta1] = np.where(is_smc, np.nan, 0.2)  # never adapts
    report = analyze_flight({"ctrl": ctrl}, name="smc")
    assert report.switching_share == pytest.approx(0.3, abs=2e-3)
    assert report.adaptive_range == 0.0
    row = report.rows()
    assert row["switching_share"] == report.switching_share and row["adaptive_range"] == 0.0
