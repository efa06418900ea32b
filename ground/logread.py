"""Depthpilot flight rows from a tlog: the 'ctrl' and 'sim_truth' streams joined on time_usec.

Built on :func:`ground.tlog_reader.read_tlog` (vectorized). Rows are keyed by simulated time
(``time_usec``); where a log holds several runs, the last value for a time wins.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthpilot.wire import CTRL_FIELDS, TRUTH_FIELDS
from ground.tlog_reader import read_tlog


@dataclass(frozen=True)
class FlightLog:
    """Joined rows: ``time_s`` (simulated), ctrl fields and truth fields (NaN where missing)."""

    time_s: np.ndarray
    ctrl: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]


def _last_per_time(t_usec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique times and the index of the last row with each time."""
    order = np.argsort(t_usec, kind="stable")
    t_sorted = t_usec[order]
    last = np.r_[t_sorted[1:] != t_sorted[:-1], True]
    return t_sorted[last], order[last]


def read_flight(path: Path) -> FlightLog:
    """Parse ``path`` (tlog) and join its ctrl and truth streams."""
    data = read_tlog(path, types=("DEBUG_FLOAT_ARRAY",))
    ctrl, truth = data.streams.get("ctrl", {}), data.streams.get("sim_truth", {})
    t_ctrl = np.asarray(ctrl.get("time_usec", np.zeros(0)), dtype=np.int64)
    times, idx = _last_per_time(t_ctrl)
    ctrl_cols = {name: np.asarray(ctrl[name], dtype=float)[idx] for name in CTRL_FIELDS}
    truth_cols = {name: np.full(times.size, np.nan) for name in TRUTH_FIELDS}
    t_truth = np.asarray(truth.get("time_usec", np.zeros(0)), dtype=np.int64)
    if t_truth.size and times.size:
        tt, tidx = _last_per_time(t_truth)
        pos = np.clip(np.searchsorted(tt, times), 0, tt.size - 1)
        hit = tt[pos] == times
        for name in TRUTH_FIELDS:
            truth_cols[name][hit] = np.asarray(truth[name], dtype=float)[tidx[pos[hit]]]
    return FlightLog(times / 1e6, ctrl_cols, truth_cols)
