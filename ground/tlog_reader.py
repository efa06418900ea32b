"""Fast, damage-tolerant tlog reader: one Python pass finds the records, numpy decodes them.

A tlog record is an 8-byte big-endian receive time (us since the epoch) followed by one raw
MAVLink frame (docs/protocol.md). :func:`read_tlog` works in three steps:

1. **Scan** (the only per-record Python loop): hop from record to record using the frame length
   in the MAVLink header (v2 ``0xFD``: 10 + len + 2, +13 when signed; v1 ``0xFE``: 6 + len + 2).
   Where the next record is not plausible (no magic byte, frame past the end of the file), the
   previous record is checked too (its CRC) and the reader resynchronizes on the next offset
   holding a plausible record: magic byte, frame inside the file, valid CRC, receive time within
   a week of the recent records. The bytes in between are skipped and reported.
2. **CRC**, vectorized: frames are grouped by (version, message id, payload length) and the
   X.25 CRC (CRC-16/MCRF4XX, with the message's CRC_EXTRA) is run one byte column at a time over
   all frames of a group at once. Bad frames are dropped and counted.
3. **Decode**, vectorized: the payloads of a message type are zero-padded to the full wire
   payload (MAVLink 2 truncates trailing zeros) and viewed through a numpy structured dtype
   derived from pymavlink's struct format (wire order, little-endian).

Damage never raises; a file with no valid record at all raises :class:`TlogError`.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from fastcrc import crc16 as _fastcrc16

from depthpilot.debug_arrays import CTRL, CTRL_V1, SIM_TRUTH, ctrl_from_v1
from depthpilot.dialect import mavlink
from depthpilot.frames import (
    CRC_LEN,
    HEADER_V1,
    HEADER_V2,
    INCOMPAT_SIGNED,
    MAGIC_V1,
    MAGIC_V2,
    SIGNATURE_LEN,
)
from depthpilot.wire import usec_to_s

__all__ = ["WANTED_TYPES", "TlogData", "TlogError", "lost_warning", "read_tlog", "sequence_gaps", "type_counts"]


WANTED_TYPES = ("DEBUG_FLOAT_ARRAY", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED",
                "HIL_STATE_QUATERNION", "SCALED_PRESSURE", "ACTUATOR_OUTPUT_STATUS", "SYS_STATUS",
                "HEARTBEAT", "MISSION_CURRENT", "MISSION_ITEM_REACHED", "STATUSTEXT", "COMMAND_ACK")
"""Message types decoded by default. DEBUG_FLOAT_ARRAY is split into the streams 'ctrl',
'sim_truth' and 'DEBUG_FLOAT_ARRAY' (any other array)."""

_TS_LEN = 8
_MIN_RECORD = _TS_LEN + HEADER_V1 + CRC_LEN  # timestamp + the shortest (v1, empty) frame
_V2_FIXED = _TS_LEN + HEADER_V2 + CRC_LEN
"""Record bytes of a MAVLink 2 frame besides its payload (and signature)."""
_V1_FIXED = _TS_LEN + HEADER_V1 + CRC_LEN
_PLAUSIBLE_WINDOW_US = 7 * 86_400 * 10**6
"""Receive times further than this from the file's (recent) median are implausible."""
_SCAN_CHUNK_BYTES = 1 << 22
_GATHER_ELEMENTS = 1 << 22
"""Bytes gathered per vectorized CRC/decode chunk (bounds the int64 index arrays to 32 MB)."""
_MAX_REGION_WARNINGS = 5
_PAD_BYTES = 16


class TlogError(ValueError):
    """The file is not a tlog (no valid record)."""


