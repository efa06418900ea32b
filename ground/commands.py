"""Vehicle commands of the ground CLI (vehicles, status, arm, goto, mission, param, log).

Each function takes the parsed arguments and returns an exit code; failures raise
:class:`~ground.vehicle.GroundError` (one line, printed by ``ground/cli.py``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from depthpilot.debug_arrays import CTRL
from depthpilot.dialect import mavlink
from depthpilot.wire import (
    ARM_PARAM,
    AUTOPILOT_COMPID,
    DISARM_PARAM,
    Mode,
    custom_mode,
    is_armed,
    mode_name,
    set_mode_params,
)
from depthpilot.zenoh_link import ZenohOptions, ground_options
from ground.vehicle import GroundError, VehicleClient, survey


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


def _signing_key(args: argparse.Namespace) -> bytes | None:
    if not getattr(args, "signing_key", None):
        return None
    from depthpilot.signing import SigningKeyError, load_key

    try:
        return load_key(Path(args.signing_key))
    except SigningKeyError as exc:
        raise GroundError(str(exc)) from None


VEHICLES_HEADER = ("sysid", "mode", "armed", "depth_m")
"""Columns of ``depthpilot-ground vehicles`` (the plain output's header line)."""


def _vehicles_row(sysid: int, state: dict[str, Any]) -> list[str]:
    armed = state.get("armed")
    depth = state.get("depth_m")
    return [str(sysid), state.get("mode") or "?",
            "?" if armed is None else "armed" if armed else "disarmed",
            "?" if depth is None else f"{depth:.2f}"]


def _plain_table(rows: list[list[str]]) -> str:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
                     for row in rows)


def cmd_vehicles(args: argparse.Namespace) -> int:
    """Every vehicle on the network with its mode, armed state and depth (one Zenoh session).

    Vehicles are found by their liveliness tokens within ``--timeout`` seconds; then their
    telemetry is awaited up to ``--timeout`` seconds more, and the command returns as soon as every
    vehicle found has sent a HEARTBEAT and a LOCAL_POSITION_NED. A field not heard yet is ``?``.
    On a terminal the list is a table; otherwise (a pipe, a file) it is plain text, a header line
    then one line per vehicle in sysid order, columns aligned with spaces (split on whitespace)::

        sysid  mode        armed     depth_m
        1      DISARMED    disarmed  1.00
        2      DEPTH_HOLD  armed     2.50

    mode is the HEARTBEAT's mode name (or its custom_mode number if unknown), armed is ``armed``
    or ``disarmed``, depth_m the estimated depth in metres (positive down), two decimals.
    No vehicle found: GroundError ``no vehicle found`` (exit 1).
    """
    fleet = survey(zenoh_options(args), timeout_s=args.timeout, telemetry_timeout_s=args.timeout,
                   signing_key=_signing_key(args))
    if not fleet:
        raise GroundError("no vehicle found")
    rows = [_vehicles_row(sysid, state) for sysid, state in fleet.items()]
    if sys.stdout.isatty():
        from rich.console import Console
        from rich.table import Table

        table = Table(title="depthpilot vehicles")
        for col in ("sysid", "mode", "armed", "depth (m)"):
            table.add_column(col, justify="right")
        for row in rows:
            table.add_row(*row)
        Console().print(table)
    else:
        print(_plain_table([list(VEHICLES_HEADER), *rows]))
    return 0


def cmd_arm(args: argparse.Namespace, arm: bool) -> int:
    vehicle = _vehicle(args)
    try:
        vehicle.require(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, ARM_PARAM if arm else DISARM_PARAM,
                        what="arm" if arm else "disarm")
        print(f"vehicle {vehicle.sysid} {'armed' if arm else 'disarmed'}")
    finally:
        vehicle.close()
    return 0


def cmd_mode(args: argparse.Namespace, mode: Mode, what: str) -> int:
    vehicle = _vehicle(args)
    try:
        vehicle.require(mavlink.MAV_CMD_DO_SET_MODE, *set_mode_params(mode), what=what)
        print(f"vehicle {vehicle.sysid}: {mode.name}")
    finally:
        vehicle.close()
    return 0


GOTO_TYPE_MASK = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                  | mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                  | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                  | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                  | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                  | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
"""SET_POSITION_TARGET_LOCAL_NED type_mask of a depth setpoint: everything ignored but z."""


