"""ground.tlog_reader: decoded values equal pymavlink's, damage is skipped and reported."""

from __future__ import annotations

import math
import random
import re
from pathlib import Path

import numpy as np
import pytest
from pymavlink.generator.mavcrc import x25crc

from depthpilot.debug_arrays import CTRL, CTRL_V1, SIM_TRUTH
from depthpilot.dialect import mavlink
from ground.tlog_reader import _CRC_TABLE, WANTED_TYPES, TlogError, _crc_columns, read_tlog

START_US = 1_760_000_000_000_000


def _messages(ap: mavlink.MAVLink, sim: mavlink.MAVLink, k: int) -> list[tuple[mavlink.MAVLink, object]]:
    ctrl = [math.sin(k + i) * 10 ** (i % 4 - 2) for i in range(len(CTRL.fields))]
    if k == 1:
        ctrl[CTRL.index("internal_2")] = math.nan
    out = [
        (ap, ap.heartbeat_encode(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, 209, k % 4, 4)),
        (ap, ap.sys_status_encode(0x20000, 0x20000, 0x1000 * k, 5, 12000, -1, -1, 3, k, 0, 0, 0, 0)),
        (ap, ap.debug_float_array_encode(1000 * k, CTRL.wire_name, CTRL.array_id, CTRL.encode_row(ctrl))),
        (sim, sim.debug_float_array_encode(1000 * k + 7, SIM_TRUTH.wire_name, SIM_TRUTH.array_id,
                                           SIM_TRUTH.encode_row([0.1 * k, -0.2, 0.3, 1e-7 * k, 5.0]))),
        (ap, ap.debug_float_array_encode(k, b"other", 9, [float(k)] * 58)),
        (ap, ap.local_position_ned_encode(k, 0.0, 0.0, 1.0 / (k + 3), 0.0, 0.0, -0.1 * k)),
        (ap, ap.position_target_local_ned_encode(k, 1, 0x0DDB, 0.0, 0.0, 2.0 / 3 + k, 0.0, 0.0, 0.5, 0.0,
                                                 0.0, -0.25, 0.0, 0.0)),
        (sim, sim.hil_state_quaternion_encode(1000 * k, [1.0, 0.0, 0.1 * k, 0.0], 0.0, 0.0, 0.0, 0, 0,
                                              -1234 * k, 0, 0, -17 * k, 0, 0, 0, 0, 981)),
        (ap, ap.scaled_pressure_encode(k, 1013.25 + 100.0 / 7 * k, 0.0, -150 + k)),
        (ap, ap.actuator_output_status_encode(1000 * k, 1, [0.01 * k] + [0.0] * 31)),
        (ap, ap.mission_current_encode(k, 4, 2, 0)),
        (ap, ap.mission_item_reached_encode(k)),
        (ap, ap.statustext_encode(mavlink.MAV_SEVERITY_WARNING, f"event {k}: depth limit".encode())),
        (ap, ap.command_ack_encode(176, k % 5, 0, -k, 255, 190)),
    ]
    return out


def _records() -> list[bytes]:
    """Timestamped records of every wanted type, three rounds, MAVLink 2 (payloads truncated)."""
    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    sim = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    records: list[bytes] = []
    for k in range(3):
        for mav, msg in _messages(ap, sim, k):
            frame = msg.pack(mav)  # type: ignore[attr-defined]
            mav.seq = (mav.seq + 1) % 256
            records.append((START_US + 10_000 * len(records)).to_bytes(8, "big") + frame)
    return records


def _v1_heartbeat(seq: int) -> bytes:
    """A MAVLink 1 HEARTBEAT frame (pymavlink's v2 dialect decodes those too)."""
    cls = mavlink.MAVLink_heartbeat_message
    payload = cls.unpacker.pack(7, mavlink.MAV_TYPE_GENERIC, 0, 0, 3, 3)
    header = bytes((len(payload), seq, 2, 1, cls.id))
    crc = x25crc(header + payload + bytes((cls.crc_extra,))).crc
    return b"\xfe" + header + payload + crc.to_bytes(2, "little")


RECORDS = _records()


def _write(tmp_path: Path, records: list[bytes] | bytes, name: str = "t.tlog") -> Path:
    path = tmp_path / name
    path.write_bytes(records if isinstance(records, bytes) else b"".join(records))
    return path


def _pymavlink(records: list[bytes]) -> list[object]:
    mav = mavlink.MAVLink(None)
    return [mav.decode(bytearray(r[8:])) for r in records]


