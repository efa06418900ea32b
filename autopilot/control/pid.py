"""PID cascade like ArduSub's depth hold: depth P -> heave-rate PID -> thrust.

ArduSub's AC_PosControl turns the depth error into a climb-rate target with a P gain
(PSC_POSZ_P), the rate error into an acceleration target (PSC_VELZ_P), then into throttle
(PSC_ACCZ_P/I/D). We keep its structure in SI units, with the controller's nominal mass
turning the acceleration demand into force so the gains are mass-independent:

    w_t = z_d' + kp_depth (z_d - z),  clipped to the ascent/descent rate limits
    a_t = z_d'' + kp_rate e_w + ki_rate int(e_w) dt + kd_rate de_w/dt,   e_w = w_t - z'
    u   = m a_t  (+ c z'|z'| when drag_feedforward)

Anti-windup: the integrator does not integrate while the output is saturated in the direction
the error would push it (conditional integration), and it is clamped to ``integrator_limit_n``.
The derivative acts on the measured rate error through a first-order filter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.control.base import ModelParams, clip
from autopilot.types import ControlOutput, Reference, StateEstimate
from depthpilot.config import require


@dataclass(frozen=True, kw_only=True, slots=True)
class PidParams:
    """Cascade gains (SI)."""

    kp_depth_per_s: float = 1.0
    kp_rate_per_s: float = 3.0
    ki_rate_per_s2: float = 1.0
    kd_rate: float = 0.0
    derivative_cutoff_hz: float = 5.0
    max_descent_rate_m_s: float = 0.5
    max_ascent_rate_m_s: float = 0.5
    integrator_limit_n: float = 50.0
    drag_feedforward: bool = False

    def __post_init__(self) -> None:
        require(self.kp_depth_per_s >= 0, "kp_depth_per_s must be >= 0")
        require(self.kp_rate_per_s >= 0, "kp_rate_per_s must be >= 0")
        require(self.ki_rate_per_s2 >= 0, "ki_rate_per_s2 must be >= 0")
        require(self.kd_rate >= 0, "kd_rate must be >= 0")
        require(self.derivative_cutoff_hz > 0, "derivative_cutoff_hz must be > 0")
        require(self.max_descent_rate_m_s > 0 and self.max_ascent_rate_m_s > 0,
                "rate limits must be > 0")
        require(self.integrator_limit_n >= 0, "integrator_limit_n must be >= 0")


class PidCascadeController:
    """Depth P over heave-rate PID; see the module docstring."""

    def __init__(self, params: PidParams, model: ModelParams) -> None:
        self.params = params
        self.model = model
        self.reset()

    def reset(self) -> None:
        self.integrator_n = 0.0
        self._last_rate_err: float | None = None
        self._deriv = 0.0

    def update(self, estimate: StateEstimate, reference: Reference, dt_s: float) -> ControlOutput:
        p, m = self.params, self.model
        depth_err = reference.depth_m - estimate.depth_m
        rate_target = reference.rate_m_s + p.kp_depth_per_s * depth_err
        rate_target = max(-p.max_ascent_rate_m_s, min(p.max_descent_rate_m_s, rate_target))
        rate_err = rate_target - estimate.heave_rate_m_s
        if p.kd_rate > 0.0 and self._last_rate_err is not None and dt_s > 0.0:
            raw = (rate_err - self._last_rate_err) / dt_s
            a = 1.0 - math.exp(-2.0 * math.pi * p.derivative_cutoff_hz * dt_s)
            self._deriv += a * (raw - self._deriv)
        self._last_rate_err = rate_err
        accel_target = reference.accel_m_s2 + p.kp_rate_per_s * rate_err + p.kd_rate * self._deriv
        w = estimate.heave_rate_m_s
        base_n = m.mass_kg * accel_target + (m.drag_kg_m * w * abs(w) if p.drag_feedforward else 0.0)
        demand = base_n + self.integrator_n
        thrust = clip(demand, m.thrust_limit_n)
        saturated = thrust != demand
        step_n = m.mass_kg * p.ki_rate_per_s2 * rate_err * dt_s
        pushing_further = saturated and (step_n > 0.0) == (demand > 0.0)
        if not pushing_further:
            self.integrator_n = clip(self.integrator_n + step_n, p.integrator_limit_n)
        return ControlOutput(thrust, demand, saturated, -depth_err, -rate_err,
                             p.kp_rate_per_s, p.ki_rate_per_s2, self.integrator_n, 0.0)