@dataclass(frozen=True)
class TlogData:
    """What :func:`read_tlog` found.

    ``streams[key][column]``: one row per good frame, in file order. Keys: 'ctrl', 'sim_truth',
    'DEBUG_FLOAT_ARRAY' (other names) and each other decoded type by its MAVLink name; every
    requested key is present, possibly with zero rows. Columns: ``wall_time_s`` (receive time,
    s since the epoch, float64; NaN where the record's timestamp was implausible), ``sysid``,
    ``compid``, ``record`` (the row's position in :attr:`records`, increasing), then the
    message's fields under their MAVLink names (arrays as 2-D columns, text as str arrays);
    'ctrl' and 'sim_truth' replace ``data`` by their layout's field names
    (:data:`depthpilot.debug_arrays.CTRL`, :data:`~depthpilot.debug_arrays.SIM_TRUTH`).
    """

    path: Path
    streams: dict[str, dict[str, np.ndarray]]
    counts: dict[str, int]
    """Good frames per MAVLink type name (all types, 'UNKNOWN_<id>' outside the dialect)."""
    frames: int
    """Good frames (valid CRC, or structurally sound frames of an unknown type)."""
    lost_frames: int
    """Sum of MAVLink sequence gaps over senders; damaged and dropped frames count here too."""
    lost_by_sender: dict[tuple[int, int], int]
    """Sequence gaps per (sysid, compid)."""
    bad_crc: int
    """Frames with a consistent record structure but a bad CRC (dropped)."""
    skipped_bytes: int
    """Bytes not part of any good or bad-CRC record: garbage, damaged records, a cut tail."""
    skipped_regions: int
    bad_timestamps: int
    """Good frames whose receive time is implausible (their wall_time_s is NaN)."""
    start_time_s: float
    """Receive time of the earliest plausible record (s since the epoch)."""
    duration_s: float
    """Span of the plausible receive times."""
    warnings: list[str] = field(default_factory=list)
    records: dict[str, np.ndarray] = field(default_factory=dict)
    """Every good frame (decoded or not), in file order: ``msg_id`` (int32), ``sysid``, ``compid``,
    ``seq`` (uint8) and ``wall_time_us`` (int64 receive time, us since the epoch; -1 where
    implausible); what a boot split (:func:`ground.logread.split_log`) needs to cut counts,
    sequence gaps and durations."""


@dataclass(frozen=True)
class _Layout:
    name: str
    msg_id: int
    crc_extra: int
    size: int
    dtype: np.dtype
    text_fields: tuple[str, ...]


_STRUCT_TO_NUMPY = {"b": "i1", "B": "u1", "h": "<i2", "H": "<u2", "i": "<i4", "I": "<u4",
                    "q": "<i8", "Q": "<u8", "f": "<f4", "d": "<f8", "c": "S1"}


@cache
def _layout(msg_id: int) -> _Layout | None:
    """Wire layout of a dialect message from pymavlink's metadata (None if not in the dialect)."""
    cls = mavlink.mavlink_map.get(msg_id)
    if cls is None:
        return None
    fmt = cls.unpacker.format
    items = re.findall(r"(\d*)([a-zA-Z?])", fmt.lstrip("<"))
    if len(items) != len(cls.ordered_fieldnames):
        raise RuntimeError(f"cannot map struct format {fmt!r} of {cls.msgname}")  # pymavlink changed
    fields: list[tuple[Any, ...]] = []
    text: list[str] = []
    for name, (count, code) in zip(cls.ordered_fieldnames, items, strict=True):
        if code == "s":
            fields.append((name, f"S{count or 1}"))
            text.append(name)
        elif code == "c":
            fields.append((name, "S1"))
            text.append(name)
        elif count and int(count) > 1:
            fields.append((name, _STRUCT_TO_NUMPY[code], (int(count),)))
        else:
            fields.append((name, _STRUCT_TO_NUMPY[code]))
    dtype = np.dtype(fields)
    if dtype.itemsize != cls.unpacker.size:
        raise RuntimeError(f"dtype of {cls.msgname} is {dtype.itemsize} bytes, wire {cls.unpacker.size}")
    return _Layout(cls.msgname, msg_id, cls.crc_extra, cls.unpacker.size, dtype, tuple(text))


def _layout_by_name(name: str) -> _Layout:
    msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
    layout = None if msg_id is None else _layout(msg_id)
    if layout is None:
        raise ValueError(f"unknown MAVLink message type {name!r}")
    return layout


def _crc_table() -> np.ndarray:
    table = np.zeros(256, dtype=np.uint16)
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
        table[i] = crc
    return table


_CRC_TABLE = _crc_table()


