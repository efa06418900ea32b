"""Flight analysis for ``depthpilot-ground analyze``: metrics from decoded streams (pure numpy, no I/O).

Input: ``streams`` maps a stream name to columns (equal-length arrays) of one flight: one boot
of a log (:func:`ground.logread.split_log`), as rows of several boots sorted by time would mix.
Used when present:

* ``ctrl``: ``time_usec`` (simulated) and the fields of :data:`depthpilot.debug_arrays.CTRL`
  (the estimator covariance diagonal ``var_*`` optional), and a ``wall_time_s`` arrival time
  (maps wall to simulated time for the mission timeline). The ``internal_*`` slots are named
  per controller kind (:func:`ground.logread.named_internals`) and summarized as
  ``<kind>_<internal>_min/_max/_final``.
* ``sim_truth``: ``time_usec`` and the fields of :data:`depthpilot.debug_arrays.SIM_TRUTH`
  (SITL ground truth), joined to ``ctrl`` on ``time_usec`` (exact match; linear interpolation
  only when no time matches).
* ``MISSION_ITEM_REACHED``: ``seq``, ``wall_time_s`` and optionally ``time_usec`` (simulated).
* any other stream only counts frames. ``wall_time_s`` columns give the link duration.

Tracking error is depth minus reference depth (m, + down) against ground truth when the log has
it (``error_source = 'ground truth'``), else against the autopilot's own estimate
(``'estimate'``, which hides estimator error). Rows where the reference is NaN (not flying) are
ignored. Thrust metrics use the commanded thrust of ``ctrl`` (truth's applied thrust if there
is no ``ctrl``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from depthpilot import kinds
from depthpilot.debug_arrays import SIM_TRUTH
from depthpilot.wire import usec_to_s
from ground import metrics as m
from ground.logread import named_internals

TRUTH_FIELDS = SIM_TRUTH.fields
INTERNAL_STATS = ("min", "max", "final")
VARIANCE_FIELDS = ("var_depth_m2", "var_rate_m2_s2", "var_accel_m2_s4")
DEFAULT_BAND_M = m.CONVERGENCE_BAND_M
DEFAULT_HF_CUTOFF_HZ = 1.0

Row = dict[str, float | str | int]

# Fixed leading columns of FlightReport.rows(), in order; the controllers' internals
# (<kind>_<internal>_<stat>) and per-message-type link columns (frames_<TYPE>, rate_<TYPE>_hz),
# each sorted, follow, then ``warnings``.
CORE_COLUMNS = (
    "name", "truth", "error_source", "truth_coverage", "samples", "sim_duration_s",
    "rmse_m", "iae_m_s", "ise_m2_s", "max_abs_error_m",
    "setpoint_changes", "settle_band_m", "change_start_s", "settle_s", "overshoot_m",
    "settle_worst_s", "settle_mean_s", "unsettled_changes", "overshoot_worst_m", "overshoot_mean_m",
    "thrust_source", "thrust_peak_n", "thrust_mean_abs_n", "thrust_impulse_n_s", "thrust_effort_n2_s",
    "chattering_n_per_s", "hf_cutoff_hz", "thrust_hf_share",
    "est_depth_rmse_m", "est_rate_rmse_m_s", "est_accel_rmse_m_s2",
    "nes_depth", "nes_rate", "nes_accel", "nes_diag_sum", "nes_states",
    "controllers", "switching_share", "adaptive_range", "failsafe_time_s",
    "mission_items_reached", "mission_seq", "mission_sim_time_s", "mission_wall_time_s",
    "link_duration_s", "frames_total", "frames_lost",
)


@dataclass(frozen=True, kw_only=True, slots=True)
class ChangeResult:
    """One setpoint change: its move (s, m), settling time (s after ``start_s``) and overshoot (m)."""

    start_s: float
    move_end_s: float
    from_m: float
    to_m: float
    settle_s: float
    overshoot_m: float


@dataclass(frozen=True, kw_only=True, slots=True)
class GainStats:
    """Min, max and last finite value of a controller internal (its units); NaN if never logged."""

    min: float = math.nan
    max: float = math.nan
    final: float = math.nan


@dataclass(frozen=True, kw_only=True, slots=True)
class MissionEvent:
    """MISSION_ITEM_REACHED: item ``seq`` at simulated and wall time (s; NaN if unknown)."""

    seq: int
    sim_time_s: float
    wall_time_s: float


@dataclass(frozen=True, kw_only=True, slots=True)
class FlightReport:
    """Metrics of one flight; :meth:`rows` flattens it for tables, CSV and JSON."""

    name: str
    truth: bool
    error_source: str
    truth_coverage: float
    samples: int
    sim_duration_s: float
    rmse_m: float
    iae_m_s: float
    ise_m2_s: float
    max_abs_error_m: float
    settle_band_m: float
    changes: tuple[ChangeResult, ...]
    thrust_source: str
    thrust_peak_n: float
    thrust_mean_abs_n: float
    thrust_impulse_n_s: float
    thrust_effort_n2_s: float
    chattering_n_per_s: float
    hf_cutoff_hz: float
    thrust_hf_share: float
    est_depth_rmse_m: float
    est_rate_rmse_m_s: float
    est_accel_rmse_m_s2: float
    nes: tuple[float, float, float]
    """Mean normalized squared error e_i^2 / P_ii of depth, rate and acceleration (1 for a
    consistent filter; each sample chi-square with 1 dof). NaN where no variance was logged."""
    nes_diag_sum: float
    """Sum of :attr:`nes` over the states that have one (expected value ``nes_states``). Not a
    NEES: the log carries only the covariance's diagonal, so chi-square(n) bounds do not apply."""
    nes_states: int
    switching_share: float
    """Share of the flying time with a sliding-mode law outside its boundary layer (|s| > phi:
    the law switches), over the controllers that have one; NaN if none was flown."""
    adaptive_range: float
    """Largest range (max - min) of an adapted estimate (theta_i of the ASMC) over the log; NaN if
    no adaptive controller was flown. 0: the 'adaptive' controller never adapted."""
    internals: Mapping[str, Mapping[str, GainStats]]
    """Controller kind -> internal name -> statistics, for every kind flown in the log."""
    failsafe_time_s: float
    mission: tuple[MissionEvent, ...]
    frames: Mapping[str, int]
    rates_hz: Mapping[str, float]
    frames_lost: int
    link_duration_s: float
    warnings: tuple[str, ...] = field(default=())

    def rows(self) -> Row:
        """Flat dict with :data:`CORE_COLUMNS`, then link columns by message type, then warnings.

        Per-change and mission lists are ';'-joined strings (6 significant digits).
        """
        settle = [c.settle_s for c in self.changes]
        over = [c.overshoot_m for c in self.changes]
        settled = [s for s in settle if math.isfinite(s)]
        finite_over = [o for o in over if math.isfinite(o)]
        row: Row = {
            "name": self.name, "truth": self.truth, "error_source": self.error_source,
            "truth_coverage": self.truth_coverage, "samples": self.samples,
            "sim_duration_s": self.sim_duration_s,
            "rmse_m": self.rmse_m, "iae_m_s": self.iae_m_s, "ise_m2_s": self.ise_m2_s,
            "max_abs_error_m": self.max_abs_error_m,
            "setpoint_changes": len(self.changes), "settle_band_m": self.settle_band_m,
            "change_start_s": _join([c.start_s for c in self.changes]),
            "settle_s": _join(settle), "overshoot_m": _join(over),
            # Worst is NaN ("never") as soon as one change never settles.
            "settle_worst_s": (max(settled) if settled and len(settled) == len(settle) else math.nan),
            "settle_mean_s": float(np.mean(settled)) if settled else math.nan,
            "unsettled_changes": len(settle) - len(settled),
            "overshoot_worst_m": max(finite_over) if finite_over else math.nan,
            "overshoot_mean_m": float(np.mean(finite_over)) if finite_over else math.nan,
            "thrust_source": self.thrust_source, "thrust_peak_n": self.thrust_peak_n,
            "thrust_mean_abs_n": self.thrust_mean_abs_n, "thrust_impulse_n_s": self.thrust_impulse_n_s,
            "thrust_effort_n2_s": self.thrust_effort_n2_s, "chattering_n_per_s": self.chattering_n_per_s,
            "hf_cutoff_hz": self.hf_cutoff_hz, "thrust_hf_share": self.thrust_hf_share,
            "est_depth_rmse_m": self.est_depth_rmse_m, "est_rate_rmse_m_s": self.est_rate_rmse_m_s,
            "est_accel_rmse_m_s2": self.est_accel_rmse_m_s2,
            "nes_depth": self.nes[0], "nes_rate": self.nes[1], "nes_accel": self.nes[2],
            "nes_diag_sum": self.nes_diag_sum, "nes_states": self.nes_states,
        }
        row["controllers"] = ";".join(self.internals)
        row["switching_share"] = self.switching_share
        row["adaptive_range"] = self.adaptive_range
        row.update({
            "failsafe_time_s": self.failsafe_time_s,
            "mission_items_reached": len(self.mission),
            "mission_seq": ";".join(str(e.seq) for e in self.mission),
            "mission_sim_time_s": _join([e.sim_time_s for e in self.mission]),
            "mission_wall_time_s": _join([e.wall_time_s for e in self.mission]),
            "link_duration_s": self.link_duration_s,
            "frames_total": int(sum(self.frames.values())), "frames_lost": self.frames_lost,
        })
        for kind, named in self.internals.items():
            for name, stats in named.items():
                row.update({f"{kind}_{name}_{stat}": getattr(stats, stat) for stat in INTERNAL_STATS})
        for mtype in sorted(self.frames):
            row[f"frames_{mtype}"] = int(self.frames[mtype])
            row[f"rate_{mtype}_hz"] = float(self.rates_hz.get(mtype, math.nan))
        row["warnings"] = "; ".join(self.warnings)
        return row


