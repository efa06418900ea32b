"""Controller interface and shared helpers.

Every controller is a class ``Controller(params, model)`` with ``update(dt_s, estimate,
reference) -> ControlOutput`` and ``reset()``; it is listed once, in ``autopilot/registry.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from autopilot.types import ControlOutput, Reference, StateEstimate
from depthpilot.config import require


@dataclass(frozen=True, kw_only=True, slots=True)
class ModelParams:
    """The controller's nominal model of eq. (1) (paper: m and c perfectly known)."""

    mass_kg: float = 55.0
    drag_kg_m: float = 250.0
    thrust_limit_n: float = 100.0
    """Saturation of the thrust command (N); at most ``full_thrust_n``."""
    full_thrust_n: float = 100.0
    """Thrust at a normalized command of 1 (N): the thruster's full scale, for the wire."""

    def __post_init__(self) -> None:
        require(self.full_thrust_n > 0, "full_thrust_n must be > 0")
        require(self.thrust_limit_n <= self.full_thrust_n, "thrust_limit_n must be <= full_thrust_n")
        require(self.mass_kg > 0, "mass_kg must be > 0")
        require(self.drag_kg_m >= 0, "drag_kg_m must be >= 0")
        require(self.thrust_limit_n > 0, "thrust_limit_n must be > 0")


class DepthController(Protocol):
    """One control step: thrust (N, + down) for ``estimate`` against ``reference``."""

    def update(self, dt_s: float, estimate: StateEstimate, reference: Reference) -> ControlOutput:
        ...

    def reset(self) -> None:
        """Forget internal state (integrators, adaptive gains) as at start-up."""


def sat(x: float) -> float:
    """Saturation function of eq. (7): x clipped to [-1, 1]."""
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


def clip(value: float, limit: float) -> float:
    """``value`` clipped to [-limit, limit]."""
    return -limit if value < -limit else (limit if value > limit else value)


def feedforward_n(model: ModelParams, reference: Reference) -> float:
    """The reference's model thrust m^ z_d'' + c^ z_d'|z_d'| (N): the part the low-pass skips."""
    rate = reference.rate_m_s
    return model.mass_kg * reference.accel_m_s2 + model.drag_kg_m * rate * abs(rate)


class FeedbackLowPass:
    """First-order low-pass on the feedback part of a thrust demand (docs/tuned.md, eq. C3).

    ``u = u_ff + f``, ``f' = (u_raw - u_ff - f) / tau`` (exact discretization for held input),
    with ``u_ff`` from :func:`feedforward_n`: the noise-free feed-forward passes unfiltered, the
    noisy feedback is smoothed. ``tau_s = 0`` is off (the demand passes unchanged). The first
    step after a reset passes the feedback unfiltered.
    """

    def __init__(self, tau_s: float) -> None:
        self.tau_s = tau_s
        self.reset()

    def reset(self) -> None:
        self._feedback_n: float | None = None

    def apply(self, dt_s: float, demand_n: float, feedforward: float) -> float:
        """The filtered demand (N) for the raw ``demand_n``."""
        if self.tau_s <= 0.0:
            return demand_n
        raw = demand_n - feedforward
        if self._feedback_n is None or dt_s <= 0.0:
            self._feedback_n = raw
        else:
            self._feedback_n += (1.0 - math.exp(-dt_s / self.tau_s)) * (raw - self._feedback_n)
        return feedforward + self._feedback_n
