"""Depth trajectories: waypoints (depth, hold) joined by smooth transitions.

Each transition from z0 to z1 over T seconds follows a normalized blend b(tau), tau = t / T:

* ``COSINE``: b = (1 - cos(pi tau)) / 2. Peak rate pi |dz| / (2T), peak acceleration
  pi^2 |dz| / (2 T^2). The paper's ``z_d = 0.5 (1 - cos(0.1 pi t))`` is this blend between 0 and
  1 m with T = 10 s, repeated (see :func:`paper_trajectory`). Acceleration jumps at the ends.
* ``MINIMUM_JERK``: b = 10 tau^3 - 15 tau^4 + 6 tau^5. Peak rate 1.875 |dz| / T, peak
  acceleration (10 / sqrt(3)) |dz| / T^2; rate and acceleration are continuous everywhere.

T is the shortest duration that respects the descent / ascent rate limit and the acceleration
limit, unless a waypoint sets its own (which must respect them too). Depth is positive down.
"""

from __future__ import annotations

import bisect
import dataclasses
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from autopilot.types import Reference
from depthpilot.config import ConfigError, require


class TrajectoryError(ValueError):
    """A waypoint list cannot be flown within the limits."""


class Blend(enum.Enum):
    """Shape of a transition between two depths."""

    COSINE = "cosine"
    MINIMUM_JERK = "minimum_jerk"


# (peak rate, peak acceleration) of each normalized blend, per unit depth change and T = 1 s.
_PEAKS = {Blend.COSINE: (math.pi / 2.0, math.pi**2 / 2.0),
          Blend.MINIMUM_JERK: (1.875, 10.0 / math.sqrt(3.0))}


@dataclass(frozen=True, kw_only=True, slots=True)
class TrajectoryLimits:
    """Kinematic limits of generated setpoints."""

    max_descent_rate_m_s: float = 0.5
    max_ascent_rate_m_s: float = 0.5
    max_accel_m_s2: float = 0.2
    blend: Blend = Blend.COSINE

    def __post_init__(self) -> None:
        require(self.max_descent_rate_m_s > 0, "max_descent_rate_m_s must be > 0")
        require(self.max_ascent_rate_m_s > 0, "max_ascent_rate_m_s must be > 0")
        require(self.max_accel_m_s2 > 0, "max_accel_m_s2 must be > 0")


@dataclass(frozen=True, kw_only=True, slots=True)
class Waypoint:
    """Go to ``depth_m`` (m, + down), then hold it for ``hold_s`` seconds.

    ``transition_s`` forces the transition duration (s); None picks the fastest within limits.
    ``rate_m_s`` caps the ascent/descent rate of this transition below the trajectory limits
    (MAV_CMD_DO_CHANGE_SPEED); None keeps the limits.
    """

    depth_m: float
    hold_s: float = 0.0
    transition_s: float | None = None
    rate_m_s: float | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.depth_m):
            raise ConfigError("waypoint depth must be finite")
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise ConfigError("waypoint hold must be finite and >= 0")
        if self.transition_s is not None and not (
                math.isfinite(self.transition_s) and self.transition_s > 0):
            raise ConfigError("waypoint transition time must be finite and > 0")
        if self.rate_m_s is not None and not (math.isfinite(self.rate_m_s) and self.rate_m_s > 0):
            raise ConfigError("waypoint rate must be finite and > 0")


@dataclass(frozen=True, slots=True)
class _Segment:
    t0_s: float
    t1_s: float
    z0_m: float
    z1_m: float


def transition_time_s(delta_m: float, limits: TrajectoryLimits) -> float:
    """Shortest transition duration (s) for a depth change ``delta_m`` within ``limits``."""
    if delta_m == 0.0:
        return 0.0
    rate_k, accel_k = _PEAKS[limits.blend]
    v_max = limits.max_descent_rate_m_s if delta_m > 0 else limits.max_ascent_rate_m_s
    return max(rate_k * abs(delta_m) / v_max, math.sqrt(accel_k * abs(delta_m) / limits.max_accel_m_s2))


