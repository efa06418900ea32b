"""The heave model identification fits, and the segments of a log it is fitted on.

Submerged (V1 with s = 1, docs/vehicles.md), with a first-order thruster lag and a delayed sensor:

    m_e z'' = F - d_l z' - c z'|z'| - b                                   # (V1), s = 1
    tau F'  = T(u) - F,   T(u) = F_base(u) (F_base >= 0),  g_up F_base(u) (F_base < 0)
    y(t_k)  = z(t_k - delay) + e_k,   e_k white, sigma

``F_base`` is the base vehicle's published thrust curve (or linear full scale) for the normalized
command u; ``m_e`` the rigid plus added mass, ``b`` the net buoyancy (N, + up). From depth and
command alone every force is known only up to one common factor (divide the first line by any
k > 0: the same motion), so the down-thrust gain is the anchor: 1 by default (the curve is
right pushing down) and everything else is in that unit; ``g_up`` is the measured reverse/forward
asymmetry relative to the curve (docs/identification.md, "What a log can tell").

Integration: classical RK4 over each command interval (the command is held, as the simulator
and the ESCs hold it) under the interval's mean force from the lag's exact solution
``F(s) = T + (F_0 - T) e^(-s/tau)`` (exact in the impulse, and continuous as tau goes to 0, where
point values at the stages are not: a fit must be able to reach tau = 0 smoothly); the prediction
at a sample time is z linearly interpolated at ``t - delay``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from depthpilot.thrusters import ThrustMap
from identify.series import Series

PARAMS = (
    "mass_kg",
    "linear_damping_kg_s",
    "quadratic_damping_kg_m",
    "net_buoyancy_n",
    "gain_up",
    "time_constant_s",
    "delay_s",
)
"""The global parameters, in the fit's order (units in the names)."""
UNITS = {
    "mass_kg": "kg",
    "linear_damping_kg_s": "kg/s",
    "quadratic_damping_kg_m": "kg/m",
    "net_buoyancy_n": "N",
    "gain_up": "",
    "time_constant_s": "s",
    "delay_s": "s",
    "noise_m": "m",
    "latency_s": "s",
}
MAX_GAP_FACTOR = 3.0
"""A command interval longer than this many median intervals cuts a segment (lost telemetry)."""


@dataclass(frozen=True)
class Segment:
    """A stretch of one series the model is fitted on: submerged, commands without gaps."""

    source: str
    grid_s: np.ndarray
    """Command times (s); command j holds over [grid_s[j], grid_s[j + 1])."""
    force_down_n: np.ndarray
    """max(F_base(u_j), 0) (N), one per interval."""
    force_up_n: np.ndarray
    """min(F_base(u_j), 0) (N)."""
    command: np.ndarray
    sample_s: np.ndarray
    depth_m: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.grid_s[-1] - self.grid_s[0])


def segments(
    series: Series,
    thrust: ThrustMap,
    *,
    min_depth_m: float,
    min_duration_s: float = 10.0,
    keep: np.ndarray | None = None,
) -> list[Segment]:
    """The stretches of ``series`` deeper than ``min_depth_m`` (clear of the surface, where the
    submerged model holds) with no command gap, at least ``min_duration_s`` long. ``keep``: a mask
    of the samples to use (outliers removed)."""
    tc, u = series.command_time_s, series.command
    ts, z = series.sample_time_s, series.depth_m
    if keep is not None:
        ts, z = ts[keep], z[keep]
    if tc.size < 3 or ts.size < 3:
        return []
    dt = np.diff(tc)
    step = float(np.median(dt))
    breaks = np.flatnonzero(dt > MAX_GAP_FACTOR * step)
    deep = np.interp(tc, ts, z) > min_depth_m
    out = []
    starts = [0, *(breaks + 1).tolist()]
    ends = [*(breaks + 1).tolist(), tc.size]
    for a, b in zip(starts, ends, strict=True):
        d = deep[a:b]
        edges = np.flatnonzero(np.diff(np.r_[0, d.astype(np.int8), 0]))
        for lo, hi in zip(edges[::2], edges[1::2], strict=True):
            lo, hi = a + int(lo), a + int(hi)  # grid points lo..hi-1 deep
            if hi - lo < 3 or tc[hi - 1] - tc[lo] < min_duration_s:
                continue
            grid = tc[lo:hi]
            inside = (ts >= grid[0]) & (ts <= grid[-1])
            f = np.array([thrust.thrust_n(float(c)) for c in u[lo : hi - 1]])
            out.append(
                Segment(
                    series.source,
                    grid,
                    np.maximum(f, 0.0),
                    np.minimum(f, 0.0),
                    u[lo : hi - 1],
                    ts[inside],
                    z[inside],
                )
            )
    return out


def simulate(theta: Sequence[float], seg: Segment, z0: float, w0: float) -> tuple[list[float], list[float]]:
    """(z, z') at every grid point of ``seg`` under the global parameters ``theta`` (:data:`PARAMS`
    order), from z0 (m) and w0 (m/s); the thrusters start settled on the first command."""
    m, dl, c, b, g_up, tau = (float(v) for v in theta[:6])
    grid = seg.grid_s.tolist()
    target = (seg.force_down_n + g_up * seg.force_up_n).tolist()
    inv_m = 1.0 / m
    z, w, f = z0, w0, target[0] if target else 0.0
    zs, ws = [z], [w]
    last_dt, e_full, share = -1.0, 0.0, 0.0
    for j in range(len(grid) - 1):
        dt = grid[j + 1] - grid[j]
        if dt != last_dt:
            last_dt = dt
            # The lag's exact solution F(s) = T + (F_0 - T) e^(-s/tau): its value at the end and
            # its mean over the interval, (F_0 - T) times ``share`` from T; 0 and 0 without lag.
            e_full = math.exp(-dt / tau) if tau > 0.0 else 0.0
            share = tau / dt * (1.0 - e_full) if tau > 0.0 else 0.0
        t_j = target[j]
        f_mean = t_j + (f - t_j) * share
        f1 = t_j + (f - t_j) * e_full
        h = 0.5 * dt
        a1 = (f_mean - dl * w - c * w * abs(w) - b) * inv_m
        w2 = w + h * a1
        a2 = (f_mean - dl * w2 - c * w2 * abs(w2) - b) * inv_m
        w3 = w + h * a2
        a3 = (f_mean - dl * w3 - c * w3 * abs(w3) - b) * inv_m
        w4 = w + dt * a3
        a4 = (f_mean - dl * w4 - c * w4 * abs(w4) - b) * inv_m
        z = z + dt / 6.0 * (w + 2.0 * w2 + 2.0 * w3 + w4)
        w = w + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        f = f1
        zs.append(z)
        ws.append(w)
    return zs, ws


def predict(theta: Sequence[float], seg: Segment, z0: float, w0: float) -> np.ndarray:
    """Predicted depth at ``seg``'s sample times: z at ``t - delay`` (linear between grid points;
    before the first grid point, extrapolated with w0)."""
    zs, _ = simulate(theta, seg, z0, w0)
    t = seg.sample_s - float(theta[6])
    grid = seg.grid_s
    z = np.interp(t, grid, np.asarray(zs))
    early = t < grid[0]
    if early.any():
        z[early] = z0 + w0 * (t[early] - grid[0])
    return z
