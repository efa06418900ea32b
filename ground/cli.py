"""``depthpilot-ground``: the ground-station command line.

Library code raises; this module alone prints and chooses exit codes (0 ok, 1 failure, 2 usage).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from depthpilot.config import ConfigError


def _paper(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from ground.paper import METRICS_COLUMNS, SCENARIOS, load_preset, run_paper

    if not args.fast:
        print("depthpilot-ground paper: only --fast (in-process) is available in this version",
              file=sys.stderr)
        return 2
    preset = load_preset(args.preset)
    out = Path(args.out)
    console = Console(stderr=True)
    count = len(args.only) if args.only else len(SCENARIOS)
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task(f"paper scenarios ({args.preset})", total=count)
        rows = run_paper(preset, out, plot=not args.no_plots, only=args.only,
                         progress=lambda s: progress.advance(task))
    table = Table(title=f"paper scenarios, preset {args.preset} -> {out / 'metrics.csv'}")
    for col in METRICS_COLUMNS:
        table.add_column(col, justify="right")
    for row in rows:
        table.add_row(*(f"{row[c]:.4g}" if isinstance(row[c], float) else str(row[c])
                        for c in METRICS_COLUMNS))
    Console().print(table)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from ground.bench import run_core_bench, run_stack_bench

    result = run_core_bench(args.steps) if args.fast else run_stack_bench(args.duration, args.realtime_s)
    if args.soak_s > 0:
        from ground.bench import run_adaptation_soak

        result["adaptation_soak"] = run_adaptation_soak(args.soak_s)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="depthpilot-ground", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("paper", help="reproduce the paper's scenarios (metrics.csv + figures)")
    p.add_argument("--fast", action="store_true", help="in process: plant and autopilot core wired directly")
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
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--steps", type=int, default=20_000, help="steps per step-cost sample")
    b.add_argument("--soak-s", type=float, default=0.0,
                   help="also fly S seconds of noisy ASMC, paper vs robust adaptation (3600 = 1 h)")
    b.set_defaults(func=_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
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