def _fmt(value: float) -> str:
    return "nan" if math.isnan(value) else f"{value:.6g}"


def _join(values: Sequence[float]) -> str:
    return ";".join(_fmt(float(v)) for v in values)


def _col(stream: Mapping[str, np.ndarray] | None, name: str, n: int) -> np.ndarray:
    """Column ``name`` as float, or NaN of length ``n`` when absent."""
    if stream is None or name not in stream:
        return np.full(n, math.nan)
    return np.asarray(stream[name], dtype=float)


def _stream_len(stream: Mapping[str, np.ndarray]) -> int:
    return max((len(np.atleast_1d(v)) for v in stream.values()), default=0)


def _join_truth(ctrl_usec: np.ndarray, truth: Mapping[str, np.ndarray]) -> tuple[dict[str, np.ndarray], str]:
    """Truth columns on the ctrl times: exact ``time_usec`` match, else interpolation (see module doc)."""
    n = ctrl_usec.size
    t_usec = np.asarray(truth.get("time_usec", ()), dtype=np.int64)
    out = {name: np.full(n, math.nan) for name in TRUTH_FIELDS}
    if t_usec.size == 0 or n == 0:
        return out, ""
    # Last occurrence wins for duplicated times (like ground.logread).
    rev_unique, rev_idx = np.unique(t_usec[::-1], return_index=True)
    src = t_usec.size - 1 - rev_idx
    pos = np.clip(np.searchsorted(rev_unique, ctrl_usec), 0, rev_unique.size - 1)
    hit = rev_unique[pos] == ctrl_usec
    note = ""
    if hit.any():
        for name in TRUTH_FIELDS:
            col = _col(truth, name, t_usec.size)
            out[name][hit] = col[src[pos[hit]]]
    else:
        inside = (ctrl_usec >= rev_unique[0]) & (ctrl_usec <= rev_unique[-1])
        if inside.any():
            note = "sim_truth interpolated onto ctrl times (no common time_usec)"
            for name in TRUTH_FIELDS:
                col = _col(truth, name, t_usec.size)[src]
                out[name][inside] = np.interp(ctrl_usec[inside].astype(float), rev_unique.astype(float), col)
    return out, note


