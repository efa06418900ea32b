"""Controller interface and shared helpers.

Every controller is a class ``Controller(params, model)`` with ``update(dt_s, estimate,
reference) -> ControlOutput`` and ``reset()``; it is listed once, in ``autopilot/registry.py``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Protocol

from autopilot.types import ControlOutput, Reference, StateEstimate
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
from depthpilot.wire import float32, thrust_n_to_wire_control


@functools.cache
def _curve(table: str, supply_v: float, count: int, deadband_us: float) -> CurveThrust:
    return CurveThrust(load_table(table), supply_v, count=count, deadband_us=deadband_us)


@dataclass(frozen=True, kw_only=True, slots=True)
class ModelParams:
    """The autopilot's model of the vehicle (its ``--vehicle``; paper: m and c perfectly known).

    The nominal plant of eq. (1) with a real vehicle's terms (V1, fully submerged): every
    controller's equivalent control, the governor's virtual vehicle and the input-aware estimators
    use it, and it may be wrong (campaign factors change the plant, never this). Its thrusters
    turn a desired force into the wire's normalized command (:meth:`command_for`) through the
    model's own copy of the thrust curve at the model's supply voltage.
    """

    mass_kg: float = 55.0
    """m^: rigid plus added mass (kg)."""
    drag_kg_m: float = 250.0
    """c^: quadratic damping (kg/m)."""
    linear_drag_kg_s: float = 0.0
    """d_l^: linear damping (kg/s)."""
    net_buoyancy_n: float = 0.0
    """b^: net buoyancy fully submerged (N, + up): the hover thrust is +b^."""
    thrust_limit_n: float = 100.0
    """Cap on the thrust command in either direction (N); the thrusters' own limits apply too."""
    full_thrust_n: float = 100.0
    """Linear thrusters: the thrust at a normalized command of 1 (N)."""
    thruster_kind: ThrusterKind = ThrusterKind.LINEAR
    thruster_table: str = "t200-2019"
    """Curve thrusters: the table (``depthpilot/components/<table>.csv``)."""
    thruster_count: int = 1
    supply_v: float = 14.8
    """Curve thrusters: the supply voltage the model assumes (V); the real one may differ."""
    deadband_us: float = ESC_DEADBAND_US
    deadband_compensation: bool = True
    """Curve thrusters: invert the curve (past its zero band) for the command; off: the command is
    linear in force up to the curve's maxima, as ArduSub's mixer is (MOT_THST_EXPO unused)."""
    thrust_gain_down: float = 1.0
    """The thrusters' force pushing down relative to their curve (or ``full_thrust_n``), as an
    identified vehicle file gives it (docs/identification.md)."""
    thrust_gain_up: float = 1.0
    """The same pushing up."""

    def __post_init__(self) -> None:
        require(0 < self.thrust_gain_down < math.inf and 0 < self.thrust_gain_up < math.inf,
                "thrust_gain_down and thrust_gain_up must be finite and > 0")
        require(self.full_thrust_n > 0, "full_thrust_n must be > 0")
        require(self.thruster_kind is not ThrusterKind.LINEAR
                or self.thrust_limit_n <= self.full_thrust_n * max(1.0, self.thrust_gain_down,
                                                                   self.thrust_gain_up),
                "thrust_limit_n must be <= full_thrust_n (times the larger thrust gain)")
        require(self.mass_kg > 0, "mass_kg must be > 0")
        require(self.drag_kg_m >= 0, "drag_kg_m must be >= 0")
        require(self.linear_drag_kg_s >= 0, "linear_drag_kg_s must be >= 0")
        require(math.isfinite(self.net_buoyancy_n), "net_buoyancy_n must be finite")
        require(self.thrust_limit_n > 0, "thrust_limit_n must be > 0")
        require(1 <= self.thruster_count <= 16, "thruster_count must be in [1, 16]")
        if self.thruster_kind is ThrusterKind.CURVE:
            try:
                self.thrust_map()
            except ValueError as exc:
                require(False, str(exc))

    def thrust_map(self) -> ThrustMap:
        """The model's thrusters: command <-> steady force (N, + down)."""
        if self.thruster_kind is ThrusterKind.LINEAR:
            return scaled(LinearThrust(self.full_thrust_n), self.thrust_gain_down, self.thrust_gain_up)
        return scaled(_curve(self.thruster_table, self.supply_v, self.thruster_count, self.deadband_us),
                      self.thrust_gain_down, self.thrust_gain_up)

    @property
    def _ideal(self) -> bool:
        """Linear thrusters at their full scale both ways (the paper's): the original arithmetic."""
        return (self.thruster_kind is ThrusterKind.LINEAR and self.thrust_gain_down == 1.0
                and self.thrust_gain_up == 1.0)

    @property
    def limit_down_n(self) -> float:
        """The largest thrust down the controllers may command (N): the cap, or the thrusters' maximum."""
        if self._ideal:
            return self.thrust_limit_n
        return min(self.thrust_limit_n, self.thrust_map().max_down_n)

    @property
    def limit_up_n(self) -> float:
        """The largest thrust up, as a magnitude (N)."""
        if self._ideal:
            return self.thrust_limit_n
        return min(self.thrust_limit_n, self.thrust_map().max_up_n)

    def command_for(self, thrust_n: float) -> float:
        """The wire's normalized command (float32 in [-1, 1]) for the force ``thrust_n`` (N, + down),
        through the model's thrusters; non-finite force as 0."""
        if self._ideal:
            return thrust_n_to_wire_control(thrust_n, self.full_thrust_n)
        if not math.isfinite(thrust_n):
            return 0.0
        tm = self.thrust_map()
        if self.deadband_compensation or self.thruster_kind is ThrusterKind.LINEAR:
            return float32(tm.command_for(thrust_n))
        full = tm.max_down_n if thrust_n > 0.0 else tm.max_up_n
        return float32(max(-1.0, min(1.0, thrust_n / full)))

    def thrust_for(self, command: float) -> float:
        """The force (N) the model expects from ``command``: what an input-aware estimator is told
        when a controller commands the thrusters directly (the ``ardusub`` one)."""
        return self.thrust_map().thrust_n(command)

    def hold_n(self, rate_m_s: float) -> float:
        """The model's thrust to hold ``rate_m_s`` steady (N): c^ w|w| + d_l^ w + b^ (the
        equivalent control's plant part; paper: c^ w|w|)."""
        out = self.drag_kg_m * rate_m_s * abs(rate_m_s)
        if self.linear_drag_kg_s:
            out += self.linear_drag_kg_s * rate_m_s
        if self.net_buoyancy_n:
            out += self.net_buoyancy_n
        return out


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


def clip_thrust(value: float, model: ModelParams) -> float:
    """A thrust demand (N) clipped to the model's limits, [-limit_up_n, limit_down_n] (for symmetric
    linear thrusters exactly :func:`clip` with ``thrust_limit_n``)."""
    up, down = model.limit_up_n, model.limit_down_n
    return -up if value < -up else (down if value > down else value)


def feedforward_n(model: ModelParams, reference: Reference) -> float:
    """The reference's model thrust m^ z_d'' + c^ z_d'|z_d'| (+ d_l^ z_d' + b^) (N): the part the
    low-pass skips."""
    rate = reference.rate_m_s
    out = model.mass_kg * reference.accel_m_s2 + model.drag_kg_m * rate * abs(rate)
    if model.linear_drag_kg_s:
        out += model.linear_drag_kg_s * rate
    if model.net_buoyancy_n:
        out += model.net_buoyancy_n
    return out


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
