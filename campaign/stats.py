"""Statistics of a campaign's result table (pure numpy/scipy, no I/O).

* :func:`percentiles`: p5 / p50 / p95 / p99 / max over the finite values.
* :func:`paired`: arm B - arm A on the samples both flew (common random numbers): median
  difference, its bootstrap percentile confidence interval, the Wilcoxon signed-rank p-value.
* :func:`mcnemar_p`: exact McNemar test on paired failures (discordant pairs, binomial).
* :func:`spearman` and :func:`rank_sensitivity`: which factor drives a metric. The first-order
  index is SALib's RBD-FAST (a given-data estimator, so it works for every sampler, not only for a
  Saltelli design) with its bootstrap confidence interval, computed on the *ranks* of the metric:
  one heavy-tailed run (a divergence of 40 m among centimetre errors) carries all the variance of
  the raw metric and wipes every variance-based index to 0; on ranks it moves one rank
  (tests/test_campaign.py shows both).
* :func:`survival`: Kaplan-Meier curve of the convergence time, runs that never converged
  censored at the last time they could have (scipy.stats.ecdf on CensoredData), with its median
  and interval; :func:`logrank_p`: two arms' curves compared (scipy.stats.logrank).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

QUANTILES = (("p5", 5.0), ("p50", 50.0), ("p95", 95.0), ("p99", 99.0))


def percentiles(values: np.ndarray) -> dict[str, float]:
    """p5, p50, p95, p99 (linear interpolation) and max of the finite values; n counts them."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    out: dict[str, float] = {"n": float(v.size)}
    for name, q in QUANTILES:
        out[name] = float(np.percentile(v, q)) if v.size else math.nan
    out["max"] = float(v.max()) if v.size else math.nan
    return out


@dataclass(frozen=True, slots=True)
class Paired:
    """B - A over the paired samples where both values are finite."""

    n: int
    median_diff: float
    ci_lo: float
    ci_hi: float
    wilcoxon_p: float


