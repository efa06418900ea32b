"""What a study leaves: the winner as parameter files, and report.md with its plots."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.param_store import PARAM_FILE_VERSION, ParamStore
from autopilot.param_table import ParamKind
from autopilot.telemetry import TelemetryRates
from campaign.runner import _arm_plan
from depthpilot.files import write_json_atomic
from harness.presets import load_preset
from tune.objective import score_rows
from tune.spec import SPECS, TuneSpec
from tune.study import HELDOUT, TRIALS, _quiet_optuna, best_trial, heldout_campaign, storage_url

BOOTSTRAP = 2000


def winner_overrides(spec: TuneSpec, values: Mapping[str, float]) -> dict[str, float]:
    """Every parameter whose value differs from the preset's, for the arm flown at ``values``: what
    an autopilot started with the arm's preset and vehicle needs to fly it (the tuned parameters, the
    arm's fixed ones, its controller and estimator), at the values flown (float32)."""
    arm = spec.arm
    flown = ParamStore(_arm_plan(spec.trial_spec(values), 0).autopilot, TelemetryRates())
    base = ParamStore(load_preset(arm.preset, arm.vehicle, arm.model_vehicle).autopilot, TelemetryRates())
    return {n: flown.get(n) for n in flown.names() if flown.get(n) != base.get(n)}


def _parm_value(name: str, value: float) -> str:
    spec = SPECS[name]
    if spec.kind is not ParamKind.FLOAT:
        return str(int(value))
    return str(np.float32(value))


def write_params(spec: TuneSpec, values: Mapping[str, float], out_dir: Path) -> dict[str, float]:
    """``params.json`` (``--params-file``) and ``params.parm`` (NAME VALUE per line: MAVProxy's
    ``param load``, ``depthpilot-ground param load``); return the overrides written."""
    over = winner_overrides(spec, values)
    write_json_atomic(out_dir / "params.json", {"version": PARAM_FILE_VERSION, "params": over})
    lines = [f"# {spec.name}: tuned by depthpilot-ground tune; fly on an autopilot started with --preset "
             f"{spec.arm.preset}" + (f" --vehicle {Path(spec.arm.vehicle).name}" if spec.arm.vehicle else "")]
    lines += [f"{n} {_parm_value(n, v)}" for n, v in over.items()]
    (out_dir / "params.parm").write_text("\n".join(lines) + "\n")
    return over


def _fmt(x: float, digits: int = 4) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def paired_statistic(spec: TuneSpec, start_rows: Sequence[Mapping[str, Any]],
                     tuned_rows: Sequence[Mapping[str, Any]], seed: int = 0) -> dict[str, Any]:
    """Start and winner on the held-out samples, paired by sample: the objective's statistic
    (``start``, ``tuned``, ``diff``, ``ci_lo``, ``ci_hi``), the value the study minimized, i.e. with
    the constraints' penalty (``value_*``), each constraint's statistic (``constraints_*``), with 95 %
    paired percentile-bootstrap intervals of the differences (samples resampled together,
    :data:`BOOTSTRAP` times)."""
    by_a = {r["sample"]: r for r in start_rows}
    by_b = {r["sample"]: r for r in tuned_rows}
    both = sorted(set(by_a) & set(by_b))  # pairs only (a held-out campaign cut short has fewer)
    ra, rb = [by_a[i] for i in both], [by_b[i] for i in both]
    keys = ("start", "tuned", "diff", "ci_lo", "ci_hi", "value_start", "value_tuned", "value_diff",
            "value_ci_lo", "value_ci_hi")
    if not both:
        return dict.fromkeys(keys, math.nan) | {"start_failed": 0, "tuned_failed": 0, "n": 0,
                                                 "constraints_start": (), "constraints_tuned": ()}
    obj, cons = spec.objective, spec.constraints
    sa, sb = score_rows(ra, obj, cons), score_rows(rb, obj, cons)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(both), size=(BOOTSTRAP, len(both)))
    d_score, d_value = np.empty(BOOTSTRAP), np.empty(BOOTSTRAP)
    for k, i in enumerate(idx):
        xa, xb = score_rows([ra[j] for j in i], obj, cons), score_rows([rb[j] for j in i], obj, cons)
        d_score[k], d_value[k] = xb.score - xa.score, xb.value - xa.value
    lo, hi = np.quantile(d_score, [0.025, 0.975])
    vlo, vhi = np.quantile(d_value, [0.025, 0.975])
    def stats(s: Any) -> tuple[float, ...]:
        return tuple(c.max_value + v for c, v in zip(cons, s.constraint_values, strict=True))

    return {"start": sa.score, "tuned": sb.score, "diff": sb.score - sa.score, "ci_lo": float(lo),
            "ci_hi": float(hi), "value_start": sa.value, "value_tuned": sb.value,
            "value_diff": sb.value - sa.value, "value_ci_lo": float(vlo), "value_ci_hi": float(vhi),
            "constraints_start": stats(sa), "constraints_tuned": stats(sb), "start_failed": sa.failed,
            "tuned_failed": sb.failed, "n": len(both)}


