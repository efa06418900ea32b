"""``depthpilot-ground campaign``: Monte Carlo campaigns on Dask, and the replay of one run.

Building the parser imports nothing of the vehicle, Dask or pyarrow; the command imports them when it runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from depthpilot.extras import require


def _campaign(args: argparse.Namespace) -> int:
    require("dask", "distributed", "pyarrow", "scipy", "statsmodels", "SALib")
    if args.spec != "replay" and not (args.no_report or args.no_plots):
        require("matplotlib")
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

    from campaign.engine import CampaignError, EngineOptions, run_campaign
    from campaign.report import write_report
    from campaign.spec import load_spec
    from campaign.store import CampaignStore, columns
    from depthpilot.config import ConfigError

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

        from campaign.store import RUNS

        report = write_report(spec, columns(pq.read_table(out / RUNS)), out, plots=not args.no_plots,
                              progress=lambda text: console.print(f"[dim]report:[/dim] {text}"))
        console.print(f"report: {report}")
    return 0


def _campaign_replay(args: argparse.Namespace, console: Any) -> int:
    from campaign.replay import replay
    from campaign.runner import METRICS
    from depthpilot.config import ConfigError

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
    """Add ``campaign`` to ``depthpilot-ground``'s sub-parsers (entry point ``depthpilot.ground_commands``)."""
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