def _gain_stats(values: np.ndarray) -> GainStats:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return GainStats()
    return GainStats(min=float(v.min()), max=float(v.max()), final=float(v[-1]))


def _time_where(time_s: np.ndarray, flag: np.ndarray) -> float:
    """Simulated time (s) during which ``flag`` is set (sample-and-hold over each interval)."""
    if time_s.size < 2:
        return 0.0
    on = np.nan_to_num(flag[:-1], nan=0.0) != 0
    return float(np.sum(np.diff(time_s)[on]))


def operating_regime(named: Mapping[str, Mapping[str, np.ndarray]], time_s: np.ndarray,
                     flying: np.ndarray) -> tuple[float, float]:
    """(switching share, adaptive range) of a log from its internals' roles (``boundary``,
    ``adaptive``): the share of the flying time (s/s) with |s/phi| > 1, over the kinds that have a
    boundary layer, and the largest max - min of an adapted estimate; NaN where no kind has one.
    ``named``: kind -> internal -> column (:func:`ground.logread.named_internals`), rows in time
    order like ``time_s`` (s) and the ``flying`` mask."""
    on_time = outside = 0.0
    ranges: list[float] = []
    dt = np.append(np.diff(time_s), 0.0) if time_s.size else time_s
    for kind, cols in named.items():
        info = next((k for k in kinds.controllers() if k.name == kind), None)
        if info is None:
            continue
        for internal in info.internals:
            col = cols.get(internal.name)
            if col is None:
                continue
            col = np.asarray(col, dtype=float)
            if col.size != time_s.size:
                continue
            ok = flying & np.isfinite(col)
            if internal.role == "boundary" and ok.any():
                on_time += float(dt[ok].sum())
                outside += float(dt[ok & (np.abs(np.where(ok, col, 0.0)) > 1.0)].sum())
            elif internal.role == "adaptive" and ok.any():
                ranges.append(float(col[ok].max() - col[ok].min()))
    return (outside / on_time if on_time > 0 else math.nan), (max(ranges) if ranges else math.nan)


