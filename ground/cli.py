"""``depthpilot-ground``: the ground-station command line.

Library code raises; this module alone prints and chooses exit codes (0 ok, 1 failure, 2 usage).
The ground station imports neither vehicle package: commands that fly the vehicle in process or
start its processes (``demo``, ``paper``, ``bench``...) come from the in-process lab (``lab/``)
through the entry-point group :data:`PLUGIN_GROUP` (``pyproject.toml``), loaded when the parser is
built; a lab that fails to load leaves the ground commands working.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from depthpilot.config import ConfigError
from depthpilot.extras import missing_extra
from depthpilot.wire import ZENOH_LISTEN_DEFAULT, Mode

PLUGIN_GROUP = "depthpilot.ground_commands"
"""Entry points ``name = "module:register"``; ``register(subparsers)`` adds sub-commands."""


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

    from depthpilot.zenoh_link import ZenohOptions, listen_endpoints, open_session

    # A config file keeps its own endpoints unless --listen is given; the mode is always router.
    listen = args.listen or ([] if args.zenoh_config else [ZENOH_LISTEN_DEFAULT])
    options = ZenohOptions(listen=tuple(listen), connect=tuple(args.connect or ()),
                           config_file=args.zenoh_config, mode="router")
    session = open_session(options)
    where = ", ".join(listen_endpoints(options)) or "no endpoint"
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
                   help=f"endpoint to listen on (repeatable; default {ZENOH_LISTEN_DEFAULT})")
    r.add_argument("--connect", action="append", metavar="ENDPOINT", help="other routers")
    r.add_argument("--zenoh-config", type=Path, help="Zenoh json5 configuration file")
    r.add_argument("--duration", type=float, help="stop after S seconds (default: Ctrl-C)")
    r.set_defaults(func=_router)
    _vehicle_commands(sub)
    _plugin_commands(sub)
    return parser


def _plugin_commands(sub: Any) -> None:
    for entry in entry_points(group=PLUGIN_GROUP):
        try:
            entry.load()(sub)
        except Exception as exc:  # a broken plug-in must not take the ground station down
            print(f"depthpilot-ground: commands of {entry.value} unavailable: {exc}", file=sys.stderr)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sysid", type=int, help="vehicle to talk to (default: the only one found)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help=f"Zenoh endpoint to connect to (repeatable; default {ZENOH_LISTEN_DEFAULT})")
    p.add_argument("--listen", action="append", metavar="ENDPOINT", help="Zenoh endpoint to listen on")
    p.add_argument("--zenoh-config", type=Path, help="Zenoh json5 configuration file")
    p.add_argument("--timeout", type=float, default=3.0, help="seconds to find the vehicle (default 3)")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key (see keygen)")


def _vehicle_commands(sub: Any) -> None:
    from ground import commands as c

    v = sub.add_parser("vehicles", help="list the vehicles on the Zenoh network: mode, armed, depth")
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
    for name, mode in (("hold", Mode.DEPTH_HOLD), ("auto", Mode.AUTO), ("surface", Mode.SURFACE)):
        m = sub.add_parser(name, help=f"switch to {mode.name}")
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
    pf = psub.add_parser("load", help="set every parameter of FILE: NAME VALUE lines (.parm, MAVProxy), QGC "
                                      ".params rows, or a --params-file / tune params.json")
    _common(pf)
    pf.add_argument("file")
    for sp in (pl, pg, ps, pf):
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
    except (GroundError, ZenohLinkError, MissionFileError, MissionClientError, SigningKeyError,
            ConfigError, OSError) as exc:
        print(f"depthpilot-ground: {exc}", file=sys.stderr)
        return 1
    except ImportError as exc:  # a heavy import of a command: which extra provides it, in one line
        why = missing_extra(exc, getattr(args, "command", None))
        if why is None:
            raise
        print(f"depthpilot-ground {args.command}: {why}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("depthpilot-ground: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
