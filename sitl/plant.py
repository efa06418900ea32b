"""Heave dynamics of the vehicle, eq. (1) of the paper, integrated with fixed-step RK4.

Frame: z is depth, positive down (NED), in metres; heave rate and acceleration are its time
derivatives. Forces are along +z (down): thrust ``u`` > 0 pushes the vehicle deeper.

    m(t) z'' + c(t) z'|z'| + d + b = u                                      # eq. (1)

The paper prints ``c z'|z|``; quadratic (Morison) damping is ``c z'|z'|`` (docs/derivations.md,
interpretation I1). ``b`` is the net buoyancy force (N, positive = positively buoyant, i.e. it
pushes up, towards -z); the paper has none (b = 0).

Two integrators of the same RK4 scheme live here:

* :meth:`HeavePlant.step`, one step at a time, evaluating m(t) and c(t) at t, t + dt/2, t + dt
  with :meth:`PlantParams.mass_at` / :meth:`PlantParams.drag_at`: the reference implementation;
* :func:`rk4_hold`, the fused hot path :class:`~sitl.sim.VehicleSim` runs (both the SITL process
  and the in-process runner): many steps under a constant force, locals only, with m and c read
  from a precomputed half-tick grid (:func:`stage_grid`, tick k's stages at (2k, 2k+1, 2k+2) /
  (2 rate)). The arithmetic of a step is the same as :meth:`HeavePlant.step`'s; only the stage
  times can differ from ``t + dt/2`` and ``t + dt`` in their last bit, so the two agree exactly
  when m and c are constant and to ~1e-14 of each quantity's range otherwise
  (tests/test_fast_paths.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from depthpilot.config import require


@dataclass(frozen=True, kw_only=True, slots=True)
class PlantParams:
    """Heave plant parameters. Paper values: m = 55 kg, c = 250 kg/m, +-10 % at 0.05 Hz."""

    mass_kg: float = 55.0
    """Rigid-body plus added mass m (kg)."""
    drag_kg_m: float = 250.0
    """Quadratic damping coefficient c (kg/m)."""
    mass_variation: float = 0.1
    """Relative amplitude a_m of m(t) = m (1 + a_m sin(2 pi f_m t)); 0 disables."""
    mass_variation_freq_hz: float = 0.05
    """f_m (Hz); the paper's sin(0.1 pi t) is 0.05 Hz."""
    drag_variation: float = 0.1
    """Relative amplitude a_c of c(t) = c (1 + a_c sin(2 pi f_c t)); 0 disables."""
    drag_variation_freq_hz: float = 0.05
    """f_c (Hz)."""
    net_buoyancy_n: float = 0.0
    """Net buoyancy b (N), positive pushes up (towards the surface)."""
    physics_rate_hz: float = 1000.0
    """RK4 step rate (Hz)."""

    def __post_init__(self) -> None:
        require(self.mass_kg > 0, "mass_kg must be > 0")
        require(self.drag_kg_m >= 0, "drag_kg_m must be >= 0")
        require(0 <= self.mass_variation < 1, "mass_variation must be in [0, 1)")
        require(0 <= self.drag_variation < 1, "drag_variation must be in [0, 1)")
        require(self.mass_variation_freq_hz >= 0, "mass_variation_freq_hz must be >= 0")
        require(self.drag_variation_freq_hz >= 0, "drag_variation_freq_hz must be >= 0")
        require(math.isfinite(self.net_buoyancy_n), "net_buoyancy_n must be finite")
        require(10 <= self.physics_rate_hz <= 100_000, "physics_rate_hz must be in [10, 100000]")

    def mass_at(self, time_s: float) -> float:
        """m(t) (kg)."""
        w = 2.0 * math.pi * self.mass_variation_freq_hz
        return self.mass_kg * (1.0 + self.mass_variation * math.sin(w * time_s))

    def drag_at(self, time_s: float) -> float:
        """c(t) (kg/m)."""
        w = 2.0 * math.pi * self.drag_variation_freq_hz
        return self.drag_kg_m * (1.0 + self.drag_variation * math.sin(w * time_s))


