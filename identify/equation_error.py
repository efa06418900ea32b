"""Equation-error identification on smoothed states: the second method, to compare with output error.

1. **Smooth**: a constant-acceleration Kalman filter and Rauch-Tung-Striebel smoother (filterpy's
   ``KalmanFilter.batch_filter`` and ``rts_smoother``) on each segment's depth samples, on the
   command grid (a missing sample is a prediction step); its white-jerk intensity is the one of
   :data:`JERK_GRID` with the highest innovation likelihood.
2. **Regress** eq. (V1) on the smoothed acceleration a, rate w:

       m_e a + d_l w + c w|w| + b - g_up F_up = F_down                (linear in the unknowns)

   with the commanded forces passed through the lag ``tau`` and the states shifted by ``delay``;
   (tau, delay) are the pair of :data:`TAU_GRID` x the delays on the sample grid with the smallest
   residual sum. Ordinary least squares (statsmodels) with Newey-West (HAC) standard errors, the
   residual being the unmodelled force: a disturbance enters it directly, additively, where in
   output error it accumulates twice integrated.

Cheap, needs no start, and robust to slow disturbances; but the smoothed acceleration is a
smoothed, lagged copy of the true one (errors in the regressors), which biases the mass and the
lag; tau and delay come from a grid, without a standard error. docs/identification.md compares.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
import statsmodels.api as sm
from filterpy.kalman import KalmanFilter

from identify.model import PARAMS, Segment
from identify.output_error import andrews_lags
from identify.result import Estimate, Identification, NotIdentifiableError

JERK_GRID = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0)
"""White-jerk spectral densities tried for the smoother ((m/s^3)^2 / Hz)."""
TAU_GRID = (0.0, 0.01, 0.02, 0.04, 0.08, 0.16)
MAX_DELAY_STEPS = 5


def _smooth(seg: Segment, noise_m: float, q: float) -> tuple[np.ndarray, float]:
    """RTS-smoothed [z, w, a] on the grid and the filter's log-likelihood."""
    grid = seg.grid_s
    dt = float(np.median(np.diff(grid)))
    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0, 0.0]])
    kf.R = np.array([[noise_m * noise_m]])
    # Q of white jerk of intensity q (closed form, as filterpy's Q_continuous_white_noise order 3).
    kf.Q = q * np.array(
        [[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2], [dt**3 / 6, dt**2 / 2, dt]]
    )
    idx = np.clip(np.round((seg.sample_s - grid[0]) / dt).astype(int), 0, grid.size - 1)
    zs: list[np.ndarray | None] = [None] * grid.size
    for i, z in zip(idx.tolist(), seg.depth_m.tolist(), strict=True):
        zs[i] = np.array([z])
    first = seg.depth_m[0]
    kf.x = np.array([first, 0.0, 0.0])
    kf.P = np.diag([noise_m**2, 1.0, 1.0])
    means, covs, _, _ = kf.batch_filter(zs, saver=None)
    # Log-likelihood of the innovations (recomputed: batch_filter keeps no per-step likelihood).
    ll = 0.0
    pred = np.einsum("ij,nj->ni", kf.F, means[:-1])
    for k in range(1, grid.size):
        zk = zs[k]
        if zk is None:
            continue
        pk = kf.F @ covs[k - 1] @ kf.F.T + kf.Q
        s = pk[0, 0] + kf.R[0, 0]
        v = float(zk[0]) - pred[k - 1, 0]
        ll -= 0.5 * (math.log(2 * math.pi * s) + v * v / s)
    xs, _, _, _ = kf.rts_smoother(means, covs)
    return xs, ll


def _lagged(force: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """The force on the grid after a first-order lag (exact for a held input), interval means."""
    if tau <= 0.0:
        return force
    g = 1.0 - math.exp(-dt / tau)
    out = np.empty_like(force)
    f = force[0]
    for i, target in enumerate(force.tolist()):
        f = f + (target - f) * g
        out[i] = f
    return out


def fit(segs: Sequence[Segment], *, noise_m: float, anchor: str) -> Identification:
    """The equation-error fit of ``segs`` (module doc); ``noise_m``: the sensor noise for the smoother."""
    if not segs:
        raise NotIdentifiableError("no segment to fit")
    t0 = time.perf_counter()
    smoothed = []
    for seg in segs:
        best = max(((*_smooth(seg, noise_m, q), q) for q in JERK_GRID), key=lambda r: r[1])
        smoothed.append(best)
    dt = float(np.median(np.diff(segs[0].grid_s)))
    best_fit = None
    for tau in TAU_GRID:
        for shift in range(MAX_DELAY_STEPS + 1):
            xs_rows, ys = [], []
            for seg, (xs, _, _) in zip(segs, smoothed, strict=True):
                n = seg.force_down_n.size
                fd = _lagged(seg.force_down_n, dt, tau)
                fu = _lagged(seg.force_up_n, dt, tau)
                # The force over interval j drives the state change j -> j+1: the smoothed
                # acceleration at the interval's middle; a delayed sensor shows the state late.
                k = n - shift
                if k < 10:
                    continue
                a = 0.5 * (xs[shift : shift + k, 2] + xs[shift + 1 : shift + k + 1, 2])
                w = 0.5 * (xs[shift : shift + k, 1] + xs[shift + 1 : shift + k + 1, 1])
                m = slice(0, k)
                xs_rows.append(np.column_stack([a, w, w * np.abs(w), np.ones_like(w), -fu[m]]))
                ys.append(fd[m])
            xm, y = np.vstack(xs_rows), np.concatenate(ys)
            ols = sm.OLS(y, xm).fit()
            if best_fit is None or ols.ssr < best_fit[0]:
                best_fit = (ols.ssr, tau, shift * dt, xm, y)
    assert best_fit is not None
    _, tau, delay, xm, y = best_fit
    ols0 = sm.OLS(y, xm).fit()
    lags = andrews_lags(np.asarray(ols0.resid))
    res = sm.OLS(y, xm).fit(cov_type="HAC", cov_kwds={"maxlags": lags})
    values, ses = np.asarray(res.params), np.asarray(res.bse)
    names = PARAMS[:5]
    estimates = {name: Estimate(float(values[k]), float(ses[k])) for k, name in enumerate(names)}
    estimates["time_constant_s"] = Estimate(tau, math.nan)
    estimates["delay_s"] = Estimate(delay, math.nan)
    estimates["noise_m"] = Estimate(noise_m, math.nan)
    estimates["latency_s"] = Estimate(tau + delay, math.nan)
    cov = np.full((len(PARAMS), len(PARAMS)), math.nan)
    cov[:5, :5] = np.asarray(res.cov_params())
    return Identification(
        method="equation-error",
        estimates=estimates,
        covariance=cov.tolist(),
        uncertainty=f"OLS with Newey-West (HAC, {lags} lags by Andrews' rule); tau and delay from a grid, "
        "no interval",
        samples=int(y.size),
        segments=len(segs),
        duration_s=float(sum(s.duration_s for s in segs)),
        residual_rms_m=math.nan,
        outliers=0,
        sources=tuple(dict.fromkeys(s.source for s in segs)),
        seconds=time.perf_counter() - t0,
        anchor=anchor,
        notes=(
            f"smoother jerk intensity {', '.join(f'{s[2]:g}' for s in smoothed)}; "
            f"equation residual {math.sqrt(ols0.ssr / y.size):.3g} N RMS",
        ),
    )