def _expected_rows(records: list[bytes]) -> dict[str, list[tuple[float, object]]]:
    rows: dict[str, list[tuple[float, object]]] = {}
    for rec, msg in zip(records, _pymavlink(records), strict=True):
        key = msg.get_type()  # type: ignore[attr-defined]
        if key == "DEBUG_FLOAT_ARRAY" and msg.name in ("ctrl", "sim_truth"):  # type: ignore[attr-defined]
            key = msg.name  # type: ignore[attr-defined]
        rows.setdefault(key, []).append((int.from_bytes(rec[:8], "big") / 1e6, msg))
    return rows


def _assert_matches_pymavlink(data_streams: dict[str, dict[str, np.ndarray]], records: list[bytes]) -> None:
    expected = _expected_rows(records)
    assert set(expected) <= set(data_streams)
    for key, rows in expected.items():
        cols = data_streams[key]
        assert len(cols["wall_time_s"]) == len(rows), key
        np.testing.assert_array_equal(cols["wall_time_s"], [t for t, _ in rows])
        msgs = [m for _, m in rows]
        np.testing.assert_array_equal(cols["sysid"], [m.get_srcSystem() for m in msgs])  # type: ignore
        np.testing.assert_array_equal(cols["compid"], [m.get_srcComponent() for m in msgs])  # type: ignore
        for name in msgs[0].get_fieldnames():  # type: ignore[attr-defined]
            want = [getattr(m, name) for m in msgs]
            if key in ("ctrl", "sim_truth") and name == "data":
                fields = CTRL.fields if key == "ctrl" else SIM_TRUTH.fields
                for i, f in enumerate(fields):
                    np.testing.assert_array_equal(cols[f].astype(np.float64), [w[i] for w in want], f)
                continue
            got = cols[name]
            if got.dtype.kind == "f":  # float32 on the wire: exact in float64
                np.testing.assert_array_equal(got.astype(np.float64), np.array(want, dtype=np.float64), name)
            else:
                assert got.tolist() == want, (key, name)


def test_crc_table_matches_pymavlink() -> None:
    rng = np.random.default_rng(1)
    cols = rng.integers(0, 256, size=(40, 64), dtype=np.uint8)
    crc = _crc_columns(cols, 77)
    for j in range(cols.shape[1]):
        assert crc[j] == x25crc(bytes(cols[:, j]) + b"\x4d").crc
    assert _CRC_TABLE.dtype == np.uint16


def test_values_equal_pymavlink_for_every_type(tmp_path: Path) -> None:
    path = _write(tmp_path, RECORDS)
    calls: list[tuple[int, int]] = []
    data = read_tlog(path, progress=lambda done, total: calls.append((done, total)))
    assert data.warnings == []
    assert data.frames == len(RECORDS) and data.bad_crc == 0 and data.skipped_bytes == 0
    assert data.lost_frames == 0 and data.lost_by_sender == {(1, 1): 0, (1, 200): 0}
    assert data.counts["DEBUG_FLOAT_ARRAY"] == 9 and sum(data.counts.values()) == len(RECORDS)
    assert data.duration_s == pytest.approx(10_000 * (len(RECORDS) - 1) / 1e6)
    assert data.start_time_s == START_US / 1e6
    assert calls[-1] == (path.stat().st_size,) * 2
    _assert_matches_pymavlink(data.streams, RECORDS)
    assert set(data.streams) == {*WANTED_TYPES, "ctrl", "sim_truth"}
    assert data.streams["STATUSTEXT"]["text"].tolist() == [f"event {k}: depth limit" for k in range(3)]
    assert data.streams["DEBUG_FLOAT_ARRAY"]["name"].tolist() == ["other"] * 3
    assert np.isnan(data.streams["ctrl"]["internal_2"][1])


