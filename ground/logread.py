"""Depthpilot flight rows from a tlog, and the split of a tlog into boots (the split is pure numpy;
only :func:`read_flight` and :func:`read_flights` read a file).

**Boots.** One tlog can hold several runs: the simulator or the autopilot restarted while it was
recorded, or logs were concatenated (``cat a.tlog b.tlog > c.tlog``). :func:`split_boots` cuts
it in file order (never by time: two runs may share every simulated time, and a second log's wall
clock may jump back). A *vehicle* is a sysid with 'ctrl' rows; a new boot of it starts

* where **simulated time goes back**: a 'ctrl' row whose ``time_usec`` is below the previous
  'ctrl' row of the same sysid (a restarted simulator, or a second log, starts again at t = 0);
* where **the autopilot restarted**: a frame of the sender of that sysid's 'ctrl' rows comes
  :data:`RESTART_GAP_S` or more of wall time (either way) after its previous frame *and* its
  MAVLink sequence number restarts (below :data:`SEQ_RESTART_MAX`, not the previous + 1). The
  simulator's time may go on; a link outage (the sequence goes on, or jumps anywhere) is no boot.

The cut lies between the last record of the old boot and that first new record: at the first
record of the vehicle whose simulated time (``time_usec``, ``time_boot_ms``) is nearer the new
boot's first 'ctrl' time than the old boot's last, or earlier, at the first frame of one of the
vehicle's senders whose sequence number breaks after the old boot's last timed record (without
a break, the untimed records in between go with the nearer in wall time). So
'sim_truth', HEARTBEAT, MISSION_ITEM_REACHED... rows go with the run that sent them. A boot with
no 'ctrl' row of its vehicle joins the next one. With one vehicle a boot is a range of records
of every sysid. With several vehicles and a split, each vehicle's boot is its own boot, holding
its records and those of sysids without 'ctrl' rows (a ground station); a log in which no
vehicle restarted is one boot, all vehicles together, as before boots existed.

Flight rows (:func:`read_flight`): the 'ctrl' and 'sim_truth' streams of one boot joined on
``time_usec`` (the last value for a time wins). The controller's ``internal_*`` slots are named
by :func:`named_internals` from the wire contract's kinds (``depthpilot/kinds.py``), without
importing the vehicle.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np

from depthpilot import kinds
from depthpilot.debug_arrays import CTRL, CTRL_V1_INTERNALS, SIM_TRUTH
from depthpilot.wire import USEC_PER_MS, usec_to_s
from ground.tlog_reader import TlogData, lost_warning, read_tlog, sequence_gaps, type_counts

LEGACY_KIND = "v1"
"""Kind name of rows from depthpilot 0.1 logs (controller not recorded; ASMC-shaped internals)."""

RESTART_GAP_S = 2.0
"""Wall silence (s) of the autopilot that, with a sequence restart, marks a new boot. A live
autopilot sends a HEARTBEAT every second."""
SEQ_RESTART_MAX = 16
"""A sequence number below this after the silence is a restart (a fresh encoder starts at 0; the
first frames may be lost while the new process connects)."""
_UNTIMED_STREAMS = ("DEBUG_FLOAT_ARRAY",)
"""Streams whose ``time_usec`` is not known to be simulated time (arrays of unknown layout)."""

Streams = Mapping[str, Mapping[str, np.ndarray]]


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


# --- boots -----------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Boot:
    """One boot: the records ``start <= r < stop`` (positions in ``TlogData.records``) of every
    sysid except ``exclude_sysids`` (the other vehicles, when each vehicle's boots are apart)."""

    start: int
    stop: int
    sysid: int | None = None
    """The vehicle, or None for every vehicle in the range."""
    exclude_sysids: tuple[int, ...] = ()


@dataclass(frozen=True)
class BootLog:
    """The streams and link figures of one boot (:func:`split_log`); ``index`` counts from 1."""

    index: int
    boots: int
    """How many boots the log holds."""
    boot: Boot
    streams: dict[str, dict[str, np.ndarray]]
    counts: dict[str, int]
    lost_by_sender: dict[tuple[int, int], int]
    lost_frames: int
    duration_s: float
    warnings: tuple[str, ...]
    """The log's warnings that apply to this boot: damage, and this boot's sequence gaps."""


def _sender_key(sysid: np.ndarray, compid: np.ndarray) -> np.ndarray:
    return np.asarray(sysid, dtype=np.int64) << 8 | np.asarray(compid, dtype=np.int64)


def _timed_rows(streams: Streams, sysid: int, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
    """Records ``lo < r < hi`` of ``sysid`` with a simulated time: positions and times (us), in
    file order."""
    pos: list[np.ndarray] = []
    times: list[np.ndarray] = []
    for key, cols in streams.items():
        rec = cols.get("record")
        if key in _UNTIMED_STREAMS or rec is None:
            continue
        if "time_usec" in cols:
            scale, name = 1, "time_usec"
        elif "time_boot_ms" in cols:
            scale, name = USEC_PER_MS, "time_boot_ms"
        else:
            continue
        a, b = int(np.searchsorted(rec, lo, side="right")), int(np.searchsorted(rec, hi, side="left"))
        if b <= a:
            continue
        mine = np.asarray(cols["sysid"][a:b]) == sysid
        pos.append(np.asarray(rec[a:b])[mine])
        times.append(np.asarray(cols[name][a:b], dtype=np.float64)[mine] * scale)
    if not pos:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    p, t = np.concatenate(pos), np.concatenate(times)
    order = np.argsort(p, kind="stable")
    return p[order], t[order]


def _sequence_breaks(records: Mapping[str, np.ndarray], sysid: int) -> np.ndarray:
    """Sorted positions of the frames of ``sysid``'s senders whose sequence number is not the
    previous frame's (of that sender) + 1, a sender's first frame included."""
    mine = np.flatnonzero(np.asarray(records["sysid"]) == sysid)
    key = np.asarray(records["compid"])[mine]
    seq = np.asarray(records["seq"], dtype=np.int64)[mine]
    out = []
    for compid in np.unique(key):
        idx = np.flatnonzero(key == compid)
        q = seq[idx]
        brk = np.r_[True, q[1:] != (q[:-1] + 1) % 256]
        out.append(mine[idx[brk]])
    return np.sort(np.concatenate(out)) if out else np.zeros(0, dtype=np.int64)


def _cut(streams: Streams, records: Mapping[str, np.ndarray], breaks: np.ndarray, sysid: int,
         lo: int, hi: int, t_old_us: float, t_new_us: float) -> int:
    """First record of the new boot, in ``lo < cut <= hi`` (``hi``: known new, module doc)."""
    pos, t_us = _timed_rows(streams, sysid, lo, hi)
    new = np.abs(t_us - t_new_us) < np.abs(t_us - t_old_us)  # False when either time is NaN
    first_new = int(pos[new][0]) if new.any() else hi
    old = pos[~new & (pos < first_new)]
    last_old = int(old[-1]) if old.size else lo
    at = np.searchsorted(breaks, last_old, side="right")
    if at < breaks.size and breaks[at] <= first_new:
        return int(breaks[at])
    # No sequence break: the untimed records in between go with the nearer in wall time.
    wall_us = np.asarray(records["wall_time_us"][last_old:first_new + 1], dtype=np.int64)
    if wall_us[0] < 0 or wall_us[-1] < 0:
        return first_new
    between = wall_us[1:]
    nearer_new = (between >= 0) & (np.abs(between - wall_us[-1]) < np.abs(between - wall_us[0]))
    nearer_new[-1] = True  # first_new itself
    return last_old + 1 + int(np.argmax(nearer_new))


def _vehicle_cuts(streams: Streams, records: Mapping[str, np.ndarray], sysid: int,
                  ctrl_rec: np.ndarray, ctrl_usec: np.ndarray, ctrl_senders: np.ndarray) -> list[int]:
    """Where ``sysid``'s boots after its first start (record positions, sorted; module doc)."""
    windows: list[tuple[int, int, float, float]] = []  # (last old record, first new record, t_old, t_new)
    back = np.flatnonzero(ctrl_usec[1:] < ctrl_usec[:-1])
    windows += [(int(ctrl_rec[j]), int(ctrl_rec[j + 1]), float(ctrl_usec[j]), float(ctrl_usec[j + 1]))
                for j in back]
    keys = _sender_key(records["sysid"], records["compid"])
    wall_us = np.asarray(records["wall_time_us"], dtype=np.int64)
    seq = np.asarray(records["seq"], dtype=np.int64)
    for sender in ctrl_senders:
        idx = np.flatnonzero(keys == sender)
        q, w = seq[idx], wall_us[idx]
        known = (w[1:] >= 0) & (w[:-1] >= 0)
        silent = known & (usec_to_s(np.abs(np.diff(w)).astype(np.float64)) >= RESTART_GAP_S)
        restart = (q[1:] != (q[:-1] + 1) % 256) & (q[1:] < SEQ_RESTART_MAX)
        for i in np.flatnonzero(silent & restart):
            k = int(idx[i + 1])
            p = int(np.searchsorted(ctrl_rec, k))
            t_old = float(ctrl_usec[p - 1]) if p > 0 else np.nan
            t_new = float(ctrl_usec[p]) if p < ctrl_usec.size else np.nan
            windows.append((int(idx[i]), k, t_old, t_new))
    if not windows:
        return []
    breaks = _sequence_breaks(records, sysid)
    cuts = sorted({_cut(streams, records, breaks, sysid, *window) for window in windows})
    # Every boot keeps 'ctrl' rows of the vehicle: a boot without joins the next one.
    before = np.searchsorted(ctrl_rec, cuts)
    kept: list[int] = []
    seen: set[int] = set()
    for cut, n in zip(cuts, before, strict=True):
        if 0 < n < ctrl_rec.size and int(n) not in seen:
            seen.add(int(n))
            kept.append(cut)
    return kept


def split_boots(streams: Streams, records: Mapping[str, np.ndarray]) -> list[Boot]:
    """The boots of a log (module doc), in file order of their first record.

    ``streams`` and ``records`` are :attr:`TlogData.streams` and :attr:`TlogData.records` (streams
    need their ``record`` column). A log without a split, or without 'ctrl' rows, is one boot.
    """
    n = int(np.asarray(records.get("msg_id", ())).size)
    whole = [Boot(0, n)]
    ctrl = streams.get(CTRL.name, {})
    if "record" not in ctrl or "time_usec" not in ctrl or n == 0 or len(ctrl["record"]) == 0:
        return whole
    rec = np.asarray(ctrl["record"], dtype=np.int64)
    usec = np.asarray(ctrl["time_usec"], dtype=np.int64)
    sysids = np.asarray(ctrl["sysid"], dtype=np.int64)
    senders = _sender_key(ctrl["sysid"], ctrl["compid"])
    vehicles = [int(s) for s in np.unique(sysids)]
    cuts: dict[int, list[int]] = {}
    for s in vehicles:
        rows = slice(None) if len(vehicles) == 1 else np.flatnonzero(sysids == s)
        found = _vehicle_cuts(streams, records, s, rec[rows], usec[rows], np.unique(senders[rows]))
        if found:
            cuts[s] = found
    if not cuts:
        return whole
    if len(vehicles) == 1:
        edges = [0, *cuts[vehicles[0]], n]
        return [Boot(a, b) for a, b in pairwise(edges)]
    boots = []
    for s in vehicles:
        edges = [0, *cuts.get(s, []), n]
        others = tuple(v for v in vehicles if v != s)
        boots += [Boot(a, b, s, others) for a, b in pairwise(edges)]
    return sorted(boots, key=lambda b: (b.start, b.sysid or 0))


def _rows(cols: Mapping[str, np.ndarray], lo: int, hi: int, exclude: tuple[int, ...],
          position: np.ndarray | None) -> dict[str, np.ndarray]:
    """Rows of ``cols`` whose record is in [lo, hi) and sysid not in ``exclude`` (``position``: the
    record of each row, default the row index)."""
    a, b = (lo, hi) if position is None else np.searchsorted(position, (lo, hi))
    out = {k: v[a:b] for k, v in cols.items()}
    if exclude and "sysid" in out:
        keep = ~np.isin(out["sysid"], exclude)
        out = {k: v[keep] for k, v in out.items()}
    return out


def boot_streams(streams: Streams, boot: Boot) -> dict[str, dict[str, np.ndarray]]:
    """The rows of ``streams`` in ``boot`` (views where possible; streams need ``record``)."""
    return {key: _rows(cols, boot.start, boot.stop, boot.exclude_sysids, np.asarray(cols["record"]))
            for key, cols in streams.items()}


def split_log(data: TlogData) -> list[BootLog]:
    """:func:`split_boots` of a read log, each boot with its streams, frame counts per type,
    sequence gaps and wall span. A log of one boot is returned as read (same figures, warnings)."""
    boots = split_boots(data.streams, data.records)
    if len(boots) == 1:
        return [BootLog(index=1, boots=1, boot=boots[0], streams=data.streams, counts=data.counts,
                        lost_by_sender=data.lost_by_sender, lost_frames=data.lost_frames,
                        duration_s=data.duration_s, warnings=tuple(data.warnings))]
    file_lost = lost_warning(data.lost_by_sender)
    common = tuple(w for w in data.warnings if w != file_lost)  # a restart is no loss: per boot below
    out = []
    for i, boot in enumerate(boots, start=1):
        rec = _rows(data.records, boot.start, boot.stop, boot.exclude_sysids, None)
        lost = sequence_gaps(rec["seq"], _sender_key(rec["sysid"], rec["compid"]))
        wall = rec["wall_time_us"][rec["wall_time_us"] >= 0]
        line = lost_warning(lost)
        out.append(BootLog(index=i, boots=len(boots), boot=boot, streams=boot_streams(data.streams, boot),
                           counts=type_counts(rec["msg_id"]), lost_by_sender=lost,
                           lost_frames=sum(lost.values()),
                           duration_s=float(usec_to_s(float(wall.max() - wall.min()))) if wall.size else 0.0,
                           warnings=(f"boot {i} of {len(boots)}", *common, *([line] if line else []))))
    return out


# --- flight rows -----------------------------------------------------------------------------

def _last_per_time(t_usec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique times and the index of the last row with each time."""
    order = np.argsort(t_usec, kind="stable")
    t_sorted = t_usec[order]
    last = np.r_[t_sorted[1:] != t_sorted[:-1], True]
    return t_sorted[last], order[last]


def _flight(streams: Streams) -> FlightLog:
    """The ctrl and truth streams of one boot joined on time_usec."""
    ctrl, truth = streams.get(CTRL.name, {}), streams.get(SIM_TRUTH.name, {})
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


def read_flights(path: Path) -> list[FlightLog]:
    """Parse ``path`` (tlog): the joined ctrl and truth rows of each boot, in file order."""
    data = read_tlog(path, types=("DEBUG_FLOAT_ARRAY",))
    return [_flight(boot.streams) for boot in split_log(data)]


def read_flight(path: Path) -> FlightLog:
    """Parse ``path`` (tlog): the joined ctrl and truth rows of its last boot (all of a log of one
    boot; :func:`read_flights` for every boot)."""
    data = read_tlog(path, types=("DEBUG_FLOAT_ARRAY",))
    boots = split_boots(data.streams, data.records)
    return _flight(boot_streams(data.streams, boots[-1]) if len(boots) > 1 else data.streams)