def bootstrap_median_ci(diff: np.ndarray, *, resamples: int = 2000, level: float = 0.95,
                        seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the median of ``diff`` (resamples drawn in chunks, so a
    100,000-sample campaign needs ~100 MB at most)."""
    n = diff.size
    if n == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    chunk = max(1, min(resamples, 10_000_000 // max(n, 1)))
    medians = []
    left = resamples
    while left > 0:
        k = min(chunk, left)
        medians.append(np.median(diff[rng.integers(0, n, (k, n))], axis=1))
        left -= k
    m = np.concatenate(medians)
    alpha = (1.0 - level) / 2.0
    return float(np.quantile(m, alpha)), float(np.quantile(m, 1.0 - alpha))


def paired(a: np.ndarray, b: np.ndarray, *, seed: int = 0) -> Paired:
    """Compare B with A sample by sample (same index = same sample and seeds)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    keep = np.isfinite(a) & np.isfinite(b)
    d = b[keep] - a[keep]
    if d.size == 0:
        return Paired(0, math.nan, math.nan, math.nan, math.nan)
    lo, hi = bootstrap_median_ci(d, seed=seed)
    if np.all(d == 0.0):
        p = 1.0
    else:
        p = float(stats.wilcoxon(d, zero_method="wilcox").pvalue) if np.count_nonzero(d) >= 1 else 1.0
    return Paired(int(d.size), float(np.median(d)), lo, hi, p)


def mcnemar_p(fail_a: np.ndarray, fail_b: np.ndarray) -> tuple[int, int, float]:
    """(A fails only, B fails only, exact two-sided McNemar p) over paired samples."""
    fa, fb = np.asarray(fail_a, dtype=bool), np.asarray(fail_b, dtype=bool)
    only_a, only_b = int(np.sum(fa & ~fb)), int(np.sum(fb & ~fa))
    n = only_a + only_b
    p = 1.0 if n == 0 else float(stats.binomtest(only_a, n, 0.5).pvalue)
    return only_a, only_b, p


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation over finite pairs; NaN when either side is constant."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(y[keep]) == 0:
        return math.nan
    return float(stats.spearmanr(x[keep], y[keep]).statistic)


RBD_HARMONICS = 6
"""M of RBD-FAST (SALib's default is 10; 6 keeps the estimate's bias lower at campaign sizes of
100-200 runs: tests/test_campaign.py checks the Ishigami function at 256 and 2,048 samples)."""
RBD_RESAMPLES = 200
RBD_MIN_ROWS = 10 * RBD_HARMONICS
"""Fewer rows give no index: SALib's bootstrap resamples half the rows, and with fewer than ~10 M
its periodogram has too few points (at 26 rows every resample gives S1 = 1, a zero-width interval;
at 32 the half-widths reach 0.8-1)."""


def rank_sensitivity(x: np.ndarray, y: np.ndarray, seed: int = 0) -> list[tuple[float, float]]:
    """First-order RBD-FAST index of every column of ``x`` (n, k) for the ranks of ``y`` (n,), with
    the half-width of its 95 % bootstrap interval (SALib ``rbd_fast.analyze``); rows with a
    non-finite value are dropped; (nan, nan) when too few rows are left or ``y`` is constant."""
    from SALib.analyze import rbd_fast

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = np.isfinite(y) & np.isfinite(x).all(axis=1)
    x, y = x[keep], y[keep]
    k = x.shape[1]
    if y.size < RBD_MIN_ROWS or np.ptp(y) == 0:
        return [(math.nan, math.nan)] * k
    problem = {"num_vars": k, "names": [f"x{j}" for j in range(k)],
               "bounds": [[float(c.min()), float(c.max()) if np.ptp(c) else float(c.min()) + 1.0] for c in x.T]}
    r = rbd_fast.analyze(problem, x, stats.rankdata(y), M=RBD_HARMONICS, num_resamples=RBD_RESAMPLES,
                         conf_level=0.95, seed=seed)
    return [(float(s1), float(ci)) if np.ptp(x[:, j]) else (math.nan, math.nan)
            for j, (s1, ci) in enumerate(zip(r["S1"], r["S1_conf"], strict=True))]


@dataclass(frozen=True, slots=True)
class Survival:
    """Kaplan-Meier estimate of P(not converged by t)."""

    time_s: np.ndarray
    """Event times (s)."""
    surviving: np.ndarray
    """P(T > t) just after each event time."""
    median_s: float
    """First time the curve reaches 0.5 (inf: it never does)."""
    median_ci_s: tuple[float, float]
    """The median's 95 % interval from the curve's pointwise log-log interval (inf: unbounded)."""
    converged: int
    censored: int


def survival(times_s: np.ndarray, censor_s: float) -> Survival:
    """Kaplan-Meier curve of the convergence times; NaN (never converged) is censored at ``censor_s``,
    the latest time a run could have converged (duration - hold)."""
    t = np.asarray(times_s, dtype=float)
    done = np.isfinite(t)
    if not t.size:
        return Survival(np.array([]), np.array([]), math.inf, (math.inf, math.inf), 0, 0)
    if not done.any():
        return Survival(np.array([censor_s]), np.array([1.0]), math.inf, (math.inf, math.inf), 0, int(t.size))
    data = stats.CensoredData(uncensored=t[done], right=np.full(int((~done).sum()), censor_s))
    res = stats.ecdf(data).sf
    q = res.quantiles
    p = res.probabilities
    with warnings.catch_warnings():  # undefined at S = 0 or 1: those points are left out of the band
        warnings.simplefilter("ignore", RuntimeWarning)
        ci = res.confidence_interval(0.95, method="log-log")
    lo_curve, hi_curve = ci.low.probabilities, ci.high.probabilities

    def first_below(curve: np.ndarray) -> float:
        hit = np.flatnonzero(curve <= 0.5)
        return float(q[hit[0]]) if hit.size else math.inf

    return Survival(np.asarray(q, dtype=float), np.asarray(p, dtype=float), first_below(p),
                    (first_below(lo_curve), first_below(hi_curve)), int(done.sum()), int((~done).sum()))


def logrank_p(a_s: np.ndarray, b_s: np.ndarray, censor_s: float) -> float:
    """Two-sided log-rank p of two arms' convergence times (NaN: censored at ``censor_s``); NaN if
    neither arm converged anywhere."""
    a, b = np.asarray(a_s, dtype=float), np.asarray(b_s, dtype=float)
    if not (np.isfinite(a).any() or np.isfinite(b).any()) or not a.size or not b.size:
        return math.nan

    def cd(t: np.ndarray) -> Any:
        done = np.isfinite(t)
        return stats.CensoredData(uncensored=t[done], right=np.full(int((~done).sum()), censor_s))

    return float(stats.logrank(cd(a), cd(b)).pvalue)
