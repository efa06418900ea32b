"""The lab's sub-commands of ``depthpilot-ground``: ``demo``, ``sim``, ``paper``, ``bench``, ``campaign``.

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
from depthpilot.presets import PRESETS, presets_help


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
    shown = [c for c in METRICS_COLUMNS if c != "variant"]
    for col in shown:
        table.add_column(col, justify="right")
    for row in rows:
        table.add_row(*(f"{row[c]:.4g}" if isinstance(row[c], float) else str(row[c]) for c in shown))
    variants = sorted({(row["controller"], row["variant"]) for row in rows})
    table.caption = "; ".join(f"{kind}: {variant}" for kind, variant in variants)
    Console().print(table)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from lab.bench import run_core_bench, run_stack_bench

    result = (run_core_bench(args.steps) if args.fast
              else run_stack_bench(args.duration, args.realtime_s, args.preset, runs=args.runs,
                                   transports=args.transport))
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
    import dataclasses

    from autopilot.config import controller_label
    from autopilot.registry import ControllerKind
    from lab.paper import load_preset

    flown = dataclasses.replace(load_preset(args.preset).autopilot, controller=ControllerKind(args.controller))
    table = Table(title=f"demo flight ({controller_label(flown)}, preset {args.preset})")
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


def _campaign(args: argparse.Namespace) -> int:
    from rich.console import Console

    from depthpilot.config import ConfigError

    console = Console(stderr=True)
    try:
        if args.spec == "replay":
            return _campaign_replay(args, console)
        if args.dir is not None:
            raise ConfigError(f"unexpected argument {args.dir!r} "
                              "(replay: campaign replay DIR --run ARM/SAMPLE)")
        if args.out is None:
            raise ConfigError("campaign SPEC.toml needs --out DIR")
        return _campaign_run(args, console)
    except ConfigError as exc:
        print(f"depthpilot-ground campaign: {exc}", file=sys.stderr)
        return 2


def _campaign_run(args: argparse.Namespace, console: Any) -> int:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from depthpilot.config import ConfigError
    from lab.campaign.engine import CampaignError, EngineOptions, run_campaign
    from lab.campaign.report import write_report
    from lab.campaign.spec import load_spec
    from lab.campaign.store import CampaignStore, columns

    if args.workers is not None and args.workers < 1 and not args.scheduler:
        raise ConfigError("--workers must be >= 1")
    spec = load_spec(Path(args.spec))
    out = Path(args.out)
    options = EngineOptions(workers=args.workers, scheduler=args.scheduler)
    columns_ = (TextColumn("[bold]campaign"), BarColumn(), MofNCompleteColumn(),
                TextColumn("failed [red]{task.fields[failed]}"), TextColumn("elapsed"), TimeElapsedColumn(),
                TextColumn("ETA"), TimeRemainingColumn())
    interrupted = False
    with Progress(*columns_, console=console, disable=args.no_progress) as progress:
        task = progress.add_task("runs", total=spec.settings.runs * len(spec.arms), failed=0)

        def started(skipped: int, total: int, workers: int) -> None:
            progress.update(task, completed=skipped)
            where = args.scheduler or f"a local cluster of {workers} worker process(es)"
            progress.console.print(f"{total - skipped} of {total} runs to fly on {where}")

        try:
            result = run_campaign(spec, out, options, resume=args.resume, on_start=started,
                                  on_warning=lambda text: progress.console.print(f"[yellow]warning:[/] {text}"),
                                  on_progress=lambda p: progress.update(task, completed=p.done,
                                                                        failed=p.failed))
        except CampaignError as exc:
            print(f"depthpilot-ground campaign: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            interrupted = True
    store = CampaignStore(out, spec)
    if interrupted:
        n = store.read_parts().num_rows
        print(f"depthpilot-ground campaign: interrupted; {n} runs are stored in {out} "
              f"(continue with --resume)", file=sys.stderr)
        return 130
    console.print(f"{result.flown} runs flown in {result.wall_s:.1f} s on {result.workers} worker(s), "
                  f"{result.batch} runs per task ({result.flown / max(result.wall_s, 1e-9):.1f} runs/s); "
                  f"{result.skipped} already stored")
    if not args.no_report:
        import pyarrow.parquet as pq

        from lab.campaign.store import RUNS

        report = write_report(spec, columns(pq.read_table(out / RUNS)), out, plots=not args.no_plots,
                              progress=lambda text: console.print(f"[dim]report:[/dim] {text}"))
        console.print(f"report: {report}")
    return 0


def _campaign_replay(args: argparse.Namespace, console: Any) -> int:
    from depthpilot.config import ConfigError
    from lab.campaign.replay import replay
    from lab.campaign.runner import METRICS

    if args.dir is None or args.run is None:
        raise ConfigError("usage: campaign replay DIR --run ARM/SAMPLE [--stack] [--tlog FILE]")
    result = replay(Path(args.dir), args.run, Path(args.tlog) if args.tlog else None, stack=args.stack)
    from rich.table import Table

    table = Table(title=f"run {args.run} re-flown {'through the stack' if args.stack else 'in process'}")
    for col in ("metric", "stored", "replayed"):
        table.add_column(col, justify="right")
    for m in METRICS:
        table.add_row(m, f"{result.stored[m]:.6g}", f"{result.replayed[m]:.6g}")
    type(console)().print(table)
    if args.stack:
        ok = result.agrees()
        same = ("agree with the stored run to float32 resolution" if ok else
                "DIFFER from the stored run beyond float32 resolution")
    else:
        ok = result.identical
        same = "are identical to the stored run" if ok else "DIFFER from the stored run"
    if not ok:
        print(f"depthpilot-ground campaign: the replay's metrics {same} (tlog: {result.tlog})", file=sys.stderr)
        return 1
    print(f"tlog: {result.tlog} (status stored: {result.stored['status']}; the metrics {same})")
    return 0


def register(sub: Any) -> None:
    """Add the lab's sub-commands to ``depthpilot-ground``'s sub-parsers."""
    controllers = kinds.controllers()
    p = sub.add_parser("paper", help="reproduce the paper's scenarios (metrics.csv + figures)")
    p.add_argument("--fast", action="store_true",
                   help="in process: plant and autopilot core wired directly (default: SITL, autopilot "
                        "and ground as processes in lockstep, each scenario logged to a tlog)")
    p.add_argument("--out", default="paper-out", help="output directory (default: paper-out)")
    p.add_argument("--preset", default="paper", choices=PRESETS, help=presets_help())
    p.add_argument("--only", nargs="+", metavar="SCENARIO", help="run only these scenario ids (fig1 ... fig10)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_paper)
    b = sub.add_parser("bench", help="benchmarks")
    b.add_argument("--fast", action="store_true",
                   help="core only (step cost, in-process speed); default: SITL + autopilot processes")
    b.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the lockstep run")
    b.add_argument("--realtime-s", type=float, default=10.0, help="seconds of the --speed 1 run")
    b.add_argument("--preset", default="paper", choices=PRESETS,
                   help=presets_help("settings of the flown stack (the paper's ASMC + Kalman filter "
                                     "by default). "))
    b.add_argument("--runs", type=int, default=3, help="lockstep flights per transport (median and each)")
    b.add_argument("--transport", nargs="+", choices=("unix", "udp"), default=["unix", "udp"],
                   help="simulator links to measure; the first is the headline (default: unix udp)")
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
    sm.add_argument("--preset", default="tuned", choices=PRESETS,
                    help=presets_help("vehicle and autopilot settings (default tuned). "))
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
    d.add_argument("--preset", default="tuned", choices=PRESETS, help=presets_help("default tuned. "))
    d.add_argument("--controller", default="asmc", choices=[k.name for k in controllers],
                   help="; ".join(f"{k.name}: {k.summary}" for k in controllers))
    d.add_argument("--mission", help="mission file (TOML or QGC WPL) instead of the demo mission")
    d.set_defaults(func=_demo)
    c = sub.add_parser(
        "campaign", help="Monte Carlo campaign over vehicles, sensors and seas, on Dask (docs/campaigns.md)",
        description="campaign SPEC.toml --out DIR [--workers N | --scheduler tcp://HOST:PORT] [--resume]; "
                    "campaign replay DIR --run ARM/SAMPLE [--stack]")
    c.add_argument("spec", metavar="SPEC.toml|replay", help="the campaign SPEC, or 'replay'")
    c.add_argument("dir", nargs="?", metavar="DIR", help="(replay) the campaign directory")
    c.add_argument("--out", metavar="DIR", help="results directory (runs.parquet, report.md, plots)")
    c.add_argument("--workers", type=int, help="local Dask worker processes (default: the number of cores)")
    c.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 (its workers fly the runs)")
    c.add_argument("--resume", action="store_true", help="fly only the runs DIR does not hold yet")
    c.add_argument("--no-report", action="store_true", help="store the runs only")
    c.add_argument("--no-plots", action="store_true", help="report without figures or re-flown worst runs")
    c.add_argument("--no-progress", action="store_true", help="no live progress bar")
    c.add_argument("--run", metavar="ARM/SAMPLE", help="(replay) the run to re-fly, e.g. tuned-asmc/17")
    c.add_argument("--stack", action="store_true",
                   help="(replay) through the SITL and autopilot processes in lockstep, logged over Zenoh")
    c.add_argument("--tlog", metavar="FILE", help="(replay) where to write the log")
    c.set_defaults(func=_campaign)