def _rows(path: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    return list(pq.read_table(path).to_pylist())


def write_report(spec: TuneSpec, out_dir: Path, *, workers: int, plots: bool = True,
                 progress: Callable[[str], None] | None = None) -> Path:
    """``report.md`` (and plots, parameter files) of the study in ``out_dir``."""
    say = progress or (lambda text: None)
    optuna = _quiet_optuna()
    study = optuna.load_study(study_name="depthpilot-tune", storage=storage_url(out_dir))
    trials = [t for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))]
    best = best_trial(study)
    c = spec.campaign.settings
    o = spec.objective
    md = [f"# Tuning report: {spec.name}", "",
          f"Arm: preset `{spec.arm.preset}`, controller `{spec.arm.controller}`"
          + (f", estimator `{spec.arm.estimator}`" if spec.arm.estimator else "")
          + (f", vehicle `{Path(spec.arm.vehicle).name}`" if spec.arm.vehicle else "")
          + (f", model `{Path(spec.arm.model_vehicle).name}`" if spec.arm.model_vehicle else "")
          + ("; fixed: " + ", ".join(f"{k} = {v:g}" for k, v in spec.arm.params) if spec.arm.params else "")
          + ".", "",
          f"Objective (minimized): {o.statistic.label()} of `{o.metric}` over each trial's {c.runs} runs, a "
          f"failed run ({', '.join(o.failed_statuses)}) counting {o.failure_penalty:g}"
          + ("; constraints: " + "; ".join(
              f"{x.label()} (over the runs that flew; each unit of relative violation adds "
              f"{o.constraint_penalty:g})" for x in spec.constraints) if spec.constraints else "") + ".", "",
          f"Search: Optuna {spec.settings.sampler.value.upper()}, seed {spec.settings.seed}, {len(trials)} "
          f"trials (trial 0: the start). Training samples: campaign seed {c.seed}, {c.sampler.value}, "
          f"{c.duration_s:g} s per run, mission `{c.mission}`; factors: "
          + (", ".join(f"`{f.name}` = [{f.lo:g}, {f.hi:g}]" if f.sampled else f"`{f.name}` = {f.lo:g}"
                       for f in spec.campaign.factors) or "none") + ".", ""]
    runs_flown = sum(int(t.user_attrs.get("runs", 0)) for t in trials if not t.user_attrs.get("refused"))
    wall = sum(float(t.user_attrs.get("wall_s", 0.0)) for t in trials)
    if wall > 0:
        rate = runs_flown / wall
        cal = [v for k, v in study.user_attrs.items() if k.startswith("calibration_")]
        cal_rate = float(np.median([c["runs_per_s"] for c in cal])) if cal else math.nan
        md += ["## Throughput", "",
               f"{runs_flown} runs of {c.duration_s:g} s in {wall:.1f} s of trials on {workers} worker(s): "
               f"{rate:.2f} runs/s, **{rate / workers:.2f} runs/s per core**, "
               f"{rate * c.duration_s / workers:.0f}x real time per core (this machine, this study; wall time "
               "summed over the trials as each invocation measured it)."
               + (" Calibration in the same invocation(s): the start's runs flown one at a time in the driver, "
                  f"{cal_rate:.2f} runs/s ({cal_rate * c.duration_s:.0f}x real time) on one core: a parallel "
                  f"efficiency of {100 * rate / workers / cal_rate:.0f} % (the ratio carries across hosts; the "
                  "absolute rates differ 2-3x between hosts of the same kind)." if cal else ""), ""]
    refused = [t for t in trials if t.user_attrs.get("refused")]
    if refused:
        md += [f"{len(refused)} trial(s) refused before flying (their configuration is invalid; scored as if "
               f"every run failed), e.g. trial {refused[0].number}: {refused[0].user_attrs['refused'][:200]}",
               ""]
    if best is None:
        md += ["## No winner", "", "No trial flew a feasible configuration: every trial failed every run, was "
               "refused, or broke a constraint. Nothing is recommended (no params.json).", ""]
        path = out_dir / "report.md"
        path.write_text("\n".join(md) + "\n")
        return path
    start = trials[0]
    over = write_params(spec, best.params, out_dir)
    md += ["## Winner", "",
           f"Trial {best.number}: value {_fmt(best.value)} (score {_fmt(best.user_attrs['score'])}, "
           f"{best.user_attrs['failed']} of {best.user_attrs['runs']} runs failed); the start (trial 0): value "
           f"{_fmt(start.value)} (score {_fmt(start.user_attrs['score'])}, {start.user_attrs['failed']} "
           "failed).", "",
           "| parameter | range | scale | start | tuned |", "|---|---|---|---|---|"]
    for p in spec.params:
        md.append(f"| `{p.name}` | [{p.lo:g}, {p.hi:g}] | {'log' if p.log else 'linear'} | {p.start:.5g} | "
                  f"{best.params[p.name]:.5g} |")
    vehicle = f" --vehicle {spec.arm.vehicle}" if spec.arm.vehicle else ""
    md += ["", f"`params.json` holds every parameter that differs from the `{spec.arm.preset}` preset "
           f"({len(over)}: the tuned ones, the arm's fixed ones, its controller and estimator): "
           f"`depthpilot-autopilot --preset {spec.arm.preset}{vehicle} --params-file params.json` flies it; "
           "`params.parm` is the same as NAME VALUE lines for a running vehicle: `depthpilot-ground param load "
           "params.parm` (or MAVProxy's `param load`).", ""]
    held_dir = out_dir / HELDOUT
    if (held_dir / "runs.parquet").is_file():
        import pyarrow.parquet as pq

        from campaign.report import write_report as write_campaign_report
        from campaign.store import columns

        say("held-out campaign report")
        write_campaign_report(heldout_campaign_from_dir(spec, held_dir),
                              columns(pq.read_table(held_dir / "runs.parquet")), held_dir, plots=plots)
        md += _heldout(spec, held_dir)
    say("importances")
    imp = _importances(study)
    if imp:
        md += ["## Parameter importances", "",
               "PED-ANOVA (Optuna's `PedAnovaImportanceEvaluator`, its default; deterministic): how much each "
               "parameter's distribution in the best 10 % of the trials differs from its distribution over "
               "all trials, i.e. how much it matters for reaching the top; normalized to sum to 1.", "",
               "| parameter | importance |", "|---|---|"]
        md += [f"| `{k}` | {v:.3f} |" for k, v in imp.items()] + [""]
    md += ["## Best trials", "",
           "| trial | value | score | failed | " + " | ".join(p.name for p in spec.params) + " |",
           "|---|---|---|---|" + "---|" * len(spec.params)]
    for t in sorted(trials, key=lambda t: (t.value, t.number))[:10]:
        md.append(f"| {t.number} | {_fmt(t.value)} | {_fmt(t.user_attrs['score'])} | "
                  f"{t.user_attrs['failed']} | "
                  + " | ".join(f"{t.params[p.name]:.4g}" for p in spec.params) + " |")
    md.append("")
    if plots:
        say("plots")
        _plot_history(trials, best.number, out_dir / "history.png", spec)
        _plot_slices(trials, spec, out_dir / "slices.png")
        md += ["## Plots", "", "![optimization history](history.png)", "",
               "![value against each parameter](slices.png)", ""]
        if imp:
            _plot_importances(imp, out_dir / "importances.png")
            md += ["![importances](importances.png)", ""]
    md += [f"Every trial's runs: `{TRIALS}/trial-N.parquet`; the study: `study.db` "
           f"(`optuna-dashboard {storage_url(out_dir)}`).", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(md) + "\n")
    return path