def analyze_flight(streams: Mapping[str, Mapping[str, np.ndarray]], *, name: str,
                   counts: Mapping[str, int] | None = None, lost_frames: int = 0,
                   duration_s: float | None = None, warnings: Sequence[str] = (),
                   band_m: float = DEFAULT_BAND_M, hf_cutoff_hz: float = DEFAULT_HF_CUTOFF_HZ) -> FlightReport:
    """Metrics of one flight from decoded ``streams`` (module doc).

    ``counts`` are frames per message type (default: each stream's length); ``duration_s`` is the
    wall duration (s) for the rates (default: span of the streams' ``wall_time_s``); ``band_m`` the
    settling band (m); ``hf_cutoff_hz`` the chattering cutoff (Hz).
    """
    notes = list(warnings)
    ctrl = streams.get("ctrl")
    truth_stream = streams.get("sim_truth")
    n_ctrl = _stream_len(ctrl) if ctrl is not None else 0
    usec = np.asarray(ctrl["time_usec"], dtype=np.int64) if ctrl is not None and "time_usec" in ctrl \
        else np.zeros(0, dtype=np.int64)
    if ctrl is not None and usec.size != n_ctrl:
        notes.append("ctrl has no time_usec column: ignored")
        ctrl, n_ctrl = None, 0
    order = np.argsort(usec, kind="stable")
    usec = usec[order]
    time_s = usec_to_s(usec)

    def c(col: str) -> np.ndarray:
        return _col(ctrl, col, n_ctrl)[order]

    if truth_stream is not None and n_ctrl:
        truth, note = _join_truth(usec, truth_stream)
        if note:
            notes.append(note)
    else:
        truth = {f: np.full(n_ctrl, math.nan) for f in TRUTH_FIELDS}

    ref = c("depth_ref_m")
    flying = np.isfinite(ref)
    t_fly = time_s[flying]
    true_depth = truth["depth_m"]
    has_truth_row = flying & np.isfinite(true_depth)
    truth_ok = bool(has_truth_row.any())
    coverage = float(has_truth_row.sum() / flying.sum()) if flying.any() else math.nan
    depth = true_depth if truth_ok else c("depth_est_m")
    if truth_ok and coverage < 1.0:
        notes.append(f"ground truth on {100 * coverage:.1f} % of the flying samples")
    error = (depth - ref)[flying]
    depth_f, ref_f = depth[flying], ref[flying]

    changes = []
    for ch in m.setpoint_changes(t_fly, ref_f):
        is_last = ch.segment_end_s >= t_fly[-1]
        end = None if is_last else ch.segment_end_s
        changes.append(ChangeResult(
            start_s=ch.start_s, move_end_s=ch.move_end_s, from_m=ch.from_m, to_m=ch.to_m,
            settle_s=m.settling_time_s(t_fly, error, ch.start_s, band_m, t_end_s=end),
            overshoot_m=m.overshoot_m(t_fly, depth_f, ref_f, ch.start_s, end, ch.direction)))

    thrust_source = "command"
    thrust = c("thrust_n")
    t_u = time_s
    if not np.isfinite(thrust).any():
        if truth_stream is not None and "thrust_applied_n" in truth_stream and "time_usec" in truth_stream:
            thrust_source = "applied"
            t_u = usec_to_s(np.asarray(truth_stream["time_usec"], dtype=float))
            thrust = np.asarray(truth_stream["thrust_applied_n"], dtype=float)
            srt = np.argsort(t_u, kind="stable")
            t_u, thrust = t_u[srt], thrust[srt]
        else:
            thrust_source = ""
    finite_u = np.isfinite(thrust)
    tu, u = t_u[finite_u], thrust[finite_u]

    est_err = np.stack([c("depth_est_m") - true_depth, c("rate_est_m_s") - truth["heave_rate_m_s"],
                        c("accel_est_m_s2") - truth["heave_accel_m_s2"]], axis=1)[flying]
    variances = np.stack([c(v) for v in VARIANCE_FIELDS], axis=1)[flying]
    states = [i for i in range(3) if np.isfinite(variances[:, i]).any() and np.isfinite(est_err[:, i]).any()]
    nes = tuple(m.mean_nees(est_err[:, [i]], variances[:, [i]]) if i in states else math.nan
                for i in range(3))
    named = {kind: {name: np.asarray(col, dtype=float)[order] for name, col in cols.items()}
             for kind, cols in (named_internals(ctrl) if ctrl is not None else {}).items()}
    switching, adaptive = operating_regime(named, time_s, flying)

    mission = _mission(streams.get("MISSION_ITEM_REACHED"), c("wall_time_s") if ctrl is not None
                       and "wall_time_s" in ctrl else None, time_s)

    frames = dict(counts) if counts is not None else {k: _stream_len(v) for k, v in streams.items()}
    link_s = duration_s if duration_s is not None else _wall_span(streams)
    rates = {k: (v / link_s if link_s and link_s > 0 else math.nan) for k, v in frames.items()}

    return FlightReport(
        name=name, truth=truth_ok, error_source="ground truth" if truth_ok else "estimate",
        truth_coverage=coverage, samples=int(flying.sum()),
        sim_duration_s=float(t_fly[-1] - t_fly[0]) if t_fly.size else math.nan,
        rmse_m=m.nan_rmse(error), iae_m_s=m.iae(t_fly, error), ise_m2_s=m.ise(t_fly, error),
        max_abs_error_m=m.max_abs(error), settle_band_m=band_m, changes=tuple(changes),
        thrust_source=thrust_source, thrust_peak_n=m.max_abs(u), thrust_mean_abs_n=m.mean_abs(u),
        thrust_impulse_n_s=m.thrust_impulse_n_s(tu, u), thrust_effort_n2_s=m.thrust_effort_n2_s(tu, u),
        chattering_n_per_s=m.total_variation_per_s(tu, u) if tu.size >= 2 else math.nan,
        hf_cutoff_hz=hf_cutoff_hz, thrust_hf_share=m.high_frequency_power_share(tu, u, hf_cutoff_hz),
        est_depth_rmse_m=m.nan_rmse(est_err[:, 0]), est_rate_rmse_m_s=m.nan_rmse(est_err[:, 1]),
        est_accel_rmse_m_s2=m.nan_rmse(est_err[:, 2]), nes=(nes[0], nes[1], nes[2]),
        nes_diag_sum=float(sum(nes[i] for i in states)) if states else math.nan, nes_states=len(states),
        switching_share=switching, adaptive_range=adaptive,
        internals={kind: {name: _gain_stats(col) for name, col in cols.items()}
                   for kind, cols in named.items()},
        failsafe_time_s=_time_where(time_s, c("failsafe")) if n_ctrl else math.nan,
        mission=mission, frames=frames, rates_hz=rates, frames_lost=int(lost_frames),
        link_duration_s=float(link_s) if link_s is not None else math.nan, warnings=tuple(notes))


