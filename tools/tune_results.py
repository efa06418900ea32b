"""Collect equal-budget tuning studies into the repository and print their summary table.

    python -m tools.tune_results --studies STUDIES_DIR --family tune-bluerov2 [--copy]

For each SPEC ``campaigns/FAMILY/NAME.toml`` with a study in ``STUDIES_DIR/NAME`` (what
``depthpilot-ground tune campaigns/FAMILY/NAME.toml --out STUDIES_DIR/NAME`` wrote): the budget,
the wall time, the throughput, the held-out objective of the start and of the winner with the
paired bootstrap interval, and the verdict, as one markdown row (docs/tuning.md quotes them).
``--copy`` also copies the winner's files (params.json, params.parm, report.md, its plots) into
``campaigns/FAMILY/results/NAME/``, where the ranking campaign (``ranking.toml``) reads them.
"""

from __future__ import annotations

import argparse
import logging
import re
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    import optuna
    import pyarrow.parquet as pq

    from tune.report import paired_statistic
    from tune.spec import load_tune_spec
    from tune.study import STUDY_NAME, best_trial, storage_url

    optuna.logging.set_verbosity(logging.WARNING)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--studies", type=Path, required=True)
    ap.add_argument("--family", required=True)
    ap.add_argument("--copy", action="store_true")
    ap.add_argument("--ranking", type=Path, help="also the table of a ranking campaign's output directory")
    args = ap.parse_args()
    family = ROOT / "campaigns" / args.family
    print("| study | trials x runs | wall (s) | runs/s per core | held-out objective: start -> tuned | "
          "tuned - start [95 % CI] | constraint: start -> tuned | value (with penalty) tuned - start [95 % CI] "
          "| failed start / tuned |")
    print("|---|---|---|---|---|---|---|---|---|")
    for spec_path in sorted(family.glob("*.toml")):
        name = spec_path.stem
        out = args.studies / name
        if not (out / "heldout" / "runs.parquet").is_file():
            continue  # no study, or not finished
        spec = load_tune_spec(spec_path)
        study = optuna.load_study(study_name=STUDY_NAME, storage=storage_url(out))
        done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
        wall = sum(float(t.user_attrs.get("wall_s", 0.0)) for t in done)
        runs = sum(int(t.user_attrs.get("runs", 0)) for t in done)
        best = best_trial(study)
        rows = pq.read_table(out / "heldout" / "runs.parquet").to_pylist()
        a = sorted((r for r in rows if r["arm"] == f"{spec.name}-start"), key=lambda r: r["sample"])
        b = sorted((r for r in rows if r["arm"] == spec.name), key=lambda r: r["sample"])
        ps = paired_statistic(spec, a, b)
        workers = 2
        report = (out / "report.md").read_text() if (out / "report.md").is_file() else ""
        m = re.search(r"on (\d+) worker", report)
        if m:
            workers = int(m.group(1))
        trial = best.number if best else "-"
        print(f"| {name} (trial {trial}) | {len(done)} x {spec.campaign.settings.runs} | {wall:.0f} | "
              f"{runs / wall / workers:.2f} | {100 * ps['start']:.2f} -> {100 * ps['tuned']:.2f} cm | "
              f"{100 * ps['diff']:.2f} [{100 * ps['ci_lo']:.2f}, {100 * ps['ci_hi']:.2f}] cm | "
              + ", ".join(f"{x:.3g} -> {y:.3g}"
                          for x, y in zip(ps["constraints_start"], ps["constraints_tuned"], strict=True))
              + f" | {ps['value_diff']:.3g} [{ps['value_ci_lo']:.3g}, {ps['value_ci_hi']:.3g}] | "
              f"{ps['start_failed']} / {ps['tuned_failed']} |")
        if args.copy:
            dest = family / "results" / name
            dest.mkdir(parents=True, exist_ok=True)
            files = ("params.json", "params.parm", "report.md", "history.png", "slices.png", "importances.png")
            for f in files:
                if (out / f).is_file():
                    shutil.copy2(out / f, dest / f)
    if args.ranking is not None:
        ranking(args.ranking)
    return 0


