"""``depthpilot-ground``: the ground-station command line.

Library code raises; this module alone prints and chooses exit codes (0 ok, 1 failure, 2 usage).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from depthpilot.config import ConfigError


def _paper(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from ground.paper import METRICS_COLUMNS, SCENARIOS, load_preset, run_paper
    from ground.paper_stack import run_paper_stack

    preset = load_preset(args.preset)
    out = Path(args.out)
    console = Console(stderr=True)
    count = len(args.only) if args.only else len(SCENARIOS)
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(f"paper scenarios ({args.preset})", total=count)
        runner = run_paper if args.fast else run_paper_stack
        rows = runner(preset, out, plot=not args.no_plots, only=args.only,
                      progress=lambda s: progress.advance(task))
    how = "in process" if args.fast else "through the stack"
    table = Table(title=f"paper scenarios ({how}), preset {args.preset} -> {out / 'metrics.csv'}")
    for col in METRICS_COLUMNS:
        table.add_column(col, justify="right")
    for row in rows:
        table.add_row(*(f"{row[c]:.4g}" if isinstance(row[c], float) else str(row[c])
                        for c in METRICS_COLUMNS))
    Console().print(table)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from ground.bench import run_core_bench, run_stack_bench

    result = (run_core_bench(args.steps) if args.fast
              else run_stack_bench(args.duration, args.realtime_s, args.preset))
    if args.soak_s > 0:
        from ground.bench import run_adaptation_soak

        result["adaptation_soak"] = run_adaptation_soak(args.soak_s)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from ground.demo import run_demo

    console = Console()
    result = run_demo(Path(args.out), preset=args.preset, controller=args.controller,
                      mission=Path(args.mission) if args.mission else None,
                      progress=lambda text: console.print(f"[dim]demo:[/dim] {text}"))
    table = Table(title=f"demo flight ({args.controller}, preset {args.preset})")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in result.summary.items():
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)
    console.print(f"log: {result.tlog}\nplot: {result.plot}")
    return 0


def _keygen(args: argparse.Namespace) -> int:
    from depthpilot.signing import SigningKeyError, write_key

    try:
        write_key(Path(args.file), overwrite=args.force)
    except (SigningKeyError, OSError) as exc:
        print(f"depthpilot-ground: {exc}", file=sys.stderr)
        return 1
    print(f"wrote a 32-byte signing key to {args.file} (mode 0600); pass --signing-key on both sides")
    return 0


def _router(args: argparse.Namespace) -> int:
    import threading

    from depthpilot.zenoh_link import ZenohOptions, open_session

    # A config file keeps its own endpoints unless --listen is given; the mode is always router.
    listen = args.listen or ([] if args.zenoh_config else ["tcp/127.0.0.1:7447"])
    session = open_session(ZenohOptions(listen=tuple(listen), connect=tuple(args.connect or ()),
                                        config_file=args.zenoh_config, mode="router"))
    where = ", ".join(listen) if listen else f"the endpoints of {args.zenoh_config}"
    print(f"zenoh router listening on {where} (Ctrl-C to stop)", flush=True)
    stop = threading.Event()
    try:
        stop.wait(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="depthpilot-ground", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("paper", help="reproduce the paper's scenarios (metrics.csv + figures)")
    p.add_argument("--fast", action="store_true",
                   help="in process: plant and autopilot core wired directly (default: SITL, autopilot "
                        "and ground as processes in lockstep, each scenario logged to a tlog)")
    p.add_argument("--out", default="paper-out", help="output directory (default: paper-out)")
    p.add_argument("--preset", default="paper", choices=("paper", "tuned"))
    p.add_argument("--only", nargs="+", metavar="SCENARIO", help="run only these scenario ids (fig1 ... fig10)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_paper)
    b = sub.add_parser("bench", help="benchmarks")
    b.add_argument("--fast", action="store_true",
                   help="core only (step cost, in-process speed); default: SITL + autopilot processes")
    b.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the lockstep run")
    b.add_argument("--realtime-s", type=float, default=10.0, help="seconds of the --speed 1 run")
    b.add_argument("--preset", default="paper", choices=("paper", "tuned"),
                   help="settings of the flown stack (paper: ASMC + Kalman filter; tuned: + ESO)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--steps", type=int, default=20_000, help="steps per step-cost sample")
    b.add_argument("--soak-s", type=float, default=0.0,
                   help="also fly S seconds of noisy ASMC, paper vs robust adaptation (3600 = 1 h)")
    b.set_defaults(func=_bench)
    an = sub.add_parser("analyze", help="metrics of tlogs (side by side), --json/--csv, --plot DIR")
    an.add_argument("logs", nargs="+", metavar="LOG.tlog")
    an.add_argument("--json", action="store_true", help="print the reports as JSON")
    an.add_argument("--csv", action="store_true", help="print the reports as CSV (one row per log)")
    an.add_argument("--plot", metavar="DIR", help="write PNG figures to DIR")
    an.add_argument("--cutoff-hz", type=float, default=1.0,
                    help="chattering: share of thrust power above this frequency (default 1 Hz)")
    an.add_argument("--all", action="store_true", help="show every metric in the table")
    an.set_defaults(func=lambda args: __import__("ground.analyze_cmd", fromlist=["x"]).cmd_analyze(args))
    kg = sub.add_parser("keygen", help="write a new 32-byte MAVLink signing key to FILE")
    kg.add_argument("file")
    kg.add_argument("--force", action="store_true", help="replace an existing key file")
    kg.set_defaults(func=_keygen)
    r = sub.add_parser("router", help="run a Zenoh router (for a fleet, or other machines)")
    r.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="endpoint to listen on (repeatable; default tcp/127.0.0.1:7447)")
    r.add_argument("--connect", action="append", metavar="ENDPOINT", help="other routers")
    r.add_argument("--zenoh-config", type=Path, help="Zenoh json5 configuration file")
    r.add_argument("--duration", type=float, help="stop after S seconds (default: Ctrl-C)")
    r.set_defaults(func=_router)
    d = sub.add_parser("demo", help="SITL + autopilot + ground: fly the demo mission, log, analyse")
    d.add_argument("--out", default="demo-out", help="output directory (default: demo-out)")
    d.add_argument("--preset", default="tuned", choices=("paper", "tuned"))
    d.add_argument("--controller", default="asmc", choices=("smc", "asmc", "pid"))
    d.add_argument("--mission", help="mission file (TOML or QGC WPL) instead of the demo mission")
    d.set_defaults(func=_demo)
    _vehicle_commands(sub)
    return parser


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sysid", type=int, help="vehicle to talk to (default: the only one found)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to (repeatable; default tcp/127.0.0.1:7447)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT", help="Zenoh endpoint to listen on")
    p.add_argument("--zenoh-config", type=Path, help="Zenoh json5 configuration file")
    p.add_argument("--timeout", type=float, default=3.0, help="seconds to find the vehicle (default 3)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key (see keygen)")


def _vehicle_commands(sub: Any) -> None:
    from ground import commands as c

    v = sub.add_parser("vehicles", help="list the vehicles on the Zenoh network")
    _common(v)
    v.set_defaults(func=c.cmd_vehicles)
    st = sub.add_parser("status", help="live table: mode, armed, depth, setpoint, thrust, mission, link")
    _common(st)
    st.add_argument("--once", action="store_true", help="print one table and exit")
    st.add_argument("--duration", type=float, help="stop after S seconds")
    st.set_defaults(func=c.cmd_status)
    for name, arm in (("arm", True), ("disarm", False)):
        a = sub.add_parser(name, help=f"{name} the vehicle")
        _common(a)
        a.set_defaults(func=lambda args, arm=arm: c.cmd_arm(args, arm))
    for name, mode in (("hold", 1), ("auto", 2)):
        m = sub.add_parser(name, help=f"switch to {c.MODE_NAMES[mode]}")
        _common(m)
        m.set_defaults(func=lambda args, mode=mode, name=name: c.cmd_mode(args, mode, name))
    g = sub.add_parser("goto", help="guided: go to DEPTH (m, positive down)")
    _common(g)
    g.add_argument("depth", type=float)
    g.set_defaults(func=c.cmd_goto)
    mi = sub.add_parser("mission", help="upload, download, start, clear the depth mission")
    msub = mi.add_subparsers(dest="mission_cmd", required=True)
    for name, help_text in (("upload", "upload FILE (TOML depth mission or QGC WPL 110)"),
                            ("download", "download to FILE (QGC WPL) or print"),
                            ("start", "start the mission (AUTO)"), ("clear", "clear the mission")):
        sp = msub.add_parser(name, help=help_text)
        _common(sp)
        if name == "upload":
            sp.add_argument("file")
        elif name == "download":
            sp.add_argument("file", nargs="?")
        sp.set_defaults(func=c.cmd_mission)
    pa = sub.add_parser("param", help="list, get, set parameters")
    psub = pa.add_subparsers(dest="param_cmd", required=True)
    pl = psub.add_parser("list")
    _common(pl)
    pg = psub.add_parser("get")
    _common(pg)
    pg.add_argument("name")
    ps = psub.add_parser("set")
    _common(ps)
    ps.add_argument("name")
    ps.add_argument("value")
    for sp in (pl, pg, ps):
        sp.set_defaults(func=c.cmd_param)
    lg = sub.add_parser("log", help="record every frame to FILE.tlog")
    _common(lg)
    lg.add_argument("file")
    lg.add_argument("--duration", type=float, help="stop after S seconds (default: Ctrl-C)")
    lg.set_defaults(func=c.cmd_log)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from depthpilot.signing import SigningKeyError
    from depthpilot.zenoh_link import ZenohLinkError
    from ground.mission_client import MissionClientError
    from ground.mission_files import MissionFileError
    from ground.vehicle import GroundError

    try:
        return int(args.func(args))
    except (GroundError, ZenohLinkError, MissionFileError, MissionClientError, SigningKeyError) as exc:
        print(f"depthpilot-ground: {exc}", file=sys.stderr)
        return 1
    except ConfigError as exc:
        print(f"depthpilot-ground: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"depthpilot-ground: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("depthpilot-ground: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
