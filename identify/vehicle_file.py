"""The identified vehicle as a vehicle file: the base vehicle with the identified values, each with
its uncertainty and the logs it came from as comments (docs/identification.md)."""

from __future__ import annotations

import math
import tomllib

from depthpilot.thrusters import ThrusterKind
from depthpilot.vehicle import VehicleSpec, vehicle_from_mapping
from identify.result import Estimate, Identification


def _c(e: Estimate, unit: str) -> str:
    if not math.isfinite(e.se):
        return f"identified {e.value:.5g} {unit} (no interval)"
    return f"identified {e.value:.5g} +- {e.se:.2g} {unit} (95 % [{e.low:.5g}, {e.high:.5g}])"


def file_latency(tau_s: float, delay_s: float, sample_rate_hz: float) -> tuple[float, float]:
    """The (lag, delay) a vehicle file can fly for the identified pair: the delay in whole sample
    periods (the simulator's), at least 0, and the lag taking the rest so that their sum, the
    loop's latency that a log determines far better than its split, is kept (to 0 at least)."""
    period = 1.0 / sample_rate_hz
    delay = max(0.0, round(delay_s / period) * period)
    return max(0.0, tau_s + delay_s - delay), delay


def vehicle_toml(
    base: VehicleSpec, result: Identification, *, water_density_kg_m3: float, name: str, date: str
) -> str:
    """The file's text; :func:`check_vehicle_toml` proves it loads."""
    est = result.estimates
    h, t, s = base.hull, base.thrusters, base.sensor
    m_e = est["mass_kg"].value
    rigid = min(h.mass_kg, m_e)
    added = m_e - rigid
    tau, delay = file_latency(est["time_constant_s"].value, est["delay_s"].value, s.rate_hz)
    noise = est["noise_m"].value
    if s.kind.value == "gaussian":
        extra = noise
    else:
        own = s.noise_m(water_density_kg_m3)
        extra = math.sqrt(max(noise * noise - own * own, 0.0))
    lines = [
        f"# Identified by depthpilot-ground identify on {date} ({result.method}; {result.uncertainty}).",
        f"# Base vehicle: {base.source or base.name}. Force unit: {result.anchor}.",
        f"# From {result.samples} samples, {result.segments} segment(s), {result.duration_s:.0f} s submerged, "
        f"{result.outliers} spike(s) dropped, residual {result.residual_rms_m * 1e3:.2f} mm RMS:",
        *(f"#   {src}" for src in result.sources),
        "[vehicle]",
        f'name = "{name}"',
        f'description = "{name}: {base.name} with heave dynamics identified from {len(result.sources)} log(s) '
        f'({result.method})"',
        "",
        "[vehicle.hull]",
        f"mass_kg = {rigid:.6g}  # rigid mass from the base file (no log tells rigid from added mass)",
        f"added_mass_kg = {added:.6g}          # mass_kg + added_mass_kg = {_c(est['mass_kg'], 'kg')}",
        f"linear_damping_kg_s = {est['linear_damping_kg_s'].value:.6g}  "
        f"# {_c(est['linear_damping_kg_s'], 'kg/s')}",
        f"quadratic_damping_kg_m = {est['quadratic_damping_kg_m'].value:.6g} # "
        f"{_c(est['quadratic_damping_kg_m'], 'kg/m')}",
        f"net_buoyancy_n = {est['net_buoyancy_n'].value:.6g}        # {_c(est['net_buoyancy_n'], 'N')}, "
        f"in the water flown (rho {water_density_kg_m3:g} kg/m^3)",
        f"height_m = {h.height_m:.6g}               # from the base file",
        "",
        "[vehicle.thrusters]",
        f'kind = "{t.kind.value}"',
    ]
    if t.kind is ThrusterKind.LINEAR:
        lines.append(f"full_scale_n = {t.full_scale_n:.6g}")
    else:
        lines += [
            f'table = "{t.table}"',
            f"count = {t.count}",
            f"supply_v = {t.supply_v:.6g}",
            f"deadband_us = {t.deadband_us:.6g}",
        ]
    lines += [
        f"time_constant_s = {tau:.6g}      # {_c(est['time_constant_s'], 's')}; with the delay: "
        "their sum kept, the delay in whole samples",
        f"rate_limit_n_s = {t.rate_limit_n_s:.6g}",
        f"gain_down = {t.gain_down:.6g}                # the anchor (the base file's): forces are in its unit",
        f"gain_up = {t.gain_down * est['gain_up'].value:.6g}             # {_c(est['gain_up'], '')} "
        "times gain_down",
        "",
        "[vehicle.sensor]",
        f'kind = "{s.kind.value}"',
    ]
    if s.kind.value != "gaussian":
        lines.append(f"osr = {s.osr}")
    lines += [
        f"rate_hz = {s.rate_hz:.6g}",
        f"noise_depth_m = {extra:.6g}        # total noise {_c(est['noise_m'], 'm')}"
        + ("" if s.kind.value == "gaussian" else ", of which the datasheet's"),
        f"delay_s = {delay:.6g}                # {_c(est['delay_s'], 's')}",
        "",
    ]
    return "\n".join(lines)


def check_vehicle_toml(text: str, source: str) -> VehicleSpec:
    """Load the text as a vehicle file (raises ConfigError if it is not one)."""
    return vehicle_from_mapping(tomllib.loads(text), source)