def _crc(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """X.25 CRC (CRC-16/MCRF4XX) of one buffer, for the rare per-frame checks while resyncing."""
    return int(_fastcrc16.mcrf4xx(bytes(data), crc))


# --- scan ------------------------------------------------------------------------------------

def _frame_end(buf: bytes, pos: int, n: int) -> int:
    """End offset of the record at ``pos`` if structurally plausible, else -1."""
    if pos < 0 or pos + _MIN_RECORD > n:
        return -1
    magic = buf[pos + _TS_LEN]
    if magic == MAGIC_V2:
        end = pos + _V2_FIXED + buf[pos + 9] + (SIGNATURE_LEN if buf[pos + 10] & INCOMPAT_SIGNED else 0)
    elif magic == MAGIC_V1:
        end = pos + _V1_FIXED + buf[pos + 9]
    else:
        return -1
    return end if end <= n else -1


def _record_crc_ok(buf: bytes, pos: int) -> bool | None:
    """CRC check of the record at ``pos`` (structure already checked); None for unknown types."""
    f = pos + _TS_LEN
    plen = buf[f + 1]
    if buf[f] == MAGIC_V2:
        hdr, msg_id = HEADER_V2, buf[f + 7] | buf[f + 8] << 8 | buf[f + 9] << 16
    else:
        hdr, msg_id = HEADER_V1, buf[f + 5]
    layout = _layout(msg_id)
    if layout is None:
        return None
    crc = _crc(buf[f + 1:f + hdr + plen])
    crc = _crc(bytes((layout.crc_extra,)), crc)
    return crc == (buf[f + hdr + plen] | buf[f + hdr + plen + 1] << 8)


def _timestamp_us(buf: bytes, pos: int) -> int:
    return int.from_bytes(buf[pos:pos + _TS_LEN], "big")


def _plausible_candidate(buf: bytes, pos: int, n: int, ref_us: int | None) -> bool:
    end = _frame_end(buf, pos, n)
    if end < 0:
        return False
    if ref_us is not None and abs(_timestamp_us(buf, pos) - ref_us) > _PLAUSIBLE_WINDOW_US:
        return False
    ok = _record_crc_ok(buf, pos)
    if ok is False:
        return False
    if ok is None or ref_us is None:  # no CRC or no time reference: also require the chain to go on
        return end == n or _frame_end(buf, end, n) >= 0 or end + _MIN_RECORD > n
    return True


def _resync(buf: bytes, start: int, n: int, ref_us: int | None) -> int:
    """Offset of the next plausible record at or after ``start`` (``n`` if none)."""
    nxt = {MAGIC_V2: buf.find(b"\xfd", start + _TS_LEN), MAGIC_V1: buf.find(b"\xfe", start + _TS_LEN)}
    while True:
        live = [p for p in nxt.values() if p >= 0]
        if not live:
            return n
        j = min(live)
        if _plausible_candidate(buf, j - _TS_LEN, n, ref_us):
            return j - _TS_LEN
        magic = buf[j]
        nxt[magic] = buf.find(bytes((magic,)), j + 1)


def _scan(buf: bytes, progress: Callable[[int, int], None] | None,
          ) -> tuple[list[int], list[tuple[int, int]], int]:
    """Record offsets, skipped (offset, length) regions and damaged records dropped while scanning."""
    n = len(buf)
    starts: list[int] = []
    append = starts.append
    regions: list[tuple[int, int]] = []
    damaged = 0
    pos = 0
    v2, v1, v2_fixed, v1_fixed = MAGIC_V2, MAGIC_V1, _V2_FIXED, _V1_FIXED
    sig_len, signed = SIGNATURE_LEN, INCOMPAT_SIGNED
    validated = -1  # the last record already CRC-checked while resynchronizing
    while pos < n:
        stop = min(pos + _SCAN_CHUNK_BYTES, n - _MIN_RECORD)
        while pos <= stop:  # hot loop: structure only, CRCs are checked vectorized later
            magic = buf[pos + 8]  # _TS_LEN; locals below, as globals cost ~20 ns a lookup here
            if magic == v2:
                end = pos + v2_fixed + buf[pos + 9] + (sig_len if buf[pos + 10] & signed else 0)
            elif magic == v1:
                end = pos + v1_fixed + buf[pos + 9]
            else:
                break
            if end > n:
                break
            append(pos)
            pos = end
        if progress is not None:
            progress(pos, n)
        if pos >= n:
            break
        if pos > stop and pos + _MIN_RECORD <= n:
            continue  # chunk boundary, not damage
        # Damage: the record at pos is not plausible. Was the previous one sound (its length)?
        skip_from = pos
        if starts and starts[-1] != validated and _record_crc_ok(buf, starts[-1]) is False:
            skip_from = starts.pop()
            damaged += 1
        recent = [_timestamp_us(buf, p) for p in starts[-15:]]
        ref_us = int(np.median(recent)) if recent else None
        pos = _resync(buf, skip_from + 1 if skip_from < pos else pos, n, ref_us)
        regions.append((skip_from, pos - skip_from))
        validated = pos
    return starts, regions, damaged


# --- vectorized CRC and decode ---------------------------------------------------------------

def _gather(u8: np.ndarray, offsets: np.ndarray, width: int) -> np.ndarray:
    """``u8[offsets[i]:offsets[i] + width]`` for every i, as an (n, width) array (row copies)."""
    return np.lib.stride_tricks.sliding_window_view(u8, width)[offsets]


def _crc_columns(cols: np.ndarray, crc_extra: int) -> np.ndarray:
    """X.25 CRC of each column of ``cols`` (width, n) followed by ``crc_extra``."""
    crc = np.full(cols.shape[1], 0xFFFF, dtype=np.uint16)
    idx = np.empty_like(crc)
    look = np.empty_like(crc)
    table = _CRC_TABLE
    for row in cols:
        np.bitwise_xor(crc, row, out=idx)
        np.bitwise_and(idx, 0xFF, out=idx)
        np.take(table, idx, out=look)
        np.right_shift(crc, 8, out=crc)
        np.bitwise_xor(crc, look, out=crc)
    np.bitwise_xor(crc, crc_extra, out=idx)
    np.bitwise_and(idx, 0xFF, out=idx)
    np.right_shift(crc, 8, out=crc)
    return np.bitwise_xor(crc, table[idx])


def _check_and_extract(u8: np.ndarray, frame_off: np.ndarray, hdr: int, plen: int,
                       layout: _Layout) -> tuple[np.ndarray, np.ndarray]:
    """CRC-check frames of one (version, id, payload length) group; (good mask, padded payloads)."""
    n = len(frame_off)
    width = hdr - 1 + plen  # CRC covers the header after the magic byte, then the payload
    keep = min(plen, layout.size)
    good = np.zeros(n, dtype=bool)
    payload = np.zeros((n, layout.size), dtype=np.uint8)
    rows = max(256, _GATHER_ELEMENTS // (width + 2))
    for a in range(0, n, rows):
        off = frame_off[a:a + rows]
        block = _gather(u8, off + 1, width + 2)
        crc = _crc_columns(np.ascontiguousarray(block[:, :width].T), layout.crc_extra)
        wire = block[:, width].astype(np.uint16) | (block[:, width + 1].astype(np.uint16) << 8)
        good[a:a + rows] = crc == wire
        payload[a:a + rows, :keep] = block[:, hdr - 1:hdr - 1 + keep]
    return good, payload


def _decode_text(raw: np.ndarray) -> np.ndarray:
    """char[] column (bytes) to str as pymavlink does: cut at the first NUL, ASCII, 'replace'."""
    if raw.size == 0:
        return np.array([], dtype=str)
    uniq, inverse = np.unique(raw, return_inverse=True)
    text = [bytes(b).split(b"\x00", 1)[0].decode("ascii", errors="replace") for b in uniq]
    return np.array(text, dtype=str)[inverse.reshape(-1)]


def _columns(layout: _Layout, payload: np.ndarray) -> dict[str, np.ndarray]:
    records = payload.view(layout.dtype).reshape(-1)
    out: dict[str, np.ndarray] = {}
    for name in layout.dtype.names or ():
        col = records[name]
        out[name] = _decode_text(col) if name in layout.text_fields else np.ascontiguousarray(col)
    return out


def _split_debug_arrays(cols: dict[str, np.ndarray], streams: dict[str, dict[str, np.ndarray]]) -> None:
    """DEBUG_FLOAT_ARRAY rows into 'ctrl' and 'sim_truth' (data columns named by their layout,
    ``depthpilot/debug_arrays.py``; old 'ctrl' layouts decoded into the current one) and the rest."""
    names_col, ids_col, data = cols["name"], cols["array_id"], cols["data"]
    meta = [k for k in cols if k != "data"]

    def rows(mask: np.ndarray) -> dict[str, np.ndarray]:
        return {k: cols[k][mask] for k in meta}

    ctrl_mask = (names_col == CTRL.name) & (ids_col == CTRL.array_id)
    legacy_mask = (names_col == CTRL_V1.name) & (ids_col == CTRL_V1.array_id)
    truth_mask = (names_col == SIM_TRUTH.name) & (ids_col == SIM_TRUTH.array_id)
    truth = rows(truth_mask)
    truth.update({k: np.ascontiguousarray(v) for k, v in SIM_TRUTH.columns(data[truth_mask]).items()})
    streams[SIM_TRUTH.name] = truth
    ctrl = rows(ctrl_mask)
    ctrl.update({k: np.ascontiguousarray(v) for k, v in CTRL.columns(data[ctrl_mask]).items()})
    if legacy_mask.any():
        old = rows(legacy_mask)
        nan = np.full(int(legacy_mask.sum()), np.nan, dtype=np.float32)
        v1 = {k: np.ascontiguousarray(v) for k, v in CTRL_V1.columns(data[legacy_mask]).items()}
        old.update(ctrl_from_v1(v1, nan))
        both = np.concatenate([np.flatnonzero(ctrl_mask), np.flatnonzero(legacy_mask)])
        order = np.argsort(both, kind="stable")  # back to file order
        ctrl = {k: np.concatenate([ctrl[k], old[k]])[order] for k in ctrl}
    streams[CTRL.name] = ctrl
    other = ~(ctrl_mask | legacy_mask | truth_mask)
    streams["DEBUG_FLOAT_ARRAY"] = {k: v[other] for k, v in cols.items()}


def sequence_gaps(seq: np.ndarray, sender: np.ndarray) -> dict[tuple[int, int], int]:
    """Frames missing from each sender's sequence numbers (modulo 256), in file order.

    ``sender`` is ``sysid << 8 | compid`` of each frame.
    """
    if seq.size == 0:
        return {}
    order = np.argsort(sender, kind="stable")
    s, q = sender[order], seq[order].astype(np.int64)
    same = s[1:] == s[:-1]
    gaps = np.where(same, (q[1:] - q[:-1] - 1) % 256, 0)
    senders = np.unique(s)
    lost = np.zeros(len(senders), dtype=np.int64)
    np.add.at(lost, np.searchsorted(senders, s[1:]), gaps)
    return {(int(x) >> 8, int(x) & 0xFF): int(v) for x, v in zip(senders, lost, strict=True)}


def type_counts(msg_id: np.ndarray) -> dict[str, int]:
    """Frames per MAVLink type name ('UNKNOWN_<id>' outside the dialect) of the ids ``msg_id``."""
    ids, cnt = np.unique(msg_id, return_counts=True)
    counts = {}
    for i, c in zip(ids, cnt, strict=True):
        layout = _layout(int(i))
        counts[layout.name if layout else f"UNKNOWN_{int(i)}"] = int(c)
    return counts


def lost_warning(lost_by_sender: dict[tuple[int, int], int]) -> str | None:
    """The warning line about sequence gaps (None without any)."""
    lost = sum(lost_by_sender.values())
    if not lost:
        return None
    worst = ", ".join(f"{s[0]}/{s[1]}: {v}" for s, v in sorted(lost_by_sender.items()) if v)
    return f"{lost} frame(s) lost per MAVLink sequence gaps (sysid/compid: {worst})"


def read_tlog(path: str | Path, *, progress: Callable[[int, int], None] | None = None,
              types: Iterable[str] = WANTED_TYPES) -> TlogData:
    """Read the tlog at ``path``; decode ``types`` into :attr:`TlogData.streams`.

    ``progress(bytes_done, bytes_total)`` is called while scanning. Damage (garbage, cut frames,
    bad CRCs, implausible timestamps) is skipped, counted and described in ``warnings``.
    Raises TlogError if no valid record is found, OSError if the file cannot be read.
    """
    path = Path(path)
    buf = path.read_bytes()
    n = len(buf)
    wanted = {_layout_by_name(t).msg_id: _layout_by_name(t) for t in types}
    starts_list, regions, damaged = _scan(buf, progress)
    warnings: list[str] = []
    u8 = np.frombuffer(buf + bytes(_PAD_BYTES), dtype=np.uint8)  # padded: fixed-width gathers stay inside
    starts = np.asarray(starts_list, dtype=np.int64)
    f = starts + _TS_LEN
    v2 = u8[f] == MAGIC_V2
    plen = u8[f + 1].astype(np.int64)

    head = _gather(u8, f, HEADER_V2).astype(np.int64)

    def at(k: int) -> np.ndarray:
        return head[:, k]

    seq = np.where(v2, at(4), at(2))
    sysid = np.where(v2, at(5), at(3))
    compid = np.where(v2, at(6), at(4))
    msg_id = np.where(v2, at(7) | at(8) << 8 | at(9) << 16, at(5))

    # CRC per (version, id, payload length) group; payloads of wanted types kept for decoding.
    good = np.zeros(len(starts), dtype=bool)
    payloads: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {i: [] for i in wanted}
    key = msg_id << 9 | plen << 1 | v2.astype(np.int64)
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[order])) + 1
    for grp in np.split(order, bounds) if len(order) else []:
        i0 = grp[0]
        layout = _layout(int(msg_id[i0]))
        if layout is None:
            good[grp] = True  # not in the dialect: cannot check, keep for counts and sequence
            continue
        hdr = HEADER_V2 if v2[i0] else HEADER_V1
        ok, payload = _check_and_extract(u8, f[grp], hdr, int(plen[i0]), layout)
        good[grp] = ok
        if layout.msg_id in wanted:
            payloads[layout.msg_id].append((grp[ok], payload[ok]))
    frames = int(good.sum())
    bad_crc = len(starts) - frames
    if frames == 0:
        raise TlogError(f"{path}: not a tlog (no valid MAVLink record in {n} bytes)")

    # Receive times: implausible (far from the median) ones become NaN.
    ts_us = _gather(u8, starts, _TS_LEN).view(">u8").reshape(-1).astype(np.int64)
    median_us = int(np.median(ts_us[good]))
    plausible = np.abs(ts_us - median_us) <= _PLAUSIBLE_WINDOW_US
    wall_time_s = np.where(plausible, usec_to_s(ts_us), np.nan)
    bad_ts = int((good & ~plausible).sum())
    valid_ts = ts_us[good & plausible]
    start_time_s = float(usec_to_s(float(valid_ts.min())))
    duration_s = float(usec_to_s(float(valid_ts.max() - valid_ts.min())))

    # Counts and sequence gaps over the good frames; the per-frame table of the good frames.
    gid = msg_id[good]
    counts = type_counts(gid)
    lost_by_sender = sequence_gaps(seq[good], sysid[good].astype(np.int64) << 8 | compid[good])
    lost = sum(lost_by_sender.values())
    records: dict[str, np.ndarray] = {"msg_id": gid.astype(np.int32), "sysid": sysid[good].astype(np.uint8),
               "compid": compid[good].astype(np.uint8), "seq": seq[good].astype(np.uint8),
               "wall_time_us": np.where(plausible, ts_us, -1)[good]}
    record_of = np.cumsum(good) - 1  # position of each good frame in ``records``

    streams: dict[str, dict[str, np.ndarray]] = {}
    for mid, layout in wanted.items():
        parts = payloads[mid]
        idx = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0, dtype=np.int64)
        pay = (np.concatenate([p[1] for p in parts]) if parts
               else np.zeros((0, layout.size), dtype=np.uint8))
        if len(parts) > 1:
            o = np.argsort(idx, kind="stable")
            idx, pay = idx[o], pay[o]
        cols = {"wall_time_s": wall_time_s[idx], "sysid": sysid[idx], "compid": compid[idx],
                "record": record_of[idx]}
        cols.update(_columns(layout, pay))
        if layout.name == "DEBUG_FLOAT_ARRAY":
            _split_debug_arrays(cols, streams)
        else:
            streams[layout.name] = cols

    skipped = sum(length for _, length in regions)
    if regions:
        where = ", ".join(f"{length} B at offset {off}" for off, length in regions[:_MAX_REGION_WARNINGS])
        more = f" and {len(regions) - _MAX_REGION_WARNINGS} more" if len(regions) > _MAX_REGION_WARNINGS else ""
        tail = " (the file ends mid-record)" if regions[-1][0] + regions[-1][1] == n else ""
        warnings.append(f"skipped {skipped} bytes in {len(regions)} damaged region(s): {where}{more}{tail}; "
                        f"{damaged} damaged record(s) dropped there")
    if bad_crc:
        warnings.append(f"dropped {bad_crc} frame(s) with a bad CRC")
    if bad_ts:
        warnings.append(f"{bad_ts} record(s) with an implausible receive time (wall_time_s NaN)")
    lost_line = lost_warning(lost_by_sender)
    if lost_line is not None:
        warnings.append(lost_line)
    if progress is not None:
        progress(n, n)
    return TlogData(path=path, streams=streams, counts=counts, frames=frames, lost_frames=lost,
                    lost_by_sender=lost_by_sender, bad_crc=bad_crc, skipped_bytes=skipped,
                    skipped_regions=len(regions), bad_timestamps=bad_ts, start_time_s=start_time_s,
                    duration_s=duration_s, warnings=warnings, records=records)