def cmd_goto(args: argparse.Namespace) -> int:
    vehicle = _vehicle(args)
    try:
        depth = float(args.depth)
        mask = GOTO_TYPE_MASK
        msg = vehicle.mav.set_position_target_local_ned_encode(
            0, vehicle.sysid, AUTOPILOT_COMPID, mavlink.MAV_FRAME_LOCAL_NED, mask, 0, 0, depth,
            0, 0, 0, 0, 0, 0, 0, 0)
        for _ in range(3):
            vehicle.send(msg)
            reply = vehicle.wait_for(lambda m: (
                m.get_type() == "HEARTBEAT" and m.custom_mode == custom_mode(Mode.GUIDED)) or (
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
    from ground.param_client import format_value, param_get, param_list, param_set

    if args.param_cmd == "load":
        from ground.param_files import load_param_file

        values = load_param_file(Path(args.file))  # a bad file never reaches the vehicle
    vehicle = _vehicle(args)
    try:
        if args.param_cmd == "load":
            _param_load(vehicle, values, param_set, format_value)
        elif args.param_cmd == "list":
            for name, value in param_list(vehicle).items():
                print(f"{name:16s} {format_value(value)}")
        elif args.param_cmd == "get":
            print(f"{args.name.upper()} {format_value(param_get(vehicle, args.name))}")
        else:
            try:
                value = float(args.value)
            except ValueError:
                raise GroundError(f"{args.value!r} is not a number") from None
            print(f"{args.name.upper()} {format_value(param_set(vehicle, args.name, value))}")
    finally:
        vehicle.close()
    return 0


def _param_load(vehicle: Any, values: dict[str, float], param_set: Any, format_value: Any) -> None:
    """PARAM_SET each value; a value the vehicle refuses now may be taken once another is set (a
    cross-field rule such as lambda < alpha), so refused ones are sent again while any pass makes
    progress. GroundError naming every parameter still refused."""
    pending = dict(values)
    errors: dict[str, str] = {}
    while pending:
        errors = {}
        for name, value in pending.items():
            try:
                print(f"{name} {format_value(param_set(vehicle, name, value))}")
            except GroundError as exc:
                errors[name] = str(exc)
        if len(errors) == len(pending):
            break
        pending = {n: values[n] for n in errors}
    if errors:
        raise GroundError(f"{len(errors)} of {len(values)} refused: " + "; ".join(errors.values()))
    print(f"vehicle {vehicle.sysid}: {len(values)} parameters set")


def cmd_mission(args: argparse.Namespace) -> int:
    from ground import mission_client, mission_files
    from ground.mission_client import Target

    if args.mission_cmd == "upload":
        items = mission_files.load_mission_file(Path(args.file))  # validate before connecting
    vehicle = _vehicle(args)
    target = Target(vehicle.sysid, AUTOPILOT_COMPID)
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
        if mtype == "HEARTBEAT" and msg.get_srcComponent() == AUTOPILOT_COMPID:
            state["mode"] = mode_name(msg.custom_mode)
            state["armed"] = is_armed(msg.base_mode)
        elif mtype == "LOCAL_POSITION_NED":
            state["depth_m"] = msg.z
        elif mtype == "POSITION_TARGET_LOCAL_NED":
            state["setpoint_m"] = msg.z
        elif mtype == "DEBUG_FLOAT_ARRAY" and msg.name == CTRL.name and msg.array_id == CTRL.array_id:
            state["thrust_n"] = CTRL.decode(msg.data)["thrust_n"]
        elif mtype == "MISSION_CURRENT":
            state["mission_seq"] = msg.seq
        stats = vehicle.link.stats()
        total = stats["frames"] + stats["lost"]
        state["lost_pct"] = 100.0 * stats["lost"] / total if total else 0.0

    end = time.monotonic() + (args.duration if args.duration else float("inf"))
    try:
        if args.once:
            def heartbeat(m: Any) -> bool:
                absorb(m)
                return bool(m.get_type() == "HEARTBEAT")

            got_heartbeat = vehicle.wait_for(heartbeat, 3.0)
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


def cmd_log(args: argparse.Namespace) -> int:
    path = Path(args.file)
    if path.suffix != ".tlog":
        raise GroundError(f"{path}: the log file must end in .tlog")
    if not path.parent.exists():
        raise GroundError(f"{path.parent}: no such directory")
    from rich.console import Console
    from rich.live import Live

    from ground.recorder import record_tlog

    with Live(f"{path}: waiting for frames", console=Console(stderr=True), refresh_per_second=4) as live:
        result = record_tlog(zenoh_options(args), path, sysid=args.sysid, duration_s=args.duration,
                             status=live.update)
    print(f"{path}: {result.frames} frames in {result.duration_s:.1f} s ({result.rate_hz:.0f}/s), "
          f"{result.lost} lost, longest silence {result.longest_silence_s:.2f} s")
    return 0
