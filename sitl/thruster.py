"""The vertical thrusters: normalized command in [-1, 1] to heave force (N, positive down).

Two kinds (:class:`ThrusterKind`, the curves in :mod:`depthpilot.thrusters`):

* ``linear``: force = command x ``max_thrust_n``, symmetric and ideal (the paper's thruster);
* ``curve``: ``count`` table-driven thrusters (the T200, published bollard thrust vs PWM at
  10-20 V) at ``supply_v`` volts, with the ESC deadband, the table's zero band and its
  forward/reverse asymmetry. The supply voltage is a vehicle setting and a campaign factor; the
  battery's sag under load is not modelled (no published figure: docs/vehicles.md).

Either way an optional first-order lag (time constant ``time_constant_s``, exact discretization)
and slew-rate limit (``rate_limit_n_s``) act on the force; both 0 (off) by default.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from depthpilot.config import require
from depthpilot.thrusters import (
    ESC_DEADBAND_US,
    CurveThrust,
    LinearThrust,
    ThrusterKind,
    ThrustMap,
    load_table,
    scaled,
)


@functools.cache
def _curve(table: str, supply_v: float, count: int, deadband_us: float) -> CurveThrust:
    return CurveThrust(load_table(table), supply_v, count=count, deadband_us=deadband_us)


@dataclass(frozen=True, kw_only=True, slots=True)
class ThrusterParams:
    """The vertical thrusters: how command becomes force, and how fast it follows."""

    kind: ThrusterKind = ThrusterKind.LINEAR
    max_thrust_n: float = 100.0
    """``linear``: force at command +1 (N); command -1 gives -max_thrust_n."""
    table: str = "t200-2019"
    """``curve``: the thrust table (``depthpilot/components/<table>.csv``)."""
    count: int = 1
    """``curve``: vertical thrusters on the one heave command."""
    supply_v: float = 14.8
    """``curve``: supply voltage at the ESCs (V); Blue Robotics' 4S battery: 16.8 full, 14.8
    nominal, 12.0 empty."""
    deadband_us: float = ESC_DEADBAND_US
    """``curve``: ESC signal deadband around 1500 us (us)."""
    time_constant_s: float = 0.0
    """First-order lag time constant (s); 0 = no lag."""
    rate_limit_n_s: float = 0.0
    """Largest force slew rate (N/s); 0 = unlimited."""
    gain_down: float = 1.0
    """Force pushing down relative to the curve or ``max_thrust_n`` (a thruster off its datasheet)."""
    gain_up: float = 1.0
    """Force pushing up relative to the curve or ``max_thrust_n``."""

    def __post_init__(self) -> None:
        require(self.max_thrust_n > 0, "max_thrust_n must be > 0")
        require(self.time_constant_s >= 0, "time_constant_s must be >= 0")
        require(self.rate_limit_n_s >= 0, "rate_limit_n_s must be >= 0")
        require(1 <= self.count <= 16, "count must be in [1, 16]")
        require(0 <= self.deadband_us <= 400, "deadband_us must be in [0, 400]")
        require(0 < self.gain_down < math.inf and 0 < self.gain_up < math.inf,
                "gain_down and gain_up must be finite and > 0")
        if self.kind is ThrusterKind.CURVE:
            try:
                self.thrust_map()
            except ValueError as exc:
                require(False, str(exc))

    def thrust_map(self) -> ThrustMap:
        """Command <-> steady total force (N, + down) of these thrusters."""
        if self.kind is ThrusterKind.LINEAR:
            return scaled(LinearThrust(self.max_thrust_n), self.gain_down, self.gain_up)
        return scaled(_curve(self.table, self.supply_v, self.count, self.deadband_us), self.gain_down,
                      self.gain_up)


class Thruster:
    """Stateful thrusters stepped at the physics rate."""

    def __init__(self, params: ThrusterParams) -> None:
        self.params = params
        self.thrust_n = 0.0
        self._map = params.thrust_map()
        self._linear = params.kind is ThrusterKind.LINEAR and params.gain_down == params.gain_up == 1.0
        self._last_command = math.nan
        self._last_target = 0.0
        self._lag_dt = math.nan
        self._lag_gain = 0.0

    @property
    def lagged(self) -> bool:
        """Whether the force depends on the past (lag or slew): then it changes every tick."""
        p = self.params
        return p.time_constant_s > 0.0 or p.rate_limit_n_s > 0.0

    def target_n(self, command: float) -> float:
        """The steady force (N) for ``command`` (clipped to [-1, 1]; NaN counts as 0)."""
        if not math.isfinite(command):
            command = 0.0
        if self._linear:
            return max(-1.0, min(1.0, command)) * self.params.max_thrust_n
        if command != self._last_command:  # the curve is inverted once per new command
            self._last_command, self._last_target = command, self._map.thrust_n(command)
        return self._last_target

    def step(self, dt_s: float, command: float) -> float:
        """Apply normalized ``command`` for ``dt_s``; the force (N) over the step."""
        p = self.params
        target_n = self.target_n(command)
        if p.time_constant_s > 0.0:
            if dt_s != self._lag_dt:
                self._lag_dt, self._lag_gain = dt_s, 1.0 - math.exp(-dt_s / p.time_constant_s)
            target_n = self.thrust_n + (target_n - self.thrust_n) * self._lag_gain
        if p.rate_limit_n_s > 0.0:
            max_step = p.rate_limit_n_s * dt_s
            target_n = self.thrust_n + max(-max_step, min(max_step, target_n - self.thrust_n))
        self.thrust_n = target_n
        return target_n