def _heldout(spec: TuneSpec, held_dir: Path) -> list[str]:
    import pyarrow.parquet as pq

    from campaign.report import arm_tables, censor_time_s, pair_rows
    from campaign.store import columns

    rows = _rows(held_dir / "runs.parquet")
    start_name, tuned_name = f"{spec.name}-start", spec.name
    a = sorted((r for r in rows if r["arm"] == start_name), key=lambda r: r["sample"])
    b = sorted((r for r in rows if r["arm"] == tuned_name), key=lambda r: r["sample"])
    ps = paired_statistic(spec, a, b)
    held = heldout_campaign_from_dir(spec, held_dir)
    arms = arm_tables(columns(pq.read_table(held_dir / "runs.parquet")), held)
    pairs = pair_rows(arms, held.settings.seed, censor_time_s(held.settings))
    o = spec.objective
    md = ["## Held out", "",
          f"Start and winner flown on {ps['n']} paired samples of the same distribution with other seeds "
          f"(design and run seed {held.settings.seed}; no seed of the training samples; `{HELDOUT}/report.md` "
          "has the whole campaign report).", "",
          "| | start | tuned | tuned - start (95 % paired bootstrap CI) |", "|---|---|---|---|",
          f"| {o.statistic.label()} `{o.metric}` (objective) | {_fmt(ps['start'])} | {_fmt(ps['tuned'])} | "
          f"{_fmt(ps['diff'])} [{_fmt(ps['ci_lo'])}, {_fmt(ps['ci_hi'])}] |",
          *(f"| {c.statistic.label()} `{c.metric}` (constraint: <= {c.max_value:g}) | {_fmt(x)} | {_fmt(y)} | |"
            for c, x, y in zip(spec.constraints, ps["constraints_start"], ps["constraints_tuned"],
                               strict=True)),
          *([f"| value minimized (objective + constraint penalty) | {_fmt(ps['value_start'])} | "
             f"{_fmt(ps['value_tuned'])} | {_fmt(ps['value_diff'])} [{_fmt(ps['value_ci_lo'])}, "
             f"{_fmt(ps['value_ci_hi'])}] |"] if spec.constraints else []),
          f"| failed runs ({', '.join(o.failed_statuses)}) | {ps['start_failed']} | {ps['tuned_failed']} | |",
          "",
          "Per-run paired differences (median of tuned - start with a 95 % bootstrap CI, Wilcoxon signed-rank "
          "p; convergence time: the Kaplan-Meier medians' difference and the log-rank p (unpaired), "
          "never-converged runs censored; failures (any campaign status but ok): exact McNemar; p "
          "Holm-adjusted over this table's tests via statsmodels):", "",
          "| metric | n | median tuned - start | 95 % CI | p | p (Holm) |", "|---|---|---|---|---|---|"]
    for r in pairs:
        if r["metric"] == "failed":
            md.append(f"| not ok | {r['n']} | only start {r['only_a_failed']}, only tuned "
                      f"{r['only_b_failed']} | | "
                      f"{_fmt(r['wilcoxon_p'], 3)} | {_fmt(r['p_holm'], 3)} |")
        elif r["n"]:
            md.append(f"| {r['metric']} | {r['n']} | {_fmt(r['median_b_minus_a'])} | [{_fmt(r['ci95_lo'])}, "
                      f"{_fmt(r['ci95_hi'])}] | {_fmt(r['wilcoxon_p'], 3)} | {_fmt(r['p_holm'], 3)} |")
    from campaign.report import in_operation

    flies = []
    for label, arm_name, values in (("start", start_name, spec.start()), ("tuned", tuned_name, None)):
        table = next(t for t in arms if t.name == arm_name)
        if values is None:
            values = dict(next(iter(a.params for a in held.arms if a.name == tuned_name)))
            values = {p.name: values[p.name] for p in spec.params}
        ap = _arm_plan(spec.trial_spec(values), 0).autopilot
        op = in_operation(ap, table.values["switching_share"], table.values["adaptive_range"])
        flies.append(f"{label}: {op}")
    md += ["", "In operation (held-out medians): " + "; ".join(flies) + "."]
    what = "value's (objective + constraint penalty)" if spec.constraints else "objective's"
    better = ps["value_ci_hi"] < 0
    md += ["", "**Verdict**: " + (f"the winner beats the start on held-out samples (the {what} difference "
                                  "interval lies below 0)." if better else
                                  f"not shown better than the start on held-out samples (the {what} "
                                  "difference interval reaches 0 or above).")
           + (" On the objective alone: " + ("better" if ps["ci_hi"] < 0 else "worse" if ps["ci_lo"] > 0 else
                                               "not distinguished") + "." if spec.constraints else ""), ""]
    return md


