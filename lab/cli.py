"""The lab's sub-commands of ``depthpilot-ground``: ``demo``, ``sim``, ``paper``, ``bench``.

Registered through the entry-point group ``depthpilot.ground_commands`` (``pyproject.toml``).
Building the parser imports nothing of the vehicle (choices come from the wire contract's kinds
and presets); each command imports the lab when it runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from depthpilot import kinds
from depthpilot.presets import PRESETS


def _paper(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from lab.paper import METRICS_COLUMNS, SCENARIOS, load_preset, run_paper
    from lab.paper_stack import run_paper_stack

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
    from lab.bench import run_core_bench, run_stack_bench

    result = (run_core_bench(args.steps) if args.fast
              else run_stack_bench(args.duration, args.realtime_s, args.preset))
    if args.soak_s > 0:
        from lab.bench import run_adaptation_soak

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

    from lab.demo import run_demo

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


def _sim(args: argparse.Namespace) -> int:
    from lab.sim import SimError, SimOptions, run_sim

    try:
        options = SimOptions(run_dir=Path(args.run_dir), vehicles=args.vehicles, preset=args.preset,
                             controller=args.controller, speed=args.speed, gcs=args.gcs, router=args.router,
                             signing_key=Path(args.signing_key) if args.signing_key else None,
                             zenoh_port=args.zenoh_port, sim_port=args.sim_port,
                             up_timeout_s=args.up_timeout)
        return run_sim(options)
    except SimError as exc:
        print(f"depthpilot-ground sim: {exc}", file=sys.stderr)
        return 1


def register(sub: Any) -> None:
    """Add the lab's sub-commands to ``depthpilot-ground``'s sub-parsers."""
    controllers = kinds.controllers()
    p = sub.add_parser("paper", help="reproduce the paper's scenarios (metrics.csv + figures)")
    p.add_argument("--fast", action="store_true",
                   help="in process: plant and autopilot core wired directly (default: SITL, autopilot "
                        "and ground as processes in lockstep, each scenario logged to a tlog)")
    p.add_argument("--out", default="paper-out", help="output directory (default: paper-out)")
    p.add_argument("--preset", default="paper", choices=PRESETS)
    p.add_argument("--only", nargs="+", metavar="SCENARIO", help="run only these scenario ids (fig1 ... fig10)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_paper)
    b = sub.add_parser("bench", help="benchmarks")
    b.add_argument("--fast", action="store_true",
                   help="core only (step cost, in-process speed); default: SITL + autopilot processes")
    b.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the lockstep run")
    b.add_argument("--realtime-s", type=float, default=10.0, help="seconds of the --speed 1 run")
    b.add_argument("--preset", default="paper", choices=PRESETS,
                   help="settings of the flown stack (paper: ASMC + Kalman filter; tuned: + ESO)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--steps", type=int, default=20_000, help="steps per step-cost sample")
    b.add_argument("--soak-s", type=float, default=0.0,
                   help="also fly S seconds of noisy ASMC, paper vs robust adaptation (3600 = 1 h)")
    b.set_defaults(func=_bench)
    from depthpilot.wire import SIM_PORT_DEFAULT, ZENOH_PORT_DEFAULT

    sm = sub.add_parser("sim", help="start N simulated vehicles (SITL + autopilot each), as sim_vehicle.py",
                        description="Start simulated vehicles until Ctrl-C: sysids 1..N, in real time by "
                                    "default, a Zenoh router for N > 1, a GCS endpoint per vehicle with --gcs.")
    sm.add_argument("--vehicles", type=int, default=1, help="how many (sysids 1..N; default 1)")
    sm.add_argument("--preset", default="tuned", choices=PRESETS, help="vehicle and autopilot settings")
    sm.add_argument("--controller", choices=[k.name for k in kinds.controllers()],
                    help="depth controller (default: the preset's)")
    sm.add_argument("--speed", type=float, default=1.0,
                    help="SITL real-time factor: 1 = wall clock (default), 0 = lockstep flat out")
    sm.add_argument("--gcs", metavar="URL",
                    help="plain MAVLink endpoint of vehicle 1, e.g. udpout:127.0.0.1:14550; vehicle i gets "
                         "port + 10 (i - 1), as ArduPilot SITL instances")
    sm.add_argument("--router", action="store_true", help="a Zenoh router even for one vehicle")
    sm.add_argument("--run-dir", default="sim-run",
                    help="parameter files, missions and child logs (default: sim-run)")
    sm.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key of the ground links")
    sm.add_argument("--zenoh-port", type=int, default=ZENOH_PORT_DEFAULT,
                    help=f"Zenoh port on loopback (default {ZENOH_PORT_DEFAULT})")
    sm.add_argument("--sim-port", type=int, default=SIM_PORT_DEFAULT,
                    help=f"vehicle 1's simulator-link UDP port, vehicle i's + 10 (i - 1) "
                         f"(default {SIM_PORT_DEFAULT})")
    sm.add_argument("--up-timeout", type=float, default=60.0, help="seconds for every vehicle to come up")
    sm.set_defaults(func=_sim)
    d = sub.add_parser("demo", help="SITL + autopilot + ground: fly the demo mission, log, analyse")
    d.add_argument("--out", default="demo-out", help="output directory (default: demo-out)")
    d.add_argument("--preset", default="tuned", choices=PRESETS)
    d.add_argument("--controller", default="asmc", choices=[k.name for k in controllers],
                   help="; ".join(f"{k.name}: {k.summary}" for k in controllers))
    d.add_argument("--mission", help="mission file (TOML or QGC WPL) instead of the demo mission")
    d.set_defaults(func=_demo)
