"""Vehicle commands of the ground CLI (vehicles, status, arm, goto, mission, param, log).

Each function takes the parsed arguments and returns an exit code; failures raise
:class:`~ground.vehicle.GroundError` (one line, printed by ``ground/cli.py``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from depthpilot.link import mavlink
from depthpilot.wire import GROUND_SYSID
from depthpilot.zenoh_link import ZenohGroundEndpoint, ZenohOptions, ground_options, open_session
from ground.vehicle import GROUND_COMPID, GroundError, VehicleClient, discover

MODE_NAMES = {0: "DISARMED", 1: "DEPTH_HOLD", 2: "AUTO", 3: "GUIDED"}


def zenoh_options(args: argparse.Namespace) -> ZenohOptions:
    return ground_options(args.listen or (), args.connect or None, args.zenoh_config)


def _vehicle(args: argparse.Namespace) -> VehicleClient:
    key = None
    if getattr(args, "signing_key", None):
        from depthpilot.signing import SigningKeyError, load_key

        try:
            key = load_key(Path(args.signing_key))
        except SigningKeyError as exc:
            raise GroundError(str(exc)) from None
    return VehicleClient(zenoh_options(args), args.sysid, discover_timeout_s=args.timeout, signing_key=key)


def cmd_vehicles(args: argparse.Namespace) -> int:
    found = discover(zenoh_options(args), timeout_s=args.timeout)
    if not found:
        raise GroundError("no vehicle found")
    for sysid in found:
        print(sysid)
    return 0


def cmd_arm(args: argparse.Namespace, arm: bool) -> int:
    vehicle = _vehicle(args)
    try:
        vehicle.require(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0,
                        what="arm" if arm else "disarm")
        print(f"vehicle {vehicle.sysid} {'armed' if arm else 'disarmed'}")
    finally:
        vehicle.close()
    return 0


def cmd_mode(args: argparse.Namespace, mode: int, what: str) -> int:
    vehicle = _vehicle(args)
    try:
        vehicle.require(mavlink.MAV_CMD_DO_SET_MODE, float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                        float(mode), what=what)
        print(f"vehicle {vehicle.sysid}: {MODE_NAMES[mode]}")
    finally:
        vehicle.close()
    return 0


def cmd_goto(args: argparse.Namespace) -> int:
    vehicle = _vehicle(args)
    try:
        depth = float(args.depth)
        mask = 0xFFF & ~mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
        msg = vehicle.mav.set_position_target_local_ned_encode(
            0, vehicle.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, 0, 0, depth, 0, 0, 0, 0, 0, 0, 0, 0)
        for _ in range(3):
            vehicle.send(msg)
            reply = vehicle.wait_for(lambda m: (
                m.get_type() == "HEARTBEAT" and m.custom_mode == 3) or (
                m.get_type() == "STATUSTEXT" and "refused" in m.text) or (
                m.get_type() == "POSITION_TARGET_LOCAL_NED" and abs(m.z - depth) < 1e-3), 1.5)
            if reply is None:
                continue
            if reply.get_type() == "STATUSTEXT":
                raise GroundError(f"goto {depth:g} m refused: {reply.text}")
            print(f"vehicle {vehicle.sysid}: going to {depth:g} m")
            return 0
        raise GroundError("timeout: the vehicle did not take the setpoint (armed?)")
    finally:
        vehicle.close()


def cmd_param(args: argparse.Namespace) -> int:
    from ground.param_client import param_get, param_list, param_set

    vehicle = _vehicle(args)
    try:
        if args.param_cmd == "list":
            for name, value in param_list(vehicle).items():
                print(f"{name:16s} {value:g}")
        elif args.param_cmd == "get":
            print(f"{args.name.upper()} {param_get(vehicle, args.name):g}")
        else:
            try:
                value = float(args.value)
            except ValueError:
                raise GroundError(f"{args.value!r} is not a number") from None
            print(f"{args.name.upper()} {param_set(vehicle, args.name, value):g}")
    finally:
        vehicle.close()
    return 0


def cmd_mission(args: argparse.Namespace) -> int:
    from ground import mission_client, mission_files

    if args.mission_cmd == "upload":
        items = mission_files.load_mission_file(Path(args.file))  # validate before connecting
    vehicle = _vehicle(args)
    target = (vehicle.sysid, 1)
    try:
        if args.mission_cmd == "upload":
            mission_client.upload(vehicle, vehicle.mav, items, target)
            print(f"uploaded {len(items)} items to vehicle {vehicle.sysid}")
        elif args.mission_cmd == "download":
            items = mission_client.download(vehicle, vehicle.mav, target)
            if args.file:
                mission_files.save_qgc_wpl(items, Path(args.file))
                print(f"downloaded {len(items)} items to {args.file}")
            else:
                for item in items:
                    print(mission_files.describe(item))
        elif args.mission_cmd == "clear":
            mission_client.clear(vehicle, vehicle.mav, target)
            print(f"vehicle {vehicle.sysid}: mission cleared")
        elif args.mission_cmd == "start":
            vehicle.require(mavlink.MAV_CMD_MISSION_START, 0.0, 0.0, what="mission start")
            print(f"vehicle {vehicle.sysid}: mission started")
    except mission_client.MissionClientError as exc:
        raise GroundError(str(exc)) from None
    finally:
        vehicle.close()
    return 0


def _status_row(state: dict[str, Any]) -> list[str]:
    def f(key: str, fmt: str) -> str:
        value = state.get(key)
        return "-" if value is None else format(value, fmt)

    return [str(state.get("sysid", "-")), state.get("mode", "-"), "yes" if state.get("armed") else "no",
            f("depth_m", ".3f"), f("setpoint_m", ".3f"), f("thrust_n", ".2f"), f("mission_seq", "d"),
            f("lost_pct", ".2f")]


def cmd_status(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    vehicle = _vehicle(args)
    state: dict[str, Any] = {"sysid": vehicle.sysid}

    def table() -> Table:
        t = Table(title=f"depthpilot vehicle {vehicle.sysid}")
        for col in ("sysid", "mode", "armed", "depth (m)", "setpoint (m)", "thrust (N)", "mission item",
                    "link loss (%)"):
            t.add_column(col, justify="right")
        t.add_row(*_status_row(state))
        return t

    def absorb(msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT" and msg.get_srcComponent() == 1:
            state["mode"] = MODE_NAMES.get(msg.custom_mode, str(msg.custom_mode))
            state["armed"] = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif mtype == "LOCAL_POSITION_NED":
            state["depth_m"] = msg.z
        elif mtype == "POSITION_TARGET_LOCAL_NED":
            state["setpoint_m"] = msg.z
        elif mtype == "DEBUG_FLOAT_ARRAY" and msg.name == "ctrl":
            state["thrust_n"] = msg.data[0]
        elif mtype == "MISSION_CURRENT":
            state["mission_seq"] = msg.seq
        stats = vehicle.link.stats()
        total = stats["frames"] + stats["lost"]
        state["lost_pct"] = 100.0 * stats["lost"] / total if total else 0.0

    end = time.monotonic() + (args.duration if args.duration else float("inf"))
    try:
        if args.once:
            got_heartbeat = vehicle.wait_for(lambda m: (absorb(m), m.get_type() == "HEARTBEAT")[1], 3.0)
            if got_heartbeat is None:
                raise GroundError("timeout: no HEARTBEAT")
            settle = time.monotonic() + 0.3
            while time.monotonic() < settle:
                msg = vehicle.recv(0.05)
                if msg is not None:
                    absorb(msg)
            Console().print(table())
            return 0
        with Live(table(), refresh_per_second=5) as live:
            while time.monotonic() < end:
                msg = vehicle.recv(0.1)
                if msg is not None:
                    absorb(msg)
                live.update(table())
    except KeyboardInterrupt:
        pass
    finally:
        vehicle.close()
    return 0


def frame_msgid(frame: bytes) -> int | None:
    """Message id from a raw MAVLink 1/2 header, without decoding."""
    if len(frame) >= 10 and frame[0] == 0xFD:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    if len(frame) >= 6 and frame[0] == 0xFE:
        return frame[5]
    return None


def record_tlog(options: ZenohOptions, path: Path, *, sysid: int | None, duration_s: float | None,
                stop: Any = None, live: bool = True, stop_after: Any = None,
                ready: Any = None) -> dict[str, float]:
    """Write every frame of vehicle ``sysid`` (all vehicles when None) to ``path`` until
    ``duration_s`` passes, ``stop()`` is true, or a frame for which ``stop_after(frame)`` holds was
    written.
    ``ready()`` is called once subscribed. Returns frames, rate and frames lost."""
    from rich.console import Console
    from rich.live import Live

    from ground.tlog import TlogWriter

    session = open_session(options)
    link = ZenohGroundEndpoint(options, sysid=sysid, src_sysid=GROUND_SYSID, src_compid=GROUND_COMPID,
                               session=session)
    writer = TlogWriter(path)
    if ready is not None:
        ready()
    start = time.monotonic()
    end = start + duration_s if duration_s else float("inf")

    gap = {"last": None, "max": 0.0}

    def line() -> str:
        c = writer.counter
        elapsed = max(1e-9, time.monotonic() - start)
        return (f"{path}: {c.frames} frames, {c.frames / elapsed:.0f} frames/s, "
                f"{c.lost} lost (sequence gaps), {c.bad} bad, longest silence {gap['max']:.2f} s")

    console = Console(stderr=True)
    try:
        with Live(line(), console=console, refresh_per_second=4, transient=not live) as status:
            last = 0.0
            finished = False
            while not finished and time.monotonic() < end and not (stop is not None and stop()):
                for _, frame in link.samples(0.05):
                    writer.write(frame)
                    arrived = time.monotonic()
                    if gap["last"] is not None:
                        gap["max"] = max(gap["max"], arrived - gap["last"])
                    gap["last"] = arrived
                    if stop_after is not None and stop_after(frame):
                        finished = True
                        break
                now = time.monotonic()
                if now - last > 0.25:
                    status.update(line())
                    last = now
            if not finished:
                for _, frame in link.samples(0.0):
                    writer.write(frame)
    except KeyboardInterrupt:
        pass
    finally:
        writer.close()
        link.close()
        session.close()
    elapsed = time.monotonic() - start
    c = writer.counter
    return {"frames": c.frames, "rate_hz": c.frames / elapsed if elapsed else 0.0, "lost": c.lost,
            "bad": c.bad, "duration_s": elapsed, "longest_silence_s": gap["max"]}


def cmd_log(args: argparse.Namespace) -> int:
    path = Path(args.file)
    if path.suffix != ".tlog":
        raise GroundError(f"{path}: the log file must end in .tlog")
    if not path.parent.exists():
        raise GroundError(f"{path.parent}: no such directory")
    result = record_tlog(zenoh_options(args), path, sysid=args.sysid, duration_s=args.duration)
    print(f"{path}: {result['frames']} frames in {result['duration_s']:.1f} s "
          f"({result['rate_hz']:.0f}/s), {result['lost']} lost, longest silence "
          f"{result['longest_silence_s']:.2f} s")
    return 0