def test_old_ctrl_layout_is_read_into_the_current_fields(tmp_path: Path) -> None:
    from ground.logread import LEGACY_KIND, named_internals

    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    v1 = {f: float(i + 1) for i, f in enumerate(CTRL_V1.fields)}
    v3 = {f: 0.5 for f in CTRL.fields}
    records = [START_US.to_bytes(8, "big") + ap.debug_float_array_encode(
                   10_000, CTRL_V1.wire_name, CTRL_V1.array_id, CTRL_V1.encode(v1)).pack(ap),
               (START_US + 1).to_bytes(8, "big") + ap.debug_float_array_encode(
                   20_000, CTRL.wire_name, CTRL.array_id, CTRL.encode(v3)).pack(ap)]
    ctrl = read_tlog(_write(tmp_path, records)).streams["ctrl"]
    assert ctrl["time_usec"].tolist() == [10_000, 20_000]  # file order kept across layouts
    assert ctrl["thrust_n"].tolist() == [1.0, 0.5] and ctrl["depth_est_m"].tolist() == [8.0, 0.5]
    assert np.isnan(ctrl["controller"][0]) and np.isnan(ctrl["thrust_demand_n"][0])
    assert ctrl["internal_2"][0] == v1["k1"] and np.isnan(ctrl["internal_6"][0])
    named = named_internals(ctrl)
    assert named[LEGACY_KIND]["theta2"].tolist()[0] == v1["theta2"]


def test_mavlink2_truncated_payloads_are_zero_padded(tmp_path: Path) -> None:
    mav = mavlink.MAVLink(None)
    sizes: dict[str, list[bool]] = {}
    for rec in RECORDS:
        msg = mav.decode(bytearray(rec[8:]))
        sizes.setdefault(msg.get_type(), []).append(rec[9] < type(msg).unpacker.size)
    assert all(sizes["ACTUATOR_OUTPUT_STATUS"]) and sum(sizes["DEBUG_FLOAT_ARRAY"]) == 7  # "other" k>0 full
    data = read_tlog(_write(tmp_path, RECORDS))
    assert data.streams["ACTUATOR_OUTPUT_STATUS"]["actuator"].shape == (3, 32)
    assert not data.streams["ACTUATOR_OUTPUT_STATUS"]["actuator"][:, 1:].any()
    assert data.streams["HEARTBEAT"]["custom_mode"].tolist() == [0, 1, 2]  # custom_mode 0 truncated away


def test_mavlink1_frames(tmp_path: Path) -> None:
    records = [*RECORDS[:5], START_US.to_bytes(8, "big") + _v1_heartbeat(0), *RECORDS[5:]]
    data = read_tlog(_write(tmp_path, records))
    assert data.warnings == [] and data.frames == len(records)
    _assert_matches_pymavlink(data.streams, records)


def test_truncated_final_frame(tmp_path: Path) -> None:
    data = read_tlog(_write(tmp_path, b"".join(RECORDS)[:-5]))
    assert data.frames == len(RECORDS) - 1
    assert data.skipped_bytes == len(RECORDS[-1]) - 5 and data.bad_crc == 0
    assert any("ends mid-record" in w for w in data.warnings)
    _assert_matches_pymavlink(data.streams, RECORDS[:-1])


@pytest.mark.parametrize("at", [0, 20, len(RECORDS) - 1])
def test_garbage_between_records(tmp_path: Path, at: int) -> None:
    garbage = bytes(random.Random(at).randrange(256) for _ in range(37)) + b"\xfd\xfe\xfd"
    data = read_tlog(_write(tmp_path, [*RECORDS[:at], garbage, *RECORDS[at:]]))
    assert data.frames == len(RECORDS) and data.skipped_bytes == len(garbage) and data.skipped_regions == 1
    assert any(f"skipped {len(garbage)} bytes" in w for w in data.warnings)
    _assert_matches_pymavlink(data.streams, RECORDS)


def test_garbage_inside_a_frame(tmp_path: Path) -> None:
    k = 16  # ctrl DEBUG_FLOAT_ARRAY of the second round
    garbage = bytes(range(100, 130))
    damaged = RECORDS[k][:30] + garbage + RECORDS[k][30:]
    data = read_tlog(_write(tmp_path, [*RECORDS[:k], damaged, *RECORDS[k + 1:]]))
    assert data.frames == len(RECORDS) - 1
    assert data.skipped_bytes == len(damaged) and data.lost_frames == 1 and data.lost_by_sender[(1, 1)] == 1
    assert any("1 damaged record" in w for w in data.warnings)
    _assert_matches_pymavlink(data.streams, RECORDS[:k] + RECORDS[k + 1:])


def test_flipped_crc_byte(tmp_path: Path) -> None:
    k = 7
    bad = bytearray(RECORDS[k])
    bad[-1] ^= 0x5A
    data = read_tlog(_write(tmp_path, [*RECORDS[:k], bytes(bad), *RECORDS[k + 1:]]))
    assert data.bad_crc == 1 and data.frames == len(RECORDS) - 1 and data.skipped_bytes == 0
    assert data.lost_frames == 1
    assert any("bad CRC" in w for w in data.warnings)
    _assert_matches_pymavlink(data.streams, RECORDS[:k] + RECORDS[k + 1:])


