"""Depthpilot flight rows from a tlog: the 'ctrl' and 'sim_truth' streams joined on time_usec.

Built on :func:`ground.tlog_reader.read_tlog` (vectorized). Rows are keyed by simulated time
(``time_usec``); where a log holds several runs, the last value for a time wins. The
controller's ``internal_*`` slots are named by :func:`named_internals` from the wire contract's
kinds (``depthpilot/kinds.py``), without importing the vehicle.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from depthpilot import kinds
from depthpilot.debug_arrays import CTRL, CTRL_V1_INTERNALS, SIM_TRUTH
from depthpilot.wire import usec_to_s
from ground.tlog_reader import read_tlog

LEGACY_KIND = "v1"
"""Kind name of rows from depthpilot 0.1 logs (controller not recorded; ASMC-shaped internals)."""


@dataclass(frozen=True)
class FlightLog:
    """Joined rows: ``time_s`` (simulated), ctrl fields and truth fields (NaN where missing)."""

    time_s: np.ndarray
    ctrl: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]

    @property
    def internals(self) -> dict[str, dict[str, np.ndarray]]:
        """Controller kind -> internal name -> column (see :func:`named_internals`)."""
        return named_internals(self.ctrl)


def named_internals(ctrl: Mapping[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    """The ``internal_*`` columns of 'ctrl' rows under their names, per controller kind.

    For each kind present (by the ``controller`` code), its internals by name: the slot's value
    on that kind's rows, NaN on the others. Rows of an unknown code are left out; rows of old
    logs (no code) appear under :data:`LEGACY_KIND`.
    """
    codes = np.asarray(ctrl.get("controller", ()), dtype=float)
    out: dict[str, dict[str, np.ndarray]] = {}
    if codes.size == 0:
        return out
    groups: list[tuple[str, np.ndarray, tuple[str, ...]]] = []
    for code in np.unique(codes[np.isfinite(codes)]):
        info = kinds.by_code(kinds.controllers(), float(code))
        if info is not None:
            groups.append((info.name, codes == code, tuple(i.name for i in info.internals)))
    legacy = ~np.isfinite(codes)
    if legacy.any():
        groups.append((LEGACY_KIND, legacy, CTRL_V1_INTERNALS))
    for kind, rows, names in groups:
        out[kind] = {name: np.where(rows, np.asarray(ctrl[f"internal_{i}"], dtype=float), np.nan)
                     for i, name in enumerate(names)}
    return out


def _last_per_time(t_usec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique times and the index of the last row with each time."""
    order = np.argsort(t_usec, kind="stable")
    t_sorted = t_usec[order]
    last = np.r_[t_sorted[1:] != t_sorted[:-1], True]
    return t_sorted[last], order[last]


def read_flight(path: Path) -> FlightLog:
    """Parse ``path`` (tlog) and join its ctrl and truth streams."""
    data = read_tlog(path, types=("DEBUG_FLOAT_ARRAY",))
    ctrl, truth = data.streams.get(CTRL.name, {}), data.streams.get(SIM_TRUTH.name, {})
    t_ctrl = np.asarray(ctrl.get("time_usec", np.zeros(0)), dtype=np.int64)
    times, idx = _last_per_time(t_ctrl)
    ctrl_cols = {name: np.asarray(ctrl[name], dtype=float)[idx] for name in CTRL.fields}
    truth_cols = {name: np.full(times.size, np.nan) for name in SIM_TRUTH.fields}
    t_truth = np.asarray(truth.get("time_usec", np.zeros(0)), dtype=np.int64)
    if t_truth.size and times.size:
        tt, tidx = _last_per_time(t_truth)
        pos = np.clip(np.searchsorted(tt, times), 0, tt.size - 1)
        hit = tt[pos] == times
        for name in SIM_TRUTH.fields:
            truth_cols[name][hit] = np.asarray(truth[name], dtype=float)[tidx[pos[hit]]]
    return FlightLog(usec_to_s(times), ctrl_cols, truth_cols)
