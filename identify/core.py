"""From series to a trusted identification: the checks before the fit, the fit, the checks after.

Refusals (:class:`~identify.result.NotIdentifiableError`, one line each) before fitting, on the
submerged segments: too little of it; commands too sparse for the dynamics; no excitation (one
depth); no ascent or no descent; thrust saturated much of the time. After fitting: a physical
parameter whose interval is too wide to use (:data:`MAX_RELATIVE_SE`), or a residual far above a
pressure sensor's noise (the model does not explain the log). What passes is trusted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from depthpilot.thrusters import ThrustMap
from depthpilot.vehicle import VehicleSpec
from identify import equation_error, output_error
from identify.model import Segment, segments
from identify.result import Identification, NotIdentifiableError
from identify.series import Series

MIN_DURATION_S = 30.0
MIN_SPAN_M = 0.3
MIN_RATE_M_S = 0.05
MAX_SATURATED = 0.3
MAX_COMMAND_INTERVAL_S = 0.05
MAX_RELATIVE_SE = {"mass_kg": 0.25, "linear_damping_kg_s": 0.5, "quadratic_damping_kg_m": 0.5, "gain_up": 0.1}
"""Largest standard error, relative to the value, of a parameter the file is written with."""
MAX_BUOYANCY_SE_N = 1.0
MAX_RESIDUAL_M = 0.05


@dataclass(frozen=True, slots=True)
class Options:
    min_depth_m: float
    method: str = "output-error"
    max_residual_m: float = MAX_RESIDUAL_M


def base_start(vehicle: VehicleSpec, water_density_kg_m3: float) -> dict[str, float]:
    """The fit's start: the base vehicle's values."""
    h, t = vehicle.hull, vehicle.thrusters
    return {
        "mass_kg": h.mass_kg + h.added_mass_kg,
        "linear_damping_kg_s": h.linear_damping_kg_s,
        "quadratic_damping_kg_m": max(h.quadratic_damping_kg_m, 1.0),
        "net_buoyancy_n": h.net_buoyancy_in(water_density_kg_m3),
        "gain_up": t.gain_up / t.gain_down,
        "time_constant_s": max(t.time_constant_s, 0.02),
        "delay_s": vehicle.sensor.delay_s,
    }


def _rates(seg: Segment) -> np.ndarray:
    """Heave rate from a 1 s least-squares slope of the samples (for the checks only)."""
    t, z = seg.sample_s, seg.depth_m
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    k = max(2, round(0.5 / dt))
    if t.size <= 2 * k:
        return np.zeros(0)
    return (z[2 * k :] - z[: -2 * k]) / (t[2 * k :] - t[: -2 * k])


def check_excitation(series: Sequence[Series], segs: Sequence[Segment], min_depth_m: float) -> None:
    """Refuse a log that cannot identify the model (module doc)."""
    names = ", ".join(dict.fromkeys(s.source for s in series)) or "the log"
    if not segs:
        raise NotIdentifiableError(
            f"{names}: no stretch of 10 s or more below {min_depth_m:g} m (the model holds submerged only)"
        )
    total = sum(s.duration_s for s in segs)
    if total < MIN_DURATION_S:
        raise NotIdentifiableError(
            f"only {total:.0f} s below {min_depth_m:g} m: at least {MIN_DURATION_S:g} s are needed"
        )
    interval = float(np.median(np.concatenate([np.diff(s.grid_s) for s in segs])))
    if interval > MAX_COMMAND_INTERVAL_S:
        raise NotIdentifiableError(
            f"thruster commands every {interval * 1e3:.0f} ms ({1 / interval:.1f} Hz): the heave "
            f"dynamics need {1 / MAX_COMMAND_INTERVAL_S:.0f} Hz or more (raise the telemetry rate)"
        )
    depth = np.concatenate([s.depth_m for s in segs])
    span = float(np.percentile(depth, 99) - np.percentile(depth, 1))
    if span < MIN_SPAN_M:
        raise NotIdentifiableError(
            f"the log holds one depth ({span * 100:.0f} cm of travel): nothing excites the "
            "dynamics (fly depthpilot-ground identify plan)"
        )
    rates = np.concatenate([_rates(s) for s in segs])
    if rates.size == 0 or rates.min() > -MIN_RATE_M_S:
        raise NotIdentifiableError(
            f"the log holds no ascent faster than {MIN_RATE_M_S * 100:.0f} cm/s: buoyancy and "
            "drag cannot be separated"
        )
    if rates.max() < MIN_RATE_M_S:
        raise NotIdentifiableError(
            f"the log holds no descent faster than {MIN_RATE_M_S * 100:.0f} cm/s: buoyancy and "
            "drag cannot be separated"
        )
    command = np.concatenate([s.command for s in segs])
    saturated = float(np.mean(np.abs(command) >= 0.99))
    if saturated > MAX_SATURATED:
        raise NotIdentifiableError(
            f"thrust saturated {saturated * 100:.0f} % of the time: the force is not known there"
        )


def check_trust(result: Identification, max_residual_m: float) -> None:
    """Refuse a fit the file should not be written from (module doc)."""
    est = result.estimates
    for name, limit in MAX_RELATIVE_SE.items():
        e = est[name]
        if not (math.isfinite(e.value) and math.isfinite(e.se)) or e.se > limit * abs(e.value):
            raise NotIdentifiableError(
                f"{name} is not identifiable from this log: {e.value:.4g} +- {e.se:.2g} "
                f"(more than {limit * 100:.0f} %); fly more of the excitation plan"
            )
    b = est["net_buoyancy_n"]
    if not math.isfinite(b.se) or b.se > MAX_BUOYANCY_SE_N:
        raise NotIdentifiableError(
            f"net_buoyancy_n is not identifiable from this log: {b.value:.3g} +- {b.se:.2g} N"
        )
    if math.isfinite(result.residual_rms_m) and result.residual_rms_m > max_residual_m:
        raise NotIdentifiableError(
            f"the model does not explain the log: residual {result.residual_rms_m * 100:.1f} cm RMS "
            f"(limit {max_residual_m * 100:.0f} cm): waves, a tether, the surface?"
        )


def identify(
    series: Sequence[Series],
    thrust: ThrustMap,
    start: Mapping[str, float],
    options: Options,
    *,
    noise_hint_m: float,
    anchor: str,
) -> Identification:
    """Check, fit and check again (module doc)."""
    segs = [seg for s in series for seg in segments(s, thrust, min_depth_m=options.min_depth_m)]
    check_excitation(series, segs, options.min_depth_m)
    if options.method == "equation-error":
        result = equation_error.fit(segs, noise_m=noise_hint_m, anchor=anchor)
    else:
        result = output_error.fit(segs, start, noise_hint_m=noise_hint_m, anchor=anchor)
    check_trust(result, options.max_residual_m)
    return result