@pytest.mark.parametrize("stamp", [0, 2**64 - 1])
def test_bogus_timestamp(tmp_path: Path, stamp: int) -> None:
    k = 5  # LOCAL_POSITION_NED of the first round
    records = [*RECORDS[:k], stamp.to_bytes(8, "big") + RECORDS[k][8:], *RECORDS[k + 1:]]
    data = read_tlog(_write(tmp_path, records))
    assert data.frames == len(RECORDS) and data.bad_timestamps == 1
    assert any("implausible receive time" in w for w in data.warnings)
    wall = data.streams["LOCAL_POSITION_NED"]["wall_time_s"]
    assert np.isnan(wall[0]) and np.isfinite(wall[1:]).all()
    assert data.duration_s == pytest.approx(10_000 * (len(RECORDS) - 1) / 1e6)
    others = [r for r in records if r[8 + 7] != mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED]
    _assert_matches_pymavlink({k_: v for k_, v in data.streams.items() if k_ != "LOCAL_POSITION_NED"}, others)


def test_sequence_gaps_per_sender(tmp_path: Path) -> None:
    sim_rows = [i for i, r in enumerate(RECORDS) if r[8 + 6] == 200]
    dropped = {2, 4, 5, sim_rows[1]}  # three autopilot frames, one simulator frame
    records = [r for i, r in enumerate(RECORDS) if i not in dropped]
    data = read_tlog(_write(tmp_path, records))
    assert data.lost_by_sender == {(1, 1): 3, (1, 200): 1} and data.lost_frames == 4
    assert data.frames == len(records) and data.skipped_bytes == 0
    assert any("4 frame(s) lost" in w for w in data.warnings)


@pytest.mark.parametrize("content", [b"", b"hello, this is not a telemetry log\n" * 20,
                                     bytes(random.Random(3).randrange(256) for _ in range(5000))])
def test_not_a_tlog(tmp_path: Path, content: bytes) -> None:
    path = _write(tmp_path, content, "notes.tlog")
    with pytest.raises(TlogError, match=re.escape(str(path))):
        read_tlog(path)


def test_random_damage_never_raises(tmp_path: Path) -> None:
    rng = random.Random(7)
    clean = b"".join(RECORDS)
    for trial in range(60):
        buf = bytearray(clean)
        for _ in range(rng.randrange(1, 6)):
            at = rng.randrange(len(buf))
            kind = rng.randrange(3)
            if kind == 0:
                buf[at] ^= 1 << rng.randrange(8)
            elif kind == 1:
                buf[at:at] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80)))
            else:
                del buf[at:at + rng.randrange(1, 80)]
        data = read_tlog(_write(tmp_path, bytes(buf), f"d{trial}.tlog"))
        assert 0 < data.frames <= len(RECORDS) + 1
        assert data.skipped_bytes <= len(buf)
        assert sum(data.counts.values()) == data.frames


def test_vectorized_gap_count_equals_the_frame_counter(tmp_path: Path) -> None:
    """read_tlog counts sequence gaps with numpy for speed; it must agree with the one scalar
    counter every link uses (depthpilot.frames.SequenceCounter), sender by sender."""
    from depthpilot.frames import SequenceCounter

    rng = np.random.default_rng(7)
    senders = {(1, 1): mavlink.MAVLink(None, srcSystem=1, srcComponent=1),
               (1, 200): mavlink.MAVLink(None, srcSystem=1, srcComponent=200),
               (2, 1): mavlink.MAVLink(None, srcSystem=2, srcComponent=1)}
    records, counter = [], SequenceCounter()
    for k in range(3000):
        mav = senders[list(senders)[int(rng.integers(0, 3))]]
        mav.seq = (mav.seq + int(rng.choice([0, 0, 0, 1, 5, 255]))) % 256  # drops, some wrapping
        frame = mav.heartbeat_encode(0, 0, 0, 0, 0).pack(mav)
        mav.seq = (mav.seq + 1) % 256
        assert counter.add_frame(frame)
        records.append((START_US + k).to_bytes(8, "big") + frame)
    data = read_tlog(_write(tmp_path, records))
    assert counter.lost > 1000
    assert data.lost_frames == counter.lost
    assert {k: v for k, v in data.lost_by_sender.items() if v} == counter.lost_by_sender
