"""Kalman depth estimator: DARE gain, NEES consistency against the plant, gating; FD estimator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from autopilot.estimator import (
    EstimatorParams,
    FiniteDifferenceEstimator,
    KalmanDepthEstimator,
    steady_state_gain,
)
from autopilot.trajectory import paper_trajectory
from sitl.config import SitlConfig
from sitl.disturbance import DisturbanceParams
from sitl.plant import PlantParams
from sitl.sensor import SensorParams
from sitl.sim import VehicleSim

P0 = 101_325.0


def _pressure(params: EstimatorParams, depth_m: float) -> float:
    return P0 + params.water_density_kg_m3 * params.gravity_m_s2 * depth_m


def test_steady_state_gain_matches_discrete_riccati() -> None:
    params = EstimatorParams()
    kf = KalmanDepthEstimator(params)
    rng = np.random.default_rng(0)
    for _ in range(5000):
        kf.update(0.01, _pressure(params, 0.02 * rng.standard_normal()))
    gain = kf.kf.K.ravel()
    reference = steady_state_gain(params, 0.01)
    np.testing.assert_allclose(gain, reference, rtol=1e-6)


def _nees_run(seed: int, duration_s: float = 300.0) -> tuple[float, int]:
    """Time-averaged NEES of the posterior against plant ground truth, one sample every 3 s.

    Samples 3 s apart (many filter time constants) are close to independent, so K * mean(NEES)
    is chi-square with 3K degrees of freedom for a consistent filter.
    """
    sitl = SitlConfig(sensor=SensorParams(noise_depth_m=0.02, seed=seed),
                      disturbance=DisturbanceParams(start_s=0.0, stop_s=math.inf, seed=seed),
                      plant=PlantParams(physics_rate_hz=200.0))
    sim = VehicleSim(sitl)
    kf = KalmanDepthEstimator(EstimatorParams(gate_sigma=0.0))
    trajectory = paper_trajectory(duration_s)
    nees = []
    for j in range(round(duration_s * 100)):
        sample = sim.sense()
        truth = sim.truth()
        est = kf.update(0.01 if j else 0.0, sample.pressure_pa if sample else None)
        if j >= 500 and j % 300 == 0:
            err = np.array([est.depth_m - truth.depth_m, est.heave_rate_m_s - truth.heave_rate_m_s,
                            est.heave_accel_m_s2 - truth.heave_accel_m_s2])
            nees.append(float(err @ np.linalg.solve(kf.covariance, err)))
        ref = trajectory.sample(sim.time_s)  # feed-forward thrust: smooth, realistic motion
        thrust_n = 55.0 * ref.accel_m_s2 + 250.0 * ref.rate_m_s * abs(ref.rate_m_s)
        sim.advance(thrust_n / 100.0, 2)
    return float(np.mean(nees)), len(nees)


@pytest.mark.parametrize("seed", [1, 2])
def test_nees_inside_95_percent_chi_square_bounds(seed: int) -> None:
    mean_nees, k = _nees_run(seed)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * k) / k
    assert lo < mean_nees < hi, (mean_nees, lo, hi)


def test_gating_rejects_spikes_and_resets_after_a_real_step() -> None:
    params = EstimatorParams(gate_sigma=6.0, gate_reset_after=20)
    kf = KalmanDepthEstimator(params)
    rng = np.random.default_rng(1)
    for _ in range(500):
        kf.update(0.01, _pressure(params, 2.0 + 0.02 * rng.standard_normal()))
    est = kf.update(0.01, _pressure(params, 2.5))  # 50 cm spike: 25 sigma
    assert kf.rejected_count == 1
    assert est.depth_m == pytest.approx(2.0, abs=0.01)
    for _ in range(19):
        est = kf.update(0.01, _pressure(params, 3.0))  # a real jump the model cannot explain
    assert kf.rejected_count == 20
    assert est.depth_m == pytest.approx(3.0, abs=1e-9)  # re-initialized on the measurement
    est = kf.update(0.01, _pressure(params, 3.0))
    assert kf.rejected_count == 20 and est.depth_m == pytest.approx(3.0, abs=0.01)


def test_no_sample_predicts_only() -> None:
    params = EstimatorParams()
    kf = KalmanDepthEstimator(params)
    assert not kf.initialized and kf.update(0.01, None).depth_m == 0.0
    for k in range(2000):
        kf.update(0.01, _pressure(params, 0.1 * 0.01 * k))  # 0.1 m/s descent
    before = kf.update(0.01, None)
    after = kf.update(0.01, None)
    assert after.depth_m - before.depth_m == pytest.approx(0.1 * 0.01, rel=0.02)


def test_finite_difference_estimator_is_exact_on_a_parabola() -> None:
    params = EstimatorParams()
    fd = FiniteDifferenceEstimator(params)
    dt = 0.01
    est = None
    for k in range(50):
        t = k * dt
        est = fd.update(dt if k else 0.0, _pressure(params, 1.0 + 0.3 * t + 0.2 * t * t))
    assert est is not None
    t_last = 49 * dt
    assert est.heave_rate_m_s == pytest.approx(0.3 + 0.4 * (t_last - dt / 2), abs=1e-6)
    assert est.heave_accel_m_s2 == pytest.approx(0.4, abs=1e-4)


def test_kalman_beats_finite_differences_on_noisy_rates() -> None:
    params = EstimatorParams()
    kf, fd = KalmanDepthEstimator(params), FiniteDifferenceEstimator(params)
    rng = np.random.default_rng(5)
    kf_err, fd_err = [], []
    for k in range(3000):
        t = 0.01 * k
        p = _pressure(params, 0.5 * (1 - math.cos(0.1 * math.pi * t)) + 0.02 * rng.standard_normal())
        true_rate = 0.05 * math.pi * math.sin(0.1 * math.pi * t)
        kf_err.append(kf.update(0.01 if k else 0.0, p).heave_rate_m_s - true_rate)
        fd_err.append(fd.update(0.01 if k else 0.0, p).heave_rate_m_s - true_rate)
    kf_rms = float(np.sqrt(np.mean(np.square(kf_err[500:]))))
    fd_rms = float(np.sqrt(np.mean(np.square(fd_err[500:]))))
    assert fd_rms == pytest.approx(math.sqrt(2) * 0.02 / 0.01, rel=0.1)  # sqrt(2) sigma / dt
    assert kf_rms < fd_rms / 100.0
