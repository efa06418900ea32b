"""Heave plant against closed forms, and RK4's error order."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sitl.plant import HeavePlant, PlantParams


def test_constant_force_without_drag_is_a_parabola() -> None:
    params = PlantParams(drag_kg_m=0.0, mass_variation=0.0, drag_variation=0.0)
    plant = HeavePlant(params, depth_m=2.0, heave_rate_m_s=0.1)
    u, dt = 11.0, 1e-3
    for _ in range(5000):
        plant.step(dt, u, 0.0)
    t = 5.0
    expected = 2.0 + 0.1 * t + 0.5 * (u / 55.0) * t * t
    assert plant.time_s == pytest.approx(t, abs=1e-9)
    assert plant.depth_m == pytest.approx(expected, abs=1e-9)
    assert plant.heave_rate_m_s == pytest.approx(0.1 + u / 55.0 * t, abs=1e-12)


@pytest.mark.parametrize("thrust_n", [25.0, -9.0])
def test_terminal_velocity_is_sqrt_u_over_c(still_water: PlantParams, thrust_n: float) -> None:
    plant = HeavePlant(still_water)
    for _ in range(30_000):  # 30 s: about 80 time constants m / (2 c v_t)
        plant.step(1e-3, thrust_n, 0.0)
    v_t = math.copysign(math.sqrt(abs(thrust_n) / 250.0), thrust_n)
    assert plant.heave_rate_m_s == pytest.approx(v_t, rel=1e-9)
    assert plant.heave_accel_m_s2 == pytest.approx(0.0, abs=1e-9)


def test_drag_only_decay_matches_closed_form(still_water: PlantParams) -> None:
    # m w' = -c w|w|  =>  w(t) = w0 / (1 + c w0 t / m) for w0 > 0.
    plant = HeavePlant(still_water, heave_rate_m_s=0.8)
    for _ in range(4000):
        plant.step(1e-3, 0.0, 0.0)
    w0, t = 0.8, 4.0
    assert plant.heave_rate_m_s == pytest.approx(w0 / (1 + 250.0 * w0 * t / 55.0), rel=1e-10)
    assert plant.depth_m == pytest.approx(55.0 / 250.0 * math.log1p(250.0 * w0 * t / 55.0), rel=1e-10)


def test_disturbance_and_buoyancy_signs() -> None:
    # + thrust pushes down; + disturbance and + net buoyancy push up (z positive down).
    params = PlantParams(mass_variation=0.0, drag_variation=0.0, net_buoyancy_n=2.0)
    plant = HeavePlant(params)
    assert plant.acceleration(0.0, 0.0, 10.0, 3.0) == pytest.approx((10.0 - 3.0 - 2.0) / 55.0)


def test_parameter_variation_is_the_papers() -> None:
    p = PlantParams()
    t = 3.7
    assert p.mass_at(t) == pytest.approx(55.0 * (1 + 0.1 * math.sin(0.1 * math.pi * t)), rel=1e-14)
    assert p.drag_at(t) == pytest.approx(250.0 * (1 + 0.1 * math.sin(0.1 * math.pi * t)), rel=1e-14)


def _final_error(dt_s: float, reference: np.ndarray) -> float:
    params = PlantParams()  # time-varying m and c: a non-trivial, non-autonomous ODE
    plant = HeavePlant(params, depth_m=0.0, heave_rate_m_s=0.6)
    for _ in range(round(2.0 / dt_s)):
        plant.step(dt_s, 20.0, 0.0)
    return float(np.hypot(plant.depth_m - reference[0], plant.heave_rate_m_s - reference[1]))


def test_rk4_global_error_is_fourth_order() -> None:
    params = PlantParams()

    def rhs(t: float, x: np.ndarray) -> list[float]:
        w = x[1]
        return [w, (20.0 - params.drag_at(t) * w * abs(w)) / params.mass_at(t)]

    ref = solve_ivp(rhs, (0.0, 2.0), [0.0, 0.6], method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    errors = [_final_error(dt, ref) for dt in (0.04, 0.02, 0.01)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(3.7 < order < 4.3 for order in orders), orders
