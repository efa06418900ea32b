"""``depthpilot-ground tune``: tune a controller's MAVLink parameters against a campaign distribution.

Building the parser imports nothing heavy; Optuna, Dask and pyarrow are imported when it runs.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from depthpilot.extras import require


def _tune(args: argparse.Namespace) -> int:
    require("optuna", "cmaes", "dask", "distributed", "pyarrow", "scipy", "statsmodels", "SALib")
    if not args.no_plots:
        require("matplotlib")
    from rich.console import Console

    from depthpilot.config import ConfigError

    console = Console(stderr=True)
    try:
        return _run(args, console)
    except ConfigError as exc:
        print(f"depthpilot-ground tune: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace, console: Any) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from campaign.engine import CampaignError, EngineOptions
    from depthpilot.config import ConfigError
    from tune.report import write_report
    from tune.spec import load_tune_spec
    from tune.study import TrialDone, check_dir, run_tune

    if args.workers is not None and args.workers < 1 and not args.scheduler:
        raise ConfigError("--workers must be >= 1")
    spec = load_tune_spec(Path(args.spec))
    out = Path(args.out)
    options = EngineOptions(workers=args.workers, scheduler=args.scheduler)
    budget = args.trials if args.trials is not None else spec.settings.trials
    check_dir(out, spec, resume=args.resume)  # refused in one line, before the progress bar
    columns = (TextColumn("[bold]tune"), BarColumn(), MofNCompleteColumn(),
               TextColumn("best [green]{task.fields[best]}"), TextColumn("elapsed"), TimeElapsedColumn())
    workers = 1
    with Progress(*columns, console=console, disable=args.no_progress) as progress:
        task = progress.add_task("trials", total=budget, best="–")

        def started(done: int, total: int, n: int) -> None:
            nonlocal workers
            workers = n
            progress.update(task, completed=done)
            where = args.scheduler or f"a local cluster of {n} worker process(es)"
            progress.console.print(f"{total - done} of {total} trials ({spec.campaign.settings.runs} runs "
                                   f"each) to fly on {where}")

        def trial(t: TrialDone) -> None:
            best = f"{t.best_value:.4g}" if math.isfinite(t.best_value) else "–"
            progress.update(task, completed=t.complete, best=best)
            if t.refused:
                progress.console.print(f"[yellow]trial {t.number} refused:[/] {t.refused[:160]}")

        try:
            result = run_tune(spec, out, options, trials=args.trials, resume=args.resume, on_trial=trial,
                              on_start=started, on_heldout=lambda text: progress.console.print(text))
        except CampaignError as exc:
            print(f"depthpilot-ground tune: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print(f"depthpilot-ground tune: interrupted; the finished trials are stored in {out}/study.db "
                  "(continue with --resume)", file=sys.stderr)
            return 130
    per_core = result.runs_flown / max(result.wall_s, 1e-9) / result.workers
    console.print(f"{result.trials_flown} trials ({result.runs_flown} runs) flown in {result.wall_s:.1f} s on "
                  f"{result.workers} worker(s): {per_core:.2f} runs/s per core")
    report = write_report(spec, out, workers=result.workers, plots=not args.no_plots,
                          progress=lambda text: console.print(f"[dim]report:[/dim] {text}"))
    console.print(f"report: {report}")
    if result.best_number is None:
        print("depthpilot-ground tune: no trial flew a feasible configuration (every run failed, refused, or a "
              "constraint broken): nothing recommended", file=sys.stderr)
        return 1
    print(f"params: {out / 'params.json'} (trial {result.best_number})")
    return 0


def register(sub: Any) -> None:
    """Add ``tune`` to ``depthpilot-ground``'s sub-parsers (entry point ``depthpilot.ground_commands``)."""
    t = sub.add_parser(
        "tune", help="tune a controller's parameters for a vehicle over a campaign distribution "
                     "(docs/tuning.md)",
        description="tune SPEC.toml --out DIR [--trials N] [--workers N | --scheduler tcp://HOST:PORT] "
                    "[--resume]")
    t.add_argument("spec", metavar="SPEC.toml", help="a campaign SPEC with a [tune] table")
    t.add_argument("--out", required=True, metavar="DIR",
                   help="study directory (study.db, trials/, heldout/, params.json, report.md)")
    t.add_argument("--trials", type=int, help="complete trials in all (default: the SPEC's [tune] trials)")
    t.add_argument("--workers", type=int, help="local Dask worker processes (default: the number of cores)")
    t.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786")
    t.add_argument("--resume", action="store_true", help="continue the study in DIR (the same SPEC)")
    t.add_argument("--no-plots", action="store_true", help="report without figures")
    t.add_argument("--no-progress", action="store_true", help="no live progress bar")
    t.set_defaults(func=_tune)