def _mission(stream: Mapping[str, np.ndarray] | None, ctrl_wall_s: np.ndarray | None,
             ctrl_time_s: np.ndarray) -> tuple[MissionEvent, ...]:
    if stream is None or "seq" not in stream:
        return ()
    seq = np.asarray(stream["seq"]).astype(int)
    n = seq.size
    wall = _col(stream, "wall_time_s", n)
    if "time_usec" in stream:
        sim = usec_to_s(np.asarray(stream["time_usec"], dtype=float))
    elif ctrl_wall_s is not None and np.isfinite(ctrl_wall_s).sum() >= 2:
        ok = np.isfinite(ctrl_wall_s)
        w, t = ctrl_wall_s[ok], ctrl_time_s[ok]
        srt = np.argsort(w, kind="stable")
        w, t = w[srt], t[srt]
        sim = np.where((wall >= w[0]) & (wall <= w[-1]), np.interp(wall, w, t), math.nan)
    else:
        sim = np.full(n, math.nan)
    events = [MissionEvent(seq=int(s), sim_time_s=float(ts), wall_time_s=float(tw))
              for s, ts, tw in zip(seq, sim, wall, strict=True)]
    return tuple(sorted(events, key=lambda e: (e.wall_time_s if math.isfinite(e.wall_time_s)
                                               else e.sim_time_s)))


