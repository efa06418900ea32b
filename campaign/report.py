"""The campaign report in DIR: ``summary.csv``, ``pairs.csv``, ``drivers.csv``, ``report.md``,
plots, and the worst runs of each arm re-flown in process and plotted.

Percentiles are over the runs that flew to the end (status other than ``error`` / ``nan``) and
have a finite value (a run that never converged has no convergence time: it is counted in the
failure rates instead). Pairwise comparisons use the paired samples (same index, same seeds).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from campaign.runner import METRICS, OPERATION, CampaignPlan, RunTask, Status, fly, make_plan
from campaign.spec import FACTORS, CampaignSpec
from campaign.stats import (
    QUANTILES,
    logrank_p,
    mcnemar_p,
    paired,
    percentiles,
    rank_sensitivity,
    spearman,
    survival,
)
from depthpilot.config import ConfigError

FAILURES = tuple(s.value for s in Status if s is not Status.OK)
_FLEW = np.array([Status.ERROR.value, Status.NAN.value], dtype=object)
_WORST_ORDER = {Status.ERROR.value: 0, Status.NAN.value: 1, Status.FAILSAFE.value: 2, Status.DIVERGED.value: 3,
                Status.NOT_CONVERGED.value: 4, Status.OK.value: 5}


@dataclass(frozen=True, slots=True)
class ArmTable:
    """One arm's rows, indexed by sample (NaN / '' where a sample is missing)."""

    name: str
    status: np.ndarray
    values: dict[str, np.ndarray]
    """Metric and factor columns."""

    @property
    def failed(self) -> np.ndarray:
        return (self.status != Status.OK.value) & (self.status != "")

    @property
    def flew(self) -> np.ndarray:
        """Runs that reached the end of the simulation."""
        return (self.status != "") & ~np.isin(self.status, _FLEW)


def arm_tables(cols: Mapping[str, np.ndarray], spec: CampaignSpec) -> list[ArmTable]:
    """Split the result columns by arm, aligned on the sample index."""
    n = spec.settings.runs
    names = [f.name for f in spec.factors] + list(METRICS) + list(OPERATION) + ["wall_s"]
    out = []
    for arm in spec.arms:
        sel = cols["arm"] == arm.name
        idx = cols["sample"][sel].astype(np.int64)
        status = np.full(n, "", dtype=object)
        status[idx] = cols["status"][sel]
        values = {}
        for c in names:
            v = np.full(n, math.nan)
            if c in cols:  # (operation columns: absent from a table written before they existed)
                v[idx] = cols[c][sel].astype(float)
            values[c] = v
        out.append(ArmTable(arm.name, status, values))
    return out


def _fmt(x: float, digits: int = 4) -> str:
    if isinstance(x, float) and not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}"


def censor_time_s(settings: Any) -> float:
    """The latest convergence time a run can have (it must then hold for convergence_hold_s): runs
    that never converged are censored there."""
    return float(settings.duration_s - settings.convergence_hold_s)


