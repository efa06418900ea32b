"""``depthpilot-ground identify``: a vehicle file from dive logs; ``identify plan``: the mission to fly.

    depthpilot-ground identify LOG.tlog [LOG2.tlog ...] --out VEHICLE.toml [--vehicle BASE] [--json]
                               [--plot DIR] [--sysid N] [--method output-error|equation-error|both]
    depthpilot-ground identify plan --vehicle BASE --out MISSION.toml [--max-depth M]

Exit status: 0 written, 1 refused (one line with the reason; nothing written), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
from pathlib import Path
from typing import Any

from depthpilot.extras import require

METHODS = ("output-error", "equation-error", "both")


def register(sub: Any) -> None:
    """Add ``identify`` to ``depthpilot-ground``'s sub-parsers."""
    p = sub.add_parser(
        "identify",
        help="identify a vehicle's heave dynamics from its dive logs (docs/identification.md)",
        description="identify LOG.tlog [...] --out VEHICLE.toml [--vehicle BASE]; "
        "identify plan --vehicle BASE --out MISSION.toml",
    )
    p.add_argument("logs", nargs="+", metavar="LOG.tlog|plan", help="the logs, or 'plan'")
    p.add_argument("--out", metavar="FILE", help="the vehicle file to write (plan: the mission file)")
    p.add_argument(
        "--vehicle",
        default="bluerov2",
        metavar="NAME|FILE",
        help="the base vehicle: its thrust curve, rigid mass, hull and sensor (default bluerov2)",
    )
    p.add_argument("--sysid", type=int, help="only this vehicle of the logs")
    p.add_argument(
        "--method",
        choices=METHODS,
        default="output-error",
        help="output-error (default), equation-error, or both (the first writes the file)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", metavar="DIR", help="write the measured vs fitted depth per segment")
    p.add_argument(
        "--water-density",
        type=float,
        default=1025.0,
        metavar="KG_M3",
        help="water density for pressure to depth (default 1025; 997 fresh)",
    )
    p.add_argument(
        "--min-depth",
        type=float,
        metavar="M",
        help="fit only below this depth (default: two hull heights, at least 0.5 m)",
    )
    p.add_argument(
        "--servos",
        default="5,6",
        metavar="N,N",
        help="ArduSub logs: the vertical thrusters' SERVO_OUTPUT_RAW channels (default 5,6)",
    )
    p.add_argument("--max-depth", type=float, default=10.0, metavar="M", help="(plan) the deepest depth (m)")
    p.set_defaults(func=_main)


def _fail(msg: str, code: int = 1) -> int:
    print(f"depthpilot-ground identify: {msg}", file=sys.stderr)
    return code


def _main(args: argparse.Namespace) -> int:
    from depthpilot.config import ConfigError
    from depthpilot.vehicle import load_vehicle

    if args.out is None:
        return _fail("--out FILE is required", 2)
    try:
        base = load_vehicle(args.vehicle)
    except ConfigError as exc:
        return _fail(str(exc), 2)
    if args.logs[0] == "plan":
        if len(args.logs) > 1:
            return _fail(f"plan takes no log: {' '.join(args.logs[1:])}", 2)
        return _plan(args, base)
    require("scipy", "statsmodels", "filterpy")
    if args.plot:
        require("matplotlib")
    return _identify(args, base)


def _plan(args: argparse.Namespace, base: Any) -> int:
    from identify.plan import duration_s, mission_toml, plan

    try:
        legs = plan(base, max_depth_m=args.max_depth, water_density_kg_m3=args.water_density)
    except ValueError as exc:
        return _fail(str(exc), 2)
    Path(args.out).write_text(mission_toml(legs, base, max_depth_m=args.max_depth))
    print(f"wrote {args.out}: {len(legs)} items, about {duration_s(legs) / 60:.1f} min of flight")
    return 0


def read_series(
    paths: list[str], *, sysid: int | None, water_density_kg_m3: float, servos: tuple[int, ...]
) -> list[Any]:
    """Every vehicle and boot of the logs, as series (our logs and ArduSub's)."""
    from ground.logread import boot_streams, split_boots
    from ground.tlog_reader import read_tlog
    from identify import series as ser

    water = ser.Water(density_kg_m3=water_density_kg_m3)
    out = []
    for path in paths:
        data = read_tlog(path, types=(*ser.TYPES, "DEBUG_FLOAT_ARRAY"))
        boots = split_boots(data.streams, data.records)
        for b, boot in enumerate(boots, start=1):
            streams = boot_streams(data.streams, boot) if len(boots) > 1 else data.streams
            vehicles = [boot.sysid] if boot.sysid is not None else ser.depthpilot_vehicles(streams)
            for v in vehicles:
                if sysid is not None and v != sysid:
                    continue
                tag = f"{path}#sysid={v}" + (f",boot={b}" if len(boots) > 1 else "")
                s = ser.depthpilot_series(streams, v, tag, b, water)
                if s is not None:
                    out.append(s)
        if not ser.depthpilot_vehicles(data.streams):
            for v in ser.ardusub_vehicles(data.streams):
                if sysid is None or v == sysid:
                    out += ser.ardusub_series(
                        data.streams,
                        v,
                        str(path),
                        water,
                        servos,
                        directions=ser.motor_directions(data.streams, v),
                    )
    return out