def _wall_span(streams: Mapping[str, Mapping[str, np.ndarray]]) -> float | None:
    values = [np.asarray(s["wall_time_s"], dtype=float) for s in streams.values() if "wall_time_s" in s]
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(0)
    return float(finite.max() - finite.min()) if finite.size >= 2 else None


def columns(reports: Sequence[FlightReport]) -> list[str]:
    """Union of the reports' row keys in a stable order: core, internals and link columns
    (each sorted), warnings."""
    extra = sorted({k for r in reports for k in r.rows()} - set(CORE_COLUMNS) - {"warnings"})
    link = [k for k in extra if k.startswith(("frames_", "rate_"))]
    return [*CORE_COLUMNS, *(k for k in extra if k not in link), *link, "warnings"]


def _missing(column: str) -> float | str | int:
    if column.startswith("frames_"):
        return 0
    return "" if column == "warnings" else math.nan


def table_rows(reports: Sequence[FlightReport]) -> list[Row]:
    """One row per flight over :func:`columns` (absent link columns: 0 frames, NaN rate)."""
    cols = columns(reports)
    out = []
    for r in reports:
        row = r.rows()
        out.append({c: row.get(c, _missing(c)) for c in cols})
    return out


def compare(reports: Sequence[FlightReport]) -> list[dict[str, Any]]:
    """Side-by-side table: one dict per metric, ``{"metric": column, <flight name>: value, ...}``.

    Flight names that repeat get a ``#2``, ``#3``... suffix. The ``name`` column is left out.
    """
    names: list[str] = []
    for r in reports:
        base, k = r.name, 2
        label = base
        while label in names:
            label, k = f"{base}#{k}", k + 1
        names.append(label)
    rows = table_rows(reports)
    return [{"metric": col, **{n: row[col] for n, row in zip(names, rows, strict=True)}}
            for col in columns(reports) if col != "name"]


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return _fmt(value)
    return str(value)


def to_csv_rows(reports: Sequence[FlightReport]) -> list[list[str]]:
    """Header then one row per flight (:func:`columns`); floats with 6 significant digits, NaN 'nan'."""
    cols = columns(reports)
    return [cols, *[[_cell(row[c]) for c in cols] for row in table_rows(reports)]]


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json(reports: Sequence[FlightReport], *, indent: int | None = 2) -> str:
    """JSON list, one object per flight: the row columns (NaN as null) plus ``changes`` and ``mission``."""
    out = []
    for r, row in zip(reports, table_rows(reports), strict=True):
        obj = {k: _json_value(v) for k, v in row.items()}
        obj["changes"] = [{k: _json_value(v) for k, v in dataclasses.asdict(ch).items()} for ch in r.changes]
        obj["mission"] = [{k: _json_value(v) for k, v in dataclasses.asdict(e).items()} for e in r.mission]
        out.append(obj)
    return json.dumps(out, indent=indent, allow_nan=False)