@dataclass(frozen=True, slots=True)
class TrueState:
    """Ground truth of the heave channel at ``time_s``; z positive down (m, m/s, m/s^2)."""

    time_s: float
    depth_m: float
    heave_rate_m_s: float
    heave_accel_m_s2: float


class HeavePlant:
    """Integrates eq. (1) with RK4; thrust and disturbance are held constant over a step."""

    def __init__(self, params: PlantParams, *, depth_m: float = 0.0, heave_rate_m_s: float = 0.0,
                 time_s: float = 0.0) -> None:
        self.params = params
        self.time_s = time_s
        self.depth_m = depth_m
        self.heave_rate_m_s = heave_rate_m_s
        self.heave_accel_m_s2 = self.acceleration(time_s, heave_rate_m_s, 0.0, 0.0)

    def acceleration(self, time_s: float, heave_rate_m_s: float, thrust_n: float,
                     disturbance_n: float) -> float:
        """z'' from eq. (1): (u - c(t) z'|z'| - d - b) / m(t) (m/s^2)."""
        p = self.params
        drag_n = p.drag_at(time_s) * heave_rate_m_s * abs(heave_rate_m_s)
        return (thrust_n - drag_n - disturbance_n + (-p.net_buoyancy_n)) / p.mass_at(time_s)

    def step(self, dt_s: float, thrust_n: float, disturbance_n: float) -> None:
        """Advance by ``dt_s`` seconds with classical fourth-order Runge-Kutta.

        m(t) and c(t) are evaluated once at each of the three distinct stage times t, t + dt/2
        and t + dt. The reference implementation: the simulator runs the same arithmetic fused
        over many steps (:func:`rk4_hold`).
        """
        p = self.params
        t, z, w = self.time_s, self.depth_m, self.heave_rate_m_s
        h = 0.5 * dt_s
        force = thrust_n - disturbance_n - p.net_buoyancy_n
        m0, m1, m2 = p.mass_at(t), p.mass_at(t + h), p.mass_at(t + dt_s)
        c0, c1, c2 = p.drag_at(t), p.drag_at(t + h), p.drag_at(t + dt_s)
        a1 = (force - c0 * w * abs(w)) / m0
        w2 = w + h * a1
        a2 = (force - c1 * w2 * abs(w2)) / m1
        w3 = w + h * a2
        a3 = (force - c1 * w3 * abs(w3)) / m1
        w4 = w + dt_s * a3
        a4 = (force - c2 * w4 * abs(w4)) / m2
        self.depth_m = z + dt_s / 6.0 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        w_new = w + dt_s / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        self.heave_rate_m_s = w_new
        self.time_s = t + dt_s
        # Acceleration at the end of the step under the same inputs (ground truth for logs).
        self.heave_accel_m_s2 = (force - c2 * w_new * abs(w_new)) / m2

    def truth(self) -> TrueState:
        """Current ground truth."""
        return TrueState(self.time_s, self.depth_m, self.heave_rate_m_s, self.heave_accel_m_s2)


Stages = tuple[float, float, float, float]
"""m and c at a step's midpoint and end: (m(t + dt/2), m(t + dt), c(t + dt/2), c(t + dt))."""


def _varying(mean: float, amplitude: float, freq_hz: float, times_s: np.ndarray,
             sines: dict[float, np.ndarray]) -> list[float]:
    """``mean (1 + amplitude sin(2 pi f t))`` at ``times_s``, bit for bit as :meth:`PlantParams.mass_at`.

    The sines come from :func:`math.sin`, the C library's scalar sin that ``mass_at`` calls too
    (numpy's vectorized sin may pick a SIMD kernel per CPU and differ in the last bit); the rest
    is numpy elementwise float64 arithmetic in the same order as the scalar expression, which
    IEEE 754 rounds identically.
    """
    w = 2.0 * math.pi * freq_hz
    if amplitude == 0.0 or w == 0.0:  # amplitude * sin(w t) is +-0: m(t) is the constant below
        return [mean * (1.0 + amplitude * 0.0)] * times_s.size
    s = sines.get(w)
    if s is None:
        s = sines[w] = np.fromiter(map(math.sin, (w * times_s).tolist()), np.float64, times_s.size)
    values: list[float] = (mean * (1.0 + amplitude * s)).tolist()
    return values


