"""Tracking and thrust metrics on time series (pure numpy, no I/O).

Conventions: ``error`` is true depth minus desired depth (m); times in seconds; thrust in N.
"""

from __future__ import annotations

import math

import numpy as np

CONVERGENCE_BAND_M = 0.02


def time_to_converge_s(time_s: np.ndarray, error_m: np.ndarray,
                       band_m: float = CONVERGENCE_BAND_M) -> float:
    """First time after which |error| stays below ``band_m`` to the end; NaN if never."""
    outside = np.flatnonzero(np.abs(error_m) >= band_m)
    if outside.size == 0:
        return float(time_s[0])
    last = outside[-1]
    return float(time_s[last + 1]) if last + 1 < time_s.size else math.nan


def rmse(values: np.ndarray) -> float:
    """Root mean square; NaN for an empty array."""
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else math.nan


def rmse_after(time_s: np.ndarray, error_m: np.ndarray, start_s: float) -> float:
    """RMSE of ``error_m`` over ``time_s >= start_s``."""
    return rmse(error_m[time_s >= start_s])


def total_variation_per_s(time_s: np.ndarray, thrust_n: np.ndarray) -> float:
    """Chattering: total variation of thrust divided by duration (N/s)."""
    duration = float(time_s[-1] - time_s[0])
    return float(np.sum(np.abs(np.diff(thrust_n))) / duration) if duration > 0 else math.nan