def summary_rows(arms: Sequence[ArmTable], censor_s: float | None = None) -> list[dict[str, Any]]:
    """One row per arm: runs, failure rate and counts by reason, percentiles of every metric; with
    ``censor_s``, the Kaplan-Meier median convergence time and its 95 % interval over every run that
    flew (never converged: censored)."""
    rows = []
    for a in arms:
        present = a.status != ""
        runs = int(present.sum())
        row: dict[str, Any] = {"arm": a.name, "runs": runs, "failed": int(a.failed.sum()),
                               "failure_rate": float(a.failed.sum() / runs) if runs else math.nan}
        for reason in FAILURES:
            row[f"n_{reason}"] = int(np.sum(a.status == reason))
        for m in METRICS:
            p = percentiles(a.values[m][a.flew])
            for key in ("n", *(q for q, _ in QUANTILES), "max"):
                row[f"{m}_{key}"] = p[key]
        if censor_s is not None:
            km = survival(a.values["t_converge_s"][a.flew], censor_s)
            row.update({"km_converged": km.converged, "km_censored": km.censored, "km_median_s": km.median_s,
                        "km_median_lo_s": km.median_ci_s[0], "km_median_hi_s": km.median_ci_s[1]})
        rows.append(row)
    return rows


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (statsmodels' ``multipletests``) of the finite ones; NaN stays NaN."""
    from statsmodels.stats.multitest import multipletests

    finite = [i for i, p in enumerate(p_values) if math.isfinite(p)]
    out = [math.nan] * len(p_values)
    if finite:
        adjusted = multipletests([p_values[i] for i in finite], method="holm")[1]
        for i, q in zip(finite, adjusted, strict=True):
            out[i] = float(q)
    return out


def pair_rows(arms: Sequence[ArmTable], seed: int, censor_s: float | None = None) -> list[dict[str, Any]]:
    """Every pair of arms (B vs A, A listed first in the SPEC), every metric and the failures. With
    ``censor_s``, convergence times are compared as survival curves over every sample both flew
    (never converged: censored; Kaplan-Meier medians, log-rank p), not on the samples both converged."""
    rows: list[dict[str, Any]] = []
    for a, b in combinations(arms, 2):
        both = a.flew & b.flew
        for m in METRICS:
            if m == "t_converge_s" and censor_s is not None:
                ta, tb = a.values[m][both], b.values[m][both]
                ka, kb = survival(ta, censor_s), survival(tb, censor_s)
                rows.append({"a": a.name, "b": b.name, "metric": m, "n": int(both.sum()),
                             "median_b_minus_a": kb.median_s - ka.median_s if math.isfinite(ka.median_s)
                             and math.isfinite(kb.median_s) else math.nan, "ci95_lo": math.nan,
                             "ci95_hi": math.nan, "wilcoxon_p": logrank_p(ta, tb, censor_s), "test": "logrank"})
                continue
            r = paired(np.where(both, a.values[m], np.nan), np.where(both, b.values[m], np.nan), seed=seed)
            rows.append({"a": a.name, "b": b.name, "metric": m, "n": r.n, "median_b_minus_a": r.median_diff,
                         "ci95_lo": r.ci_lo, "ci95_hi": r.ci_hi, "wilcoxon_p": r.wilcoxon_p,
                         "test": "wilcoxon"})
        present = (a.status != "") & (b.status != "")
        only_a, only_b, p = mcnemar_p(a.failed[present], b.failed[present])
        rows.append({"a": a.name, "b": b.name, "metric": "failed", "n": int(present.sum()),
                     "median_b_minus_a": float(only_b - only_a), "ci95_lo": math.nan, "ci95_hi": math.nan,
                     "wilcoxon_p": p, "test": "mcnemar", "only_a_failed": only_a, "only_b_failed": only_b})
    for row, adjusted in zip(rows, holm([float(r["wilcoxon_p"]) for r in rows]), strict=True):
        row["p_holm"] = adjusted
    return rows


def driver_rows(arms: Sequence[ArmTable], sampled: Sequence[str]) -> list[dict[str, Any]]:
    """Spearman rho and the rank-based first-order index (SALib RBD-FAST on the metric's ranks, with
    its 95 % bootstrap half-width) of every sampled factor for every metric and for failure (the 0/1
    indicator), per arm."""
    rows = []
    for a in arms:
        for target in (*METRICS, "failed"):
            y = a.failed.astype(float) if target == "failed" else np.where(a.flew, a.values[target], np.nan)
            if target == "failed":
                y = np.where(a.status != "", y, np.nan)
            x = np.column_stack([a.values[f] for f in sampled]) if sampled else np.empty((y.size, 0))
            indices = rank_sensitivity(x, y) if sampled else []
            for f, (s1, ci) in zip(sampled, indices, strict=True):
                rows.append({"arm": a.name, "target": target, "factor": f, "spearman": spearman(a.values[f], y),
                             "s1_rank": s1, "s1_rank_ci95": ci})
    return rows


def _write_csv(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    keys: list[str] = []
    for r in rows:
        keys.extend(k for k in r if k not in keys)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) and math.isfinite(v)
                            else ("nan" if isinstance(v, float) else v)) for k, v in r.items()})


