"""Conventional sliding-mode control with a boundary layer, eqs. (2)-(7)."""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.control.base import ModelParams, clip, sat
from autopilot.types import ControlOutput, Reference, StateEstimate
from depthpilot.config import require


@dataclass(frozen=True, kw_only=True, slots=True)
class SmcParams:
    """Paper values: K = 13 N, phi = 0.01 m/s, lambda = 0.6 1/s."""

    gain_n: float = 13.0
    """Switching gain K (N)."""
    boundary_layer_m_s: float = 0.01
    """Boundary-layer thickness phi, in units of s (m/s)."""
    lambda_per_s: float = 0.6
    """Sliding-surface slope lambda (1/s)."""

    def __post_init__(self) -> None:
        require(self.gain_n >= 0, "gain_n must be >= 0")
        require(self.boundary_layer_m_s > 0, "boundary_layer_m_s must be > 0")
        require(self.lambda_per_s > 0, "lambda_per_s must be > 0")


class SlidingModeController:
    """``u = c z'|z'| + m (z_d'' - lambda z~') - K sat(s / phi)``, eq. (6).

    The paper prints ``c z'|z|`` and ``lambda z'`` in eq. (6); eq. (4) and the error dynamics
    (20) show the intent, ``c z'|z'|`` and ``lambda z~'`` (docs/derivations.md, I1 and I2).
    Stateless, so saturation needs no anti-windup.
    """

    def __init__(self, params: SmcParams, model: ModelParams) -> None:
        self.params = params
        self.model = model

    def reset(self) -> None:
        """Nothing to reset."""

    def update(self, estimate: StateEstimate, reference: Reference, dt_s: float) -> ControlOutput:
        p, m = self.params, self.model
        w = estimate.heave_rate_m_s
        err_m = estimate.depth_m - reference.depth_m  # eq. (3)
        err_rate = w - reference.rate_m_s  # eq. (19)
        s = err_rate + p.lambda_per_s * err_m  # eq. (2)
        demand = (m.drag_kg_m * w * abs(w)
                  + m.mass_kg * (reference.accel_m_s2 - p.lambda_per_s * err_rate)
                  - p.gain_n * sat(s / p.boundary_layer_m_s))  # eq. (6)
        thrust = clip(demand, m.thrust_limit_n)
        s_dot = estimate.heave_accel_m_s2 - reference.accel_m_s2 + p.lambda_per_s * err_rate
        return ControlOutput(thrust, demand, thrust != demand, s, s_dot, p.gain_n, 0.0, 0.0, 0.0)