@dataclass(frozen=True, slots=True)
class StageGrid:
    """m(t) and c(t) on the half-tick grid t_j = j / (2 rate) for ticks [first_tick, end_tick).

    Tick k's RK4 stages are at t_k, t_k + dt/2, t_k + dt, i.e. grid points 2k, 2k + 1, 2k + 2;
    a step's end values are the next step's start values. Each value is exactly
    ``params.mass_at(t_j)`` (``drag_at``).
    """

    first_tick: int
    end_tick: int
    mass_kg: list[float]
    """m at grid points 2 first_tick ... 2 end_tick."""
    drag_kg_m: list[float]
    stages: list[Stages]
    """Per tick: (m, m, c, c) at its midpoint and end, what :func:`rk4_hold` iterates over."""


def stage_grid(params: PlantParams, first_tick: int, ticks: int, rate_hz: float) -> StageGrid:
    """m and c at the stages of ticks ``first_tick`` .. ``first_tick + ticks - 1`` (:class:`StageGrid`)."""
    times_s = np.arange(2 * first_tick, 2 * (first_tick + ticks) + 1, dtype=np.float64) / (2.0 * rate_hz)
    sines: dict[float, np.ndarray] = {}
    m = _varying(params.mass_kg, params.mass_variation, params.mass_variation_freq_hz, times_s, sines)
    c = _varying(params.drag_kg_m, params.drag_variation, params.drag_variation_freq_hz, times_s, sines)
    stages = list(zip(m[1::2], m[2::2], c[1::2], c[2::2], strict=True))
    return StageGrid(first_tick, first_tick + ticks, m, c, stages)


def rk4_hold(depth_m: float, heave_rate_m_s: float, force_n: float, mass_kg: float, drag_kg_m: float,
             stages: list[Stages], dt_s: float) -> tuple[float, float]:
    """(z, z') after ``len(stages)`` RK4 steps of ``dt_s`` under the constant net ``force_n``.

    ``force_n`` is u - d - b (N); ``mass_kg``, ``drag_kg_m`` are m and c at the first step's
    start, ``stages`` the rest (:class:`StageGrid`). The same arithmetic as
    :meth:`HeavePlant.step`, locals only. ``c w|w|`` is written ``c w w`` with the sign folded
    into the subtraction (cheaper than ``abs``), which IEEE 754 makes exact but for the sign of a
    zero: ``(c w)|w|`` is ``-((c w) w)`` for w < 0.
    """
    z, w, f, m0, c0 = depth_m, heave_rate_m_s, force_n, mass_kg, drag_kg_m
    h = 0.5 * dt_s
    dt6 = dt_s / 6.0
    for m1, m2, c1, c2 in stages:
        a1 = ((f - c0 * w * w) if w >= 0.0 else (f + c0 * w * w)) / m0
        w2 = w + h * a1
        a2 = ((f - c1 * w2 * w2) if w2 >= 0.0 else (f + c1 * w2 * w2)) / m1
        w3 = w + h * a2
        a3 = ((f - c1 * w3 * w3) if w3 >= 0.0 else (f + c1 * w3 * w3)) / m1
        w4 = w + dt_s * a3
        a4 = ((f - c2 * w4 * w4) if w4 >= 0.0 else (f + c2 * w4 * w4)) / m2
        z = z + dt6 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        w = w + dt6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        m0, c0 = m2, c2
    return z, w