def heldout_campaign_from_dir(spec: TuneSpec, held_dir: Path) -> Any:
    from campaign.spec import load_spec

    return load_spec(held_dir / "spec.toml") if (held_dir / "spec.toml").is_file() else heldout_campaign(
        spec, spec.start())


def _importances(study: Any) -> dict[str, float]:
    optuna = _quiet_optuna()
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if len(done) < 4 or len(done[0].params) < 1:
        return {}
    try:
        return dict(optuna.importance.get_param_importances(
            study, evaluator=optuna.importance.PedAnovaImportanceEvaluator()))
    except (RuntimeError, ValueError):  # e.g. every value equal
        return {}


def _plot_history(trials: Sequence[Any], best_number: int, path: Path, spec: TuneSpec) -> None:
    from ground.plots import plt

    n = np.array([t.number for t in trials])
    v = np.array([t.value for t in trials])
    feas = np.array([bool(t.user_attrs.get("feasible")) for t in trials])
    fig, ax = plt.subplots(figsize=(7.5, 4))
    ax.scatter(n[feas], v[feas], s=12, color="tab:blue", label="trial (feasible)")
    if (~feas).any():
        ax.scatter(n[~feas], v[~feas], s=14, marker="x", color="tab:red", label="trial (infeasible or refused)")
    best = np.minimum.accumulate(np.where(feas, v, np.inf))
    ax.step(n, np.where(np.isfinite(best), best, np.nan), where="post", color="black", label="best so far")
    ax.scatter([0], [trials[0].value], s=60, facecolors="none", edgecolors="tab:green", label="start")
    ax.set_xlabel("trial")
    ax.set_ylabel(f"value ({spec.objective.statistic.label()} {spec.objective.metric})")
    if np.all(v > 0) and v.max() / max(v.min(), 1e-12) > 20:
        ax.set_yscale("log")
    ax.ticklabel_format(axis="x", useOffset=False)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{spec.name}: optimization history (best: trial {best_number})")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_slices(trials: Sequence[Any], spec: TuneSpec, path: Path) -> None:
    from ground.plots import plt

    k = len(spec.params)
    cols = min(4, k)
    rows = math.ceil(k / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.0 * rows), squeeze=False)
    v = np.array([t.value for t in trials])
    num = np.array([t.number for t in trials])
    for ax, p in zip(axes.ravel(), spec.params, strict=False):
        x = np.array([t.params[p.name] for t in trials])
        sc = ax.scatter(x, v, c=num, s=10, cmap="viridis")
        ax.set_xlabel(p.name, fontsize=8)
        if p.log:
            ax.set_xscale("log")
        if np.all(v > 0) and v.max() / max(v.min(), 1e-12) > 20:
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[k:]:
        ax.axis("off")
    fig.colorbar(sc, ax=axes.ravel().tolist(), label="trial")
    fig.suptitle(f"{spec.name}: value against each parameter")
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _plot_importances(imp: Mapping[str, float], path: Path) -> None:
    from ground.plots import plt

    fig, ax = plt.subplots(figsize=(6, 0.5 + 0.35 * len(imp)))
    names = list(imp)[::-1]
    ax.barh(names, [imp[n] for n in names], color="tab:blue")
    ax.set_xlabel("PED-ANOVA importance")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