def strongest_failure_factors(drivers: Sequence[Mapping[str, Any]], sampled: Sequence[str]) -> list[str]:
    """The two sampled factors most associated with failure (largest mean |rho| over the arms)."""
    score = {}
    for f in sampled:
        vals = [abs(r["spearman"]) for r in drivers if r["target"] == "failed" and r["factor"] == f
                and math.isfinite(r["spearman"])]
        score[f] = float(np.mean(vals)) if vals else 0.0
    return sorted(sampled, key=lambda f: -score[f])[:2]


def worst_samples(arm: ArmTable, k: int) -> list[int]:
    """The ``k`` worst samples: by status severity, then the largest max error after the transient."""
    present = np.flatnonzero(arm.status != "")
    err = arm.values["max_error_m"]
    key = sorted(present, key=lambda i: (_WORST_ORDER.get(str(arm.status[i]), 9),
                                         -(err[i] if math.isfinite(err[i]) else math.inf)))
    return [int(i) for i in key[:k]]


# -- plots -------------------------------------------------------------------------------------------

_LOG_METRICS = ("chattering_n_s", "energy_n2_s", "max_error_m", "rmse_m", "rmse_converged_m")


def _log_if_positive(set_scale: Callable[[str], None], metric: str, values: Sequence[np.ndarray]) -> None:
    """Log axis for the spread-out metrics, when there is something positive to show."""
    if metric in _LOG_METRICS and any(np.any(np.isfinite(v) & (v > 0)) for v in values):
        set_scale("log")


