"""Benchmark: :func:`ground.tlog_reader.read_tlog` against pymavlink's mavlogdump.py.

``python -m ground.bench_tlog [--frames 1000000]`` builds (once, cached in the temp dir) a tlog
with our telemetry mix, times read_tlog on it, then mavlogdump.py with ``--types`` of the analysed
types and with all types (output to /dev/null), and prints JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from depthpilot.link import mavlink
from depthpilot.wire import (
    AUTOPILOT_COMPID,
    CTRL_ARRAY_ID,
    CTRL_ARRAY_NAME,
    SIM_TRUTH_ARRAY_ID,
    SIM_TRUTH_NAME,
    SITL_COMPID,
)
from ground.tlog_reader import WANTED_TYPES, read_tlog

START_US = 1_750_000_000_000_000
TICK_US = 20_000
"""50 Hz telemetry tick."""


def _tick_messages(ap: mavlink.MAVLink, sim: mavlink.MAVLink, k: int) -> list[tuple[mavlink.MAVLink, object]]:
    """Messages of one 50 Hz tick ``k``: fast streams every tick, 1 Hz ones every 50th."""
    t_us = k * TICK_US
    ms = t_us // 1000
    depth_m = 5.0 + 2.0 * math.sin(k * 0.01)
    rate = 0.02 * math.cos(k * 0.01)
    accel = -0.0002 * math.sin(k * 0.01)
    thrust = 10.0 * math.sin(k * 0.013)
    ctrl = [thrust, 0.01 * k % 3, -0.1, 1.5, 0.7, 0.3, 0.2, depth_m, rate, accel, depth_m + 0.01, rate, accel,
            1.0, 0.0]
    out: list[tuple[mavlink.MAVLink, object]] = [
        (ap, ap.debug_float_array_encode(t_us, CTRL_ARRAY_NAME, CTRL_ARRAY_ID,
                                         ctrl + [0.0] * (58 - len(ctrl)))),
        (ap, ap.local_position_ned_encode(ms, 0.0, 0.0, depth_m, 0.0, 0.0, rate)),
        (ap, ap.scaled_pressure_encode(ms, 1013.25 + depth_m * 100.5, 0.0, 1520)),
        (ap, ap.position_target_local_ned_encode(ms, 1, 0x0DDB, 0.0, 0.0, depth_m + 0.01, 0.0, 0.0, rate,
                                                 0.0, 0.0, accel, 0.0, 0.0)),
        (ap, ap.actuator_output_status_encode(t_us, 1, [thrust / 100.0] + [0.0] * 31)),
        (sim, sim.hil_state_quaternion_encode(t_us, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0, 0,
                                              round(-depth_m * 1000), 0, 0, round(rate * 100), 0, 0, 0, 0,
                                              round(accel * 102))),
        (sim, sim.debug_float_array_encode(t_us, SIM_TRUTH_NAME, SIM_TRUTH_ARRAY_ID,
                                           [depth_m, rate, accel, thrust, 0.5] + [0.0] * 53)),
    ]
    if k % 50 == 0:
        out += [(ap, ap.heartbeat_encode(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, 209, 1, 4)),
                (sim, sim.heartbeat_encode(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4)),
                (ap, ap.sys_status_encode(0x20000, 0x20000, 0x20000, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0)),
                (ap, ap.mission_current_encode(k // 5000))]
    if k % 500 == 0:
        text = f"waypoint {k // 500} reached".encode()
        out.append((ap, ap.statustext_encode(mavlink.MAV_SEVERITY_INFO, text)))
    return out


def generate(path: Path, frames: int) -> None:
    """Write a tlog of ``frames`` frames of the depthpilot telemetry mix to ``path``."""
    ap = mavlink.MAVLink(None, srcSystem=1, srcComponent=AUTOPILOT_COMPID)
    sim = mavlink.MAVLink(None, srcSystem=1, srcComponent=SITL_COMPID)
    tmp = path.with_suffix(".part")
    written, k = 0, 0
    with tmp.open("wb") as fh:
        out = bytearray()
        while written < frames:
            for j, (mav, msg) in enumerate(_tick_messages(ap, sim, k)):
                if written == frames:
                    break
                out += (START_US + k * TICK_US + 37 * j).to_bytes(8, "big")
                out += msg.pack(mav)  # type: ignore[attr-defined]
                mav.seq = (mav.seq + 1) % 256  # MAVLink.send() would do this
                written += 1
            k += 1
            if len(out) > 1 << 22:
                fh.write(out)
                out.clear()
        fh.write(out)
    tmp.replace(path)


def cached_log(frames: int) -> Path:
    """The benchmark log for ``frames`` frames, generated on first use."""
    folder = Path(tempfile.gettempdir()) / "depthpilot-bench-tlog"
    folder.mkdir(exist_ok=True)
    path = folder / f"telemetry-{frames}-v1.tlog"
    if not path.exists():
        generate(path, frames)
    return path


def time_mavlogdump(path: Path, types: list[str] | None) -> float:
    """Wall time (s) of ``python -m pymavlink.tools.mavlogdump [--types ...] path > /dev/null``."""
    cmd = [sys.executable, "-m", "pymavlink.tools.mavlogdump"]
    if types:
        cmd += ["--types", ",".join(types)]
    t0 = time.perf_counter()
    subprocess.run([*cmd, str(path)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=3, help="read_tlog runs (best is reported)")
    parser.add_argument("--no-all", action="store_true", help="skip the mavlogdump run over all types")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    path = cached_log(args.frames)
    gen_s = time.perf_counter() - t0
    path.read_bytes()  # both readers then start from the page cache
    best = math.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        data = read_tlog(path)
        best = min(best, time.perf_counter() - t0)
    if data.frames != args.frames or data.warnings:
        raise SystemExit(f"read_tlog read {data.frames} frames, warnings {data.warnings}")
    dump_s = time_mavlogdump(path, list(WANTED_TYPES))
    result: dict[str, object] = {"frames": data.frames, "file_bytes": path.stat().st_size,
                                 "read_tlog_s": round(best, 3), "mavlogdump_s": round(dump_s, 2),
                                 "mavlogdump_mode": "--types " + ",".join(WANTED_TYPES),
                                 "speedup": round(dump_s / best, 1)}
    if not args.no_all:
        all_s = time_mavlogdump(path, None)
        result |= {"mavlogdump_all_types_s": round(all_s, 2), "speedup_all_types": round(all_s / best, 1)}
    result["generate_s"] = round(gen_s, 1)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
