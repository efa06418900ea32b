"""The excitation mission (``depthpilot-ground identify plan``): what a flight must hold for every
parameter of :mod:`identify.model` to be identifiable, inside the vehicle's limits.

* a **hold** below the surface: the hover thrust is the net buoyancy (b, in the down-thrust unit);
* **descents and ascents at three speeds** (a quarter, a half and all of the plan's top speed):
  drag is odd in the rate and buoyancy is not, so both directions separate them; three speeds
  separate linear from quadratic damping (a line from a parabola); ascents need up-thrust, so
  they measure the up/down gain ratio;
* **short steps** at the top speed: the accelerations that measure the mass, and the fast command
  changes that measure the thruster lag and the sensor delay.

The top speed is 60 % of the slower of the vehicle's terminal speeds (full thrust up with its
buoyancy, full thrust down against it; from its file), so the thrusters never saturate at the
plan's speeds; every depth stays between ``start_depth_m`` (clear of the surface: two hull heights
and at least 1 m) and ``max_depth_m``. An autopilot whose own rate limit is lower flies the
faster legs at its limit: still identifiable as long as the three speeds differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from depthpilot.vehicle import VehicleSpec

TOP_SPEED_SHARE = 0.6
PLAN_ACCEL_M_S2 = 0.5
"""The trajectory acceleration limit to fly the plan with (TRAJ_ACC): the accelerations measure
the mass (at the presets' 0.1 m/s^2 its interval is 1.5 times wider: tools/identify_accel.py)."""
SPEED_SHARES = (0.25, 0.5, 1.0)


@dataclass(frozen=True, slots=True)
class PlanLeg:
    kind: str
    """``waypoint``, ``speed`` or ``surface`` (the mission file's kinds)."""
    depth_m: float = 0.0
    hold_s: float = 0.0
    rate_m_s: float = 0.0


def terminal_speed_m_s(linear_kg_s: float, quadratic_kg_m: float, force_n: float) -> float:
    """The speed where c v^2 + d_l v = F (m/s; inf without damping)."""
    if force_n <= 0.0:
        return 0.0
    if quadratic_kg_m == 0.0:
        return force_n / linear_kg_s if linear_kg_s > 0.0 else math.inf
    return (-linear_kg_s + math.sqrt(linear_kg_s**2 + 4.0 * quadratic_kg_m * force_n)) / (2.0 * quadratic_kg_m)


def top_speed_m_s(vehicle: VehicleSpec, water_density_kg_m3: float = 1025.0) -> float:
    """The plan's top speed for ``vehicle`` (module doc), at most 1 m/s."""
    h = vehicle.hull
    tm = vehicle.thrusters.thrust_map()
    b = h.net_buoyancy_in(water_density_kg_m3)
    up = terminal_speed_m_s(h.linear_damping_kg_s, h.quadratic_damping_kg_m, tm.max_up_n + b)
    down = terminal_speed_m_s(h.linear_damping_kg_s, h.quadratic_damping_kg_m, tm.max_down_n - b)
    return min(1.0, TOP_SPEED_SHARE * min(up, down))


def plan(
    vehicle: VehicleSpec, *, max_depth_m: float = 10.0, water_density_kg_m3: float = 1025.0
) -> list[PlanLeg]:
    """The legs of the excitation mission for ``vehicle`` (module doc)."""
    start = max(1.0, 2.0 * vehicle.hull.height_m)
    span = max_depth_m - start
    if span < 1.0:
        raise ValueError(
            f"max_depth_m {max_depth_m:g} leaves {span:.2f} m below the start depth {start:g} m: "
            "an excitation plan needs at least 1 m"
        )
    top = top_speed_m_s(vehicle, water_density_kg_m3)
    legs = [PlanLeg("waypoint", start, 15.0)]
    for share in SPEED_SHARES:
        v = round(top * share, 3)
        # Long enough to reach the speed and hold it ~6 s, inside the depth range.
        amplitude = min(span, max(1.0, 6.0 * v + 2.0 * v * v))
        legs += [
            PlanLeg("speed", rate_m_s=v),
            PlanLeg("waypoint", start + amplitude, 5.0),
            PlanLeg("waypoint", start, 5.0),
        ]
    for step in (0.3, 0.6, 0.3, 0.6):
        legs += [PlanLeg("waypoint", start + min(step, span), 3.0), PlanLeg("waypoint", start, 3.0)]
    legs.append(PlanLeg("surface"))
    return legs


def mission_toml(legs: list[PlanLeg], vehicle: VehicleSpec, *, max_depth_m: float) -> str:
    """The legs as a mission file (docs/missions.md) with the plan's reasoning as comments."""
    lines = [
        f"# Excitation mission for {vehicle.name} ({vehicle.source or vehicle.name}): "
        "depthpilot-ground identify plan (docs/identification.md).",
        f"# Top speed {top_speed_m_s(vehicle):.3f} m/s (60 % of the slower terminal speed), depths "
        f"{legs[0].depth_m:g}-{max_depth_m:g} m.",
        "# Before flying: param set TLM_FAST_HZ 100 (telemetry at the control rate), "
        f"param set TRAJ_ACC {PLAN_ACCEL_M_S2:g},",
        f"# param set TRAJ_VZ_DN {top_speed_m_s(vehicle):.3f}, "
        f"param set TRAJ_VZ_UP {top_speed_m_s(vehicle):.3f}. "
        "Fly it in AUTO and log it, then",
        "# depthpilot-ground identify LOG.tlog --vehicle BASE --out VEHICLE.toml",
        "[mission]",
        "",
    ]
    for leg in legs:
        lines.append("[[mission.item]]")
        lines.append(f'kind = "{leg.kind}"')
        if leg.kind == "waypoint":
            lines += [f"depth_m = {leg.depth_m:.3f}", f"hold_s = {leg.hold_s:g}"]
        elif leg.kind == "speed":
            lines.append(f"rate_m_s = {leg.rate_m_s:g}")
        lines.append("")
    return "\n".join(lines)


def duration_s(legs: list[PlanLeg], start_depth_m: float = 0.0) -> float:
    """A flight time estimate (s): each transition at its rate, plus holds, plus 20 % for the
    trajectory's accelerations."""
    rate, depth, total = 0.3, start_depth_m, 0.0
    for leg in legs:
        if leg.kind == "speed":
            rate = leg.rate_m_s
            continue
        target = 0.0 if leg.kind == "surface" else leg.depth_m
        total += abs(target - depth) / rate * 1.2 + leg.hold_s
        depth = target
    return total