class DepthTrajectory:
    """z_d(t), z_d'(t), z_d''(t) through waypoints, starting at ``start_depth_m`` at ``start_s``."""

    def __init__(self, start_depth_m: float, waypoints: Sequence[Waypoint],
                 limits: TrajectoryLimits | None = None, *, start_s: float = 0.0) -> None:
        self.limits = limits or TrajectoryLimits()
        self.start_s = start_s
        self.waypoints = tuple(waypoints)
        segments: list[_Segment] = []
        self._reached_s: list[float] = []
        t, z = start_s, start_depth_m
        for i, wp in enumerate(self.waypoints):
            delta = wp.depth_m - z
            limits = self.limits
            if wp.rate_m_s is not None:
                limits = dataclasses.replace(
                    limits, max_descent_rate_m_s=min(limits.max_descent_rate_m_s, wp.rate_m_s),
                    max_ascent_rate_m_s=min(limits.max_ascent_rate_m_s, wp.rate_m_s))
            needed = transition_time_s(delta, limits)
            duration = needed if wp.transition_s is None else wp.transition_s
            if duration < needed * (1.0 - 1e-9):
                raise TrajectoryError(
                    f"waypoint {i}: {abs(delta):.3f} m in {duration:.3f} s exceeds the rate or "
                    f"acceleration limit (needs >= {needed:.3f} s)")
            if duration > 0.0:
                segments.append(_Segment(t, t + duration, z, wp.depth_m))
            t += duration
            self._reached_s.append(t)
            if wp.hold_s > 0.0:
                segments.append(_Segment(t, t + wp.hold_s, wp.depth_m, wp.depth_m))
                t += wp.hold_s
            z = wp.depth_m
        self._segments = segments
        self._starts = [seg.t0_s for seg in segments]
        self.end_s = t
        self.final_depth_m = z
        self._shape = self.limits.blend

    def reached_s(self, index: int) -> float:
        """Time (s) at which the setpoint arrives at waypoint ``index``."""
        return self._reached_s[index]

    def sample(self, time_s: float) -> Reference:
        """Setpoint at ``time_s``; before the start it is the start depth, after the end the last."""
        if not self._segments or time_s >= self.end_s:
            return Reference(self.final_depth_m, 0.0, 0.0)
        if time_s < self.start_s:
            first = self._segments[0]
            return Reference(first.z0_m, 0.0, 0.0)
        seg = self._segments[bisect.bisect_right(self._starts, time_s) - 1]
        delta = seg.z1_m - seg.z0_m
        if delta == 0.0:
            return Reference(seg.z0_m, 0.0, 0.0)
        duration = seg.t1_s - seg.t0_s
        tau = (time_s - seg.t0_s) / duration
        if self._shape is Blend.COSINE:
            arg = math.pi * tau
            b, db, ddb = (0.5 * (1.0 - math.cos(arg)), 0.5 * math.pi * math.sin(arg),
                          0.5 * math.pi * math.pi * math.cos(arg))
        else:
            t2 = tau * tau
            b = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
            db = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
            ddb = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2)
        return Reference(seg.z0_m + delta * b, delta * db / duration,
                         delta * ddb / (duration * duration))


PAPER_HALF_PERIOD_S = 10.0


def paper_reference(time_s: float) -> Reference:
    """The paper's closed form z_d = 0.5 (1 - cos(0.1 pi t)) and its derivatives (reference)."""
    w = 0.1 * math.pi
    return Reference(0.5 * (1.0 - math.cos(w * time_s)), 0.5 * w * math.sin(w * time_s),
                     0.5 * w * w * math.cos(w * time_s))


def paper_trajectory(duration_s: float = 60.0) -> DepthTrajectory:
    """The paper's trajectory as waypoints: 0 -> 1 -> 0 m ... in 10 s cosine blends."""
    # One extra half-period so the setpoint is still moving at t = duration_s.
    count = math.ceil(duration_s / PAPER_HALF_PERIOD_S) + 1
    waypoints = [Waypoint(depth_m=float((i + 1) % 2), transition_s=PAPER_HALF_PERIOD_S)
                 for i in range(count)]
    limits = TrajectoryLimits(max_descent_rate_m_s=0.5, max_ascent_rate_m_s=0.5,
                              max_accel_m_s2=0.2, blend=Blend.COSINE)
    return DepthTrajectory(0.0, waypoints, limits)