def ranking(out: Path) -> None:
    """Per arm of a ranking campaign: CVaR90 of the RMSE (failed runs at 5 m) with a 95 % bootstrap
    interval, median RMSE, failures, p90 chattering, what it flies; then each start (arms 0, 2, 4...
    of the SPEC) against its winner (the arm after it)."""
    import csv
    import json
    import math

    import numpy as np
    import pyarrow.parquet as pq

    from campaign.report import arm_tables, in_operation
    from campaign.runner import make_plan
    from campaign.spec import spec_from_toml
    from campaign.store import columns
    from tune.spec import Statistic, StatisticKind

    meta = json.loads((out / "meta.json").read_text())  # relative files resolve where the SPEC was
    spec = spec_from_toml((out / "spec.toml").read_text(), Path(meta["spec_dir"]), str(out / "spec.toml"))
    plan = make_plan(spec)
    arms = arm_tables(columns(pq.read_table(out / "runs.parquet")), spec)
    cvar = Statistic(StatisticKind.CVAR, 0.9).of
    rng = np.random.default_rng(0)
    print("\n| arm | in operation | CVaR90 RMSE (cm) [95 % CI] | RMSE p50 (cm) | failed (diverged, failsafe) | "
          "chattering p90 (N/s) |")
    print("|---|---|---|---|---|---|")
    for a, ap in zip(arms, plan.arms, strict=True):
        hard = np.isin(a.status, ["error", "nan", "failsafe", "diverged"])
        loss = np.where(hard | ~np.isfinite(a.values["rmse_m"]), 5.0, a.values["rmse_m"])
        idx = rng.integers(0, loss.size, (2000, loss.size))
        lo, hi = np.quantile([cvar(loss[i]) for i in idx], [0.025, 0.975])
        chat = a.values["chattering_n_s"][a.flew]
        op = in_operation(ap.autopilot, a.values["switching_share"], a.values["adaptive_range"])
        print(f"| {a.name} | {op} | {100 * cvar(loss):.2f} [{100 * lo:.2f}, {100 * hi:.2f}] | "
              f"{100 * float(np.nanmedian(a.values['rmse_m'][a.flew])):.2f} | {int(hard.sum())} | "
              f"{float(np.nanquantile(chat, 0.9)) if chat.size else math.nan:.2f} |")
    with (out / "pairs.csv").open() as fh:
        pairs = [r for r in csv.DictReader(fh) if r["metric"] == "rmse_m"]
    print("\n| A | B | median RMSE B - A (cm) [95 % CI] | p (Holm, all the report's tests) |")
    print("|---|---|---|---|")
    order = [a.name for a in spec.arms]
    for r in pairs:  # each study's start (an even position in the SPEC) against its winner (the next arm)
        i = order.index(r["a"])
        if i % 2 == 0 and i + 1 < len(order) and order[i + 1] == r["b"]:
            med, lo, hi = (100 * float(r[k]) for k in ("median_b_minus_a", "ci95_lo", "ci95_hi"))
            print(f"| {r['a']} | {r['b']} | {med:.2f} [{lo:.2f}, {hi:.2f}] | {float(r['p_holm']):.2g} |")
    print("\nThe tuned arms against each other (the same test, the same Holm correction):\n")
    print("| A | B | median RMSE B - A (cm) [95 % CI] | p (Holm) |")
    print("|---|---|---|---|")
    tuned = {n for i, n in enumerate(order) if i % 2 == 1}
    for r in pairs:
        if r["a"] in tuned and r["b"] in tuned:
            med, lo, hi = (100 * float(r[k]) for k in ("median_b_minus_a", "ci95_lo", "ci95_hi"))
            print(f"| {r['a']} | {r['b']} | {med:.2f} [{lo:.2f}, {hi:.2f}] | {float(r['p_holm']):.2g} |")


if __name__ == "__main__":
    raise SystemExit(main())
