"""Thruster limits and response; disturbance bounds, window, hold and reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.disturbance import Disturbance, DisturbanceParams
from sitl.thruster import Thruster, ThrusterParams


def test_thruster_saturates_and_scales() -> None:
    th = Thruster(ThrusterParams(max_thrust_n=80.0))
    assert th.step(1e-3, 0.25) == pytest.approx(20.0)
    assert th.step(1e-3, 3.0) == pytest.approx(80.0)
    assert th.step(1e-3, -7.0) == pytest.approx(-80.0)
    assert th.step(1e-3, math.nan) == 0.0


def test_thruster_first_order_lag_matches_exponential() -> None:
    th = Thruster(ThrusterParams(max_thrust_n=100.0, time_constant_s=0.2))
    for _ in range(300):
        th.step(1e-3, 0.5)
    assert th.thrust_n == pytest.approx(50.0 * (1 - math.exp(-0.3 / 0.2)), rel=1e-12)


def test_thruster_rate_limit() -> None:
    th = Thruster(ThrusterParams(max_thrust_n=100.0, rate_limit_n_s=200.0))
    forces = [th.step(1e-3, 1.0) for _ in range(600)]
    assert forces[99] == pytest.approx(20.0)  # 200 N/s for 0.1 s
    assert forces[-1] == pytest.approx(100.0)
    assert max(np.diff(forces)) <= 0.2 + 1e-12


def test_disturbance_bounds_window_hold_and_statistics() -> None:
    dist = Disturbance(DisturbanceParams(amplitude_n=1.0, hold_s=0.1, start_s=15.0, stop_s=35.0, seed=4))
    t = np.arange(0.0, 40.0, 1e-3)
    d = np.array([dist.force_n(x) for x in t])
    assert np.all(d[t < 15.0] == 0.0) and np.all(d[t >= 35.0] == 0.0)
    active = d[(t >= 15.0) & (t < 35.0)]
    assert np.max(np.abs(active)) <= 1.0
    held = active.reshape(200, 100)  # 200 holds of 0.1 s at 1 kHz
    assert np.all(held == held[:, :1])
    values = held[:, 0]
    assert abs(values.mean()) < 3 * math.sqrt(1 / 3 / 200)  # uniform: mean 0, var 1/3
    assert values.var() == pytest.approx(1 / 3, rel=0.25)


def test_disturbance_is_reproducible_and_independent_of_sampling() -> None:
    params = DisturbanceParams(seed=9)
    fine = Disturbance(params)
    coarse = Disturbance(params)
    fine_values = {ms: fine.force_n(ms / 1000.0) for ms in range(15_000, 35_000)}
    for ms in range(15_000, 35_000, 50):
        assert coarse.force_n(ms / 1000.0) == fine_values[ms]
    other = Disturbance(DisturbanceParams(seed=10))
    assert other.force_n(20.0) != fine.force_n(20.0)