def _colors(n: int) -> list[Any]:
    from ground.plots import plt

    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def plot_cdfs(arms: Sequence[ArmTable], path: Path) -> None:
    """Empirical CDF of every metric, one line per arm (runs that flew to the end)."""
    from ground.plots import plt

    metrics = list(METRICS)
    cols = 3
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(13, 3.4 * rows))
    colors = _colors(len(arms))
    for ax, m in zip(axes.ravel(), metrics, strict=False):
        for a, c in zip(arms, colors, strict=True):
            v = np.sort(a.values[m][a.flew & np.isfinite(a.values[m])])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / max(1, int((a.status != '').sum())), where="post",
                        color=c, label=a.name)
        ax.set_title(m, fontsize=9)
        ax.set_ylabel("fraction of runs")
        ax.grid(True, alpha=0.3)
        _log_if_positive(ax.set_xscale, m, [a.values[m][a.flew] for a in arms])
    for ax in axes.ravel()[len(metrics):]:
        ax.axis("off")
    if axes.ravel()[0].get_legend_handles_labels()[0]:
        axes.ravel()[0].legend(fontsize=7)
    fig.suptitle("CDF per metric (a curve below 1 at the right: the rest failed or never converged)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_metric_vs_factors(arms: Sequence[ArmTable], metric: str, sampled: Sequence[str], path: Path) -> None:
    """``metric`` against each sampled factor, arms coloured; failures as crosses."""
    from ground.plots import plt

    cols = min(4, max(1, len(sampled)))
    rows = math.ceil(len(sampled) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
    colors = _colors(len(arms))
    for ax, f in zip(axes.ravel(), sampled, strict=False):
        for a, c in zip(arms, colors, strict=True):
            ok = a.flew & ~a.failed
            ax.scatter(a.values[f][ok], a.values[metric][ok], s=4, color=c, alpha=0.5, label=a.name)
            bad = a.flew & a.failed
            ax.scatter(a.values[f][bad], a.values[metric][bad], s=10, color=c, marker="x", alpha=0.8)
        ax.set_xlabel(f"{f} ({FACTORS[f].unit})" if FACTORS[f].unit else f, fontsize=8)
        ax.set_ylabel(metric, fontsize=8)
        ax.grid(True, alpha=0.3)
        _log_if_positive(ax.set_yscale, metric, [a.values[metric][a.flew] for a in arms])
    for ax in axes.ravel()[len(sampled):]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=6, markerscale=3)
    fig.suptitle(f"{metric} against each factor (x: failed runs)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_failure_map(arms: Sequence[ArmTable], fx: str, fy: str, path: Path) -> None:
    """Status of every run over the two factors most associated with failure, one panel per arm."""
    from ground.plots import plt

    fig, axes = plt.subplots(1, len(arms), figsize=(3.6 * len(arms), 3.4), squeeze=False)
    palette = {Status.OK.value: "tab:green", Status.NOT_CONVERGED.value: "tab:orange",
               Status.DIVERGED.value: "tab:red", Status.FAILSAFE.value: "tab:purple", Status.NAN.value: "black",
               Status.ERROR.value: "tab:gray"}
    for ax, a in zip(axes.ravel(), arms, strict=True):
        for status, color in palette.items():
            sel = a.status == status
            if sel.any():
                ax.scatter(a.values[fx][sel], a.values[fy][sel], s=6 if status == "ok" else 12, color=color,
                           label=f"{status} ({int(sel.sum())})", alpha=0.7)
        ax.set_title(a.name, fontsize=9)
        ax.set_xlabel(fx, fontsize=8)
        ax.set_ylabel(fy, fontsize=8)
        ax.legend(fontsize=6)
    fig.suptitle(f"failure map over {fx} and {fy}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# -- the report --------------------------------------------------------------------------------------

def _headline(summary: Sequence[Mapping[str, Any]]) -> list[str]:
    head = ("| arm | runs | failed | not conv. | diverged | failsafe | nan/error "
            "| t_conv KM median [95 % CI] (s) "
            "| RMSE conv. p50 / p95 (cm) | max err p95 (cm) | peak thrust p95 (N) | chattering p50 (N/s) "
            "| energy p50 (N²s) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in summary:
        lines.append(
            f"| {r['arm']} | {r['runs']} | {100 * r['failure_rate']:.1f} % | {r['n_not_converged']} | "
            f"{r['n_diverged']} | {r['n_failsafe']} | {r['n_nan'] + r['n_error']} | "
            f"{_km(r)} | "
            f"{_fmt(100 * r['rmse_converged_m_p50'], 3)} / {_fmt(100 * r['rmse_converged_m_p95'], 3)} | "
            f"{_fmt(100 * r['max_error_m_p95'], 3)} | {_fmt(r['peak_thrust_n_p95'], 3)} | "
            f"{_fmt(r['chattering_n_s_p50'], 3)} | {_fmt(r['energy_n2_s_p50'], 4)} |")
    return lines


def _km(r: Mapping[str, Any]) -> str:
    """The Kaplan-Meier median convergence time with its interval ('never' if half never converge)."""
    if "km_median_s" not in r:
        return f"{_fmt(r['t_converge_s_p50'], 3)}"
    med = r["km_median_s"]
    if not math.isfinite(med):
        return "never (< half converged)"
    hi = r["km_median_hi_s"]
    return f"{_fmt(med, 3)} [{_fmt(r['km_median_lo_s'], 3)}, {_fmt(hi, 3) if math.isfinite(hi) else '–'}]"


def in_operation(autopilot: Any, switching: np.ndarray, adaptive: np.ndarray) -> str:
    """What an arm flies, from its config and its runs' :data:`~campaign.runner.OPERATION` medians:
    a name by operation ("governed PD on s + ESO"), not by class ("tuned-asmc")."""
    kind = autopilot.controller.value
    sw = float(np.nanmedian(switching)) if np.isfinite(switching).any() else math.nan
    ad = float(np.nanmedian(adaptive)) if np.isfinite(adaptive).any() else math.nan
    if (kind == "smc" and math.isnan(sw)) or (kind == "asmc" and math.isnan(ad)):
        law = f"{kind} (its operation is not in these rows)"
    elif kind == "smc":
        law = ("PD on s (inside its boundary layer throughout)" if sw == 0 else
               f"PD on s (outside its boundary layer {100 * sw:.1f} % of steps, median)" if sw < 0.05 else
               f"sliding mode (outside its boundary layer {100 * sw:.0f} % of steps, median)")
    elif kind == "asmc":
        k1 = autopilot.asmc.eta + autopilot.asmc.mu_1  # k1(0), eq. (14): the gain theta adapts
        rel = ad / k1 if k1 > 0 else math.inf
        law = (f"adaptive SMC (theta moves {100 * rel:.0f} % of k1(0), median)" if rel >= 0.01 else
               f"fixed-gain law on s (the ASMC does not adapt: theta moves {100 * rel:.2g} % of k1(0))")
    else:
        law = {"sta": "super-twisting SMC", "pid": "PID cascade", "ardusub": "ArduSub's P-PI-PID cascade"}.get(
            kind, kind)
    est = autopilot.estimator.kind.value
    tail = {"eso": " + ESO", "kalman": " + Kalman filter", "kalman_input": " + input-aware Kalman filter",
            "none": " on the true states"}.get(est, f" + {est}")
    return ("governed " if autopilot.governor.enabled else "") + law + tail


def plot_survival(arms: Sequence[ArmTable], censor_s: float, path: Path) -> None:
    """Kaplan-Meier curves of the convergence time, one per arm (never converged: censored)."""
    from ground.plots import plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for a, c in zip(arms, _colors(len(arms)), strict=True):
        km = survival(a.values["t_converge_s"][a.flew], censor_s)
        if km.time_s.size:
            ax.step(np.concatenate([[0.0], km.time_s]), np.concatenate([[1.0], km.surviving]), where="post",
                    color=c, label=f"{a.name} ({km.converged} conv., {km.censored} cens.)")
    ax.axhline(0.5, color="gray", lw=0.8, ls=":")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("share not yet converged")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"Convergence, Kaplan-Meier (runs never converged censored at {censor_s:g} s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _operation_table(spec: CampaignSpec, plan: CampaignPlan | None, arms: Sequence[ArmTable]) -> list[str]:
    try:
        plan = plan or make_plan(spec)
    except ConfigError:  # a SPEC that no longer resolves (e.g. a vehicle file since removed)
        return []
    md = ["What each arm flies, in operation (from its runs: `switching_share`, `adaptive_range` in "
          "`runs.parquet`):", "", "| arm | controller | in operation |", "|---|---|---|"]
    for a, ap in zip(arms, plan.arms, strict=True):
        md.append(f"| {a.name} | {ap.autopilot.controller.value} | "
                  f"{in_operation(ap.autopilot, a.values['switching_share'], a.values['adaptive_range'])} |")
    return [*md, ""]


def _vehicle_name(source: str) -> str:
    """A shipped vehicle's name, or a vehicle file's name (the report does not show the SPEC's paths)."""
    return source.rsplit("/", 1)[-1]


def write_report(spec: CampaignSpec, cols: Mapping[str, np.ndarray], out_dir: Path, *,
                 plan: CampaignPlan | None = None, plots: bool = True,
                 progress: Callable[[str], None] | None = None) -> Path:
    """Write every report file into ``out_dir``; return the path of ``report.md``."""
    say = progress or (lambda text: None)
    arms = arm_tables(cols, spec)
    sampled = [f.name for f in spec.sampled]
    censor = censor_time_s(spec.settings)
    summary = summary_rows(arms, censor)
    pairs = pair_rows(arms, spec.settings.seed, censor)
    drivers = driver_rows(arms, sampled)
    _write_csv(summary, out_dir / "summary.csv")
    _write_csv(pairs, out_dir / "pairs.csv")
    _write_csv(drivers, out_dir / "drivers.csv")
    s = spec.settings
    md = [f"# Campaign report: {len(spec.arms)} arms x {s.runs} samples", "",
          f"Sampler {s.sampler.value}, seed {s.seed}, {s.duration_s:g} s per run, mission `{s.mission}`; "
          f"convergence band {100 * s.convergence_band_m:g} cm"
          + (f" on the error's RMS over every {s.convergence_window_s:g} s window" if s.convergence_window_s
             else "") + "; RMSE and max error after "
          f"t = {s.transient_s:g} s; diverged above {s.divergence_m:g} m. Every arm flies the same samples "
          "with the same seeds (paired comparisons).", "",
          "Factors: " + ", ".join(f"`{f.name}` = [{f.lo:g}, {f.hi:g}]" if f.sampled
                                  else f"`{f.name}` = {f.lo:g}" for f in spec.factors) + ".", "",
          "Arms: " + "; ".join(f"`{a.name}` (preset {a.preset}, controller {a.controller}"
                               + (f", estimator {a.estimator}" if a.estimator else "")
                               + (f", vehicle {_vehicle_name(a.vehicle)}" if a.vehicle else "")
                               + (f", model {_vehicle_name(a.model_vehicle)}" if a.model_vehicle else "")
                               + (", " + ", ".join(f"{k} = {v:g}" for k, v in a.params)
                                  if a.params else "") + ")"
                               for a in spec.arms) + ".", "",
          "## Headline", "", *_headline(summary), "",
          *_operation_table(spec, plan, arms),
          "Percentiles are over the runs that flew to the end; a run that never converged has no convergence "
          "time and counts in *not conv.* (full table: `summary.csv`).", ""]
    md += ["## Percentiles per metric", ""]
    for m, meaning in METRICS.items():
        md += [f"**{m}**: {meaning}", "", "| arm | n | p5 | p50 | p95 | p99 | max |",
               "|---|---|---|---|---|---|---|"]
        for r in summary:
            md.append(f"| {r['arm']} | {int(r[f'{m}_n'])} | " + " | ".join(
                _fmt(r[f"{m}_{k}"]) for k in ("p5", "p50", "p95", "p99", "max")) + " |")
        md.append("")
    md += ["## Convergence", "",
           "Convergence times as survival curves: Kaplan-Meier over every run that flew, a run that never "
           f"converged censored at {censor:g} s (the last time it could have: duration - hold), so an arm "
           "is not judged on the runs it happened to converge (scipy.stats.ecdf; median with the 95 % "
           "interval from the curve's log-log band). Criterion: "
           + (f"the error's RMS over every {s.convergence_window_s:g} s window stays under "
              f"{100 * s.convergence_band_m:g} cm to the end" if s.convergence_window_s else
              f"|error| stays under {100 * s.convergence_band_m:g} cm to the end")
           + f", for at least {s.convergence_hold_s:g} s.", "",
           "| arm | converged | censored | median (s) [95 % CI] |", "|---|---|---|---|"]
    for r in summary:
        md.append(f"| {r['arm']} | {r['km_converged']} | {r['km_censored']} | {_km(r)} |")
    md += ["", "## Pairwise comparisons (paired samples)", "",
           "B - A: median difference with a 95 % bootstrap interval (2,000 resamples) and the Wilcoxon "
           "signed-rank p-value; for convergence time, the difference of the Kaplan-Meier medians and the "
           "log-rank p (unpaired: it compares the two curves) over every sample both flew; for failures, the "
           "samples only A / only B failed and the "
           "exact McNemar p. "
           "p (Holm): adjusted for every test of this table (Holm-Bonferroni, statsmodels), the one to read "
           "when many pairs are compared. All pairs: `pairs.csv`.", "",
           "| A | B | metric | n | median B - A | 95 % CI | p | p (Holm) |",
           "|---|---|---|---|---|---|---|---|"]
    for r in pairs:
        if r["n"] == 0:
            continue  # no sample where both have a value (e.g. neither converged): in pairs.csv only
        if r["metric"] == "failed":
            md.append(f"| {r['a']} | {r['b']} | failed | {r['n']} | only A {r['only_a_failed']}, only B "
                      f"{r['only_b_failed']} | | {_fmt(r['wilcoxon_p'], 3)} | {_fmt(r['p_holm'], 3)} |")
        else:
            md.append(f"| {r['a']} | {r['b']} | {r['metric']} | {r['n']} | {_fmt(r['median_b_minus_a'])} | "
                      f"[{_fmt(r['ci95_lo'])}, {_fmt(r['ci95_hi'])}] | {_fmt(r['wilcoxon_p'], 3)} | "
                      f"{_fmt(r['p_holm'], 3)} |")
    md += ["", "## What drives each metric", "",
           "The factor with the largest first-order index per arm and target: SALib's RBD-FAST on the "
           "metric's ranks (robust to a heavy tail: one diverged run does not wipe out the others), with "
           "the half-width of its 95 % bootstrap interval (200 resamples) and the Spearman rho; all factors: "
           "`drivers.csv`. An index whose interval reaches 0 is not distinguished from no effect.", "",
           "| arm | target | strongest factor (S1 ± CI, rho) | second (S1 ± CI, rho) |", "|---|---|---|---|"]
    for a in arms:
        for target in (*METRICS, "failed"):
            rs = [r for r in drivers if r["arm"] == a.name and r["target"] == target]
            rs.sort(key=lambda r: -(r["s1_rank"] if math.isfinite(r["s1_rank"]) else -1.0))
            if not any(math.isfinite(r["s1_rank"]) for r in rs):
                why = ("every run failed" if target == "failed" and a.failed.all() else
                       "no run failed" if target == "failed" else "no value" if not a.flew.any()
                       else "too few values or constant")
                md.append(f"| {a.name} | {target} | – ({why}) | |")
                continue
            cells = [f"{r['factor']} ({_fmt(r['s1_rank'], 2)} ± {_fmt(r['s1_rank_ci95'], 2)}, "
                     f"{_fmt(r['spearman'], 2)})" for r in rs[:2]]
            md.append(f"| {a.name} | {target} | " + " | ".join(cells + [""] * (2 - len(cells))) + " |")
    md.append("")
    if plots:
        from ground.plots import plt  # noqa: F401  (Agg backend)

        say("plots")
        plot_cdfs(arms, out_dir / "cdfs.png")
        plot_survival(arms, censor, out_dir / "convergence_km.png")
        md += ["## Plots", "", "![CDFs](cdfs.png)", "", "![convergence, Kaplan-Meier](convergence_km.png)", ""]
        if sampled:
            for m in METRICS:
                plot_metric_vs_factors(arms, m, sampled, out_dir / f"factors_{m}.png")
            md += [f"- [{m} against the factors](factors_{m}.png)" for m in METRICS] + [""]
            fx, fy = (strongest_failure_factors(drivers, sampled) + sampled * 2)[:2]
            if fx != fy or len(sampled) == 1:
                plot_failure_map(arms, fx, fy, out_dir / "failure_map.png")
                md += [f"Failure map over the two factors most associated with failure ({fx}, {fy}):", "",
                       "![failure map](failure_map.png)", ""]
        if s.worst_runs > 0:
            md += _worst_runs(spec, plan or make_plan(spec), arms, out_dir, say)
    path = out_dir / "report.md"
    path.write_text("\n".join(md) + "\n")
    return path


def _worst_runs(spec: CampaignSpec, plan: CampaignPlan, arms: Sequence[ArmTable], out_dir: Path,
                say: Callable[[str], None]) -> list[str]:
    from paper.plots import plot_scenario

    worst_dir = out_dir / "worst"
    worst_dir.mkdir(exist_ok=True)
    md = ["## Worst runs, re-flown", "",
          "Per arm, the worst by status (nan, failsafe, diverged, not converged) then by max error after the "
          "transient; re-fly one with `depthpilot-ground campaign replay DIR --run ARM/SAMPLE` (add `--stack` "
          "for the processes).", "", "| run | status | max error (m) | plot |", "|---|---|---|---|"]
    samples = spec.samples()
    for ai, a in enumerate(arms):
        for i in worst_samples(a, spec.settings.worst_runs):
            say(f"re-flying {a.name}/{i}")
            task = RunTask(ai, i, spec.run_seed(i), tuple(float(v) for v in samples[i]), spec.sensor_seed(i))
            name = f"{a.name}_{i}.png"
            try:
                record = fly(plan, task)[0]
                plot_scenario(record, f"{a.name}/{i}: {a.status[i]}", worst_dir / name)
                link = f"[plot](worst/{name})"
            except Exception as exc:  # the run raised in the campaign too: say so, no plot
                link = f"raised {type(exc).__name__}"
            md.append(f"| `{a.name}/{i}` | {a.status[i]} | {_fmt(a.values['max_error_m'][i])} | {link} |")
    md.append("")
    return md