def _identify(args: argparse.Namespace, base: Any) -> int:
    from depthpilot.thrusters import ThrusterKind
    from ground.tlog_reader import TlogError
    from identify.core import Options, base_start, identify
    from identify.result import NotIdentifiableError
    from identify.vehicle_file import check_vehicle_toml, vehicle_toml

    try:
        servos = tuple(int(x) for x in args.servos.split(","))
    except ValueError:
        return _fail(f"--servos {args.servos!r}: channel numbers, e.g. 5,6", 2)
    try:
        series = read_series(args.logs, sysid=args.sysid, water_density_kg_m3=args.water_density, servos=servos)
    except (TlogError, OSError, ValueError) as exc:
        return _fail(str(exc))
    if not series:
        needs = (
            "SCALED_PRESSURE + ACTUATOR_OUTPUT_STATUS (depthpilot), or HEARTBEAT (submarine) + "
            "SCALED_PRESSURE2|GLOBAL_POSITION_INT|VFR_HUD + SERVO_OUTPUT_RAW (ArduSub)"
        )
        which = f" of sysid {args.sysid}" if args.sysid is not None else ""
        return _fail(
            f"no depth and thruster series{which} in {', '.join(args.logs)}: identification needs {needs}"
        )
    sysids = sorted({s.sysid for s in series})
    if len(sysids) > 1:
        return _fail(f"the logs hold vehicles {', '.join(map(str, sysids))}: pick one with --sysid")
    import dataclasses

    # The anchor: the base file's down-thrust (its curve times its gain_down, 1 unless measured);
    # up-thrust is identified relative to the same.
    gd = base.thrusters.gain_down
    tm = dataclasses.replace(base.thrusters, gain_up=gd).thrust_map()
    min_depth = args.min_depth if args.min_depth is not None else max(0.5, 2.0 * base.hull.height_m)
    noise_hint = max(base.sensor.noise_m(args.water_density), 0.002)
    unit = (
        "linear full scale" if base.thrusters.kind is ThrusterKind.LINEAR else f"{base.thrusters.table} curve"
    )
    anchor = f"down-thrust gain {gd:g} (the {unit} pushing down, times the base file's gain_down, is right)"
    methods = ["output-error", "equation-error"] if args.method == "both" else [args.method]
    results = []
    for method in methods:
        try:
            results.append(
                identify(
                    series,
                    tm,
                    base_start(base, args.water_density),
                    Options(min_depth_m=min_depth, method=method),
                    noise_hint_m=noise_hint,
                    anchor=anchor,
                )
            )
        except NotIdentifiableError as exc:
            return _fail(f"refused ({method}): {exc}; nothing written")
    name = f"{base.name}-identified"
    text = vehicle_toml(
        base,
        results[0],
        water_density_kg_m3=args.water_density,
        name=name,
        date=datetime.date.today().isoformat(),
    )
    from depthpilot.config import ConfigError

    try:
        check_vehicle_toml(text, args.out)
    except ConfigError as exc:
        return _fail(f"refused: the identified vehicle is not a valid vehicle file ({exc}); nothing written")
    Path(args.out).write_text(text)
    if args.plot:
        _plots(series, results[0], tm, min_depth, Path(args.plot))
    if args.json:
        print(json.dumps({"out": args.out, "results": [r.as_dict() for r in results]}, indent=2))
    else:
        _print(results, args.out)
    return 0


def _print(results: list[Any], out: str) -> None:
    from rich.console import Console
    from rich.table import Table

    from identify.model import UNITS

    console = Console()
    for r in results:
        t = Table(
            title=f"{r.method}: {r.samples} samples, {r.duration_s:.0f} s, residual "
            f"{r.residual_rms_m * 1e3:.2f} mm, {r.seconds:.1f} s"
            if math.isfinite(r.residual_rms_m)
            else f"{r.method}: {r.samples} samples, {r.duration_s:.0f} s, {r.seconds:.1f} s"
        )
        for col in ("parameter", "value", "se", "95 % interval", "unit"):
            t.add_column(col, justify="left" if col in ("parameter", "unit") else "right")
        for name, e in r.estimates.items():
            ci = f"[{e.low:.4g}, {e.high:.4g}]" if math.isfinite(e.se) else "-"
            t.add_row(
                name, f"{e.value:.5g}", f"{e.se:.2g}" if math.isfinite(e.se) else "-", ci, UNITS.get(name, "")
            )
        console.print(t)
        console.print(f"  {r.uncertainty}; {r.anchor}")
        for note in r.notes:
            if note.startswith("warning"):
                console.print(f"  [yellow]{note}[/yellow]")
    console.print(f"wrote {out}")


def _plots(series: list[Any], result: Any, tm: Any, min_depth: float, out_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from identify.model import PARAMS, predict, segments

    out_dir.mkdir(parents=True, exist_ok=True)
    theta = [result.estimates[p].value for p in PARAMS]
    k = 0
    for s in series:
        for seg in segments(s, tm, min_depth_m=min_depth):
            key = seg.source + f"@{seg.grid_s[0]:.2f}s"
            z0, w0 = result.initial.get(key, (seg.depth_m[0], 0.0))
            fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
            pred = predict(theta, seg, z0, w0)
            ax[0].plot(seg.sample_s, seg.depth_m, ".", ms=1, label="measured")
            ax[0].plot(seg.sample_s, pred, lw=1, label="identified model")
            ax[0].invert_yaxis()
            ax[0].set_ylabel("depth (m)")
            ax[0].legend()
            ax[1].plot(seg.sample_s, (seg.depth_m - pred) * 1e3, lw=0.5)
            ax[1].set_ylabel("residual (mm)")
            ax[1].set_xlabel("time (s)")
            fig.suptitle(key)
            k += 1
            fig.savefig(out_dir / f"segment-{k}.png", dpi=100)
            plt.close(fig)
