"""Vertical thruster: normalized command in [-1, 1] to heave force (N), positive down.

Optional first-order lag (time constant ``time_constant_s``, exact discretization) and slew-rate
limit (``rate_limit_n_s``); both 0 (off) by default, which makes force = command * max_thrust_n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from depthpilot.config import require


@dataclass(frozen=True, kw_only=True, slots=True)
class ThrusterParams:
    """Thruster limits and response."""

    max_thrust_n: float = 100.0
    """Force at command +1 (N); command -1 gives -max_thrust_n."""
    time_constant_s: float = 0.0
    """First-order lag time constant (s); 0 = no lag."""
    rate_limit_n_s: float = 0.0
    """Largest force slew rate (N/s); 0 = unlimited."""

    def __post_init__(self) -> None:
        require(self.max_thrust_n > 0, "max_thrust_n must be > 0")
        require(self.time_constant_s >= 0, "time_constant_s must be >= 0")
        require(self.rate_limit_n_s >= 0, "rate_limit_n_s must be >= 0")


class Thruster:
    """Stateful thruster model stepped at the physics rate."""

    def __init__(self, params: ThrusterParams) -> None:
        self.params = params
        self.thrust_n = 0.0

    def step(self, dt_s: float, command: float) -> float:
        """Apply normalized ``command`` (clipped to [-1, 1]; NaN counts as 0) for ``dt_s``."""
        p = self.params
        if not math.isfinite(command):
            command = 0.0
        target_n = max(-1.0, min(1.0, command)) * p.max_thrust_n
        if p.time_constant_s > 0.0:
            target_n = self.thrust_n + (target_n - self.thrust_n) * (
                1.0 - math.exp(-dt_s / p.time_constant_s))
        if p.rate_limit_n_s > 0.0:
            max_step = p.rate_limit_n_s * dt_s
            target_n = self.thrust_n + max(-max_step, min(max_step, target_n - self.thrust_n))
        self.thrust_n = target_n
        return target_n
