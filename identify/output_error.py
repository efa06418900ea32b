"""Output-error identification: simulate the model under the logged commands, fit its depth to the
logged depth (scipy.optimize.least_squares), standard errors from the sandwich covariance.

The residual is the sensor noise when the model is right (no process noise: the logged command
is what the thrusters got, whatever the loop that computed it, so closed-loop data is fine).
Spikes are handled in two passes: a robust (soft-L1) fit, then samples further than
:data:`OUTLIER_SIGMAS` robust sigmas from it are dropped and the plain least-squares fit is run
from there. Uncertainty: the Gauss-Newton sandwich ``(J'J)^-1 (sum of segments' N S_hac) (J'J)^-1``
with S the Newey-West (Bartlett) long-run covariance of the scores ``J_t r_t``
(statsmodels ``S_hac_simple``), its bandwidth from Andrews' (1991) AR(1) plug-in rule on the
residuals; with white residuals it is the textbook ``sigma^2 (J'J)^-1``, with colored ones
(unmodelled current, waves, a wrong structure) it widens the intervals as far as the residuals'
correlation says.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import least_squares
from statsmodels.stats.sandwich_covariance import S_hac_simple

from identify.model import PARAMS, Segment, predict
from identify.result import Estimate, Identification, NotIdentifiableError

OUTLIER_SIGMAS = 6.0
COLORED_S = 1.0
"""Residuals correlated longer than this (s) get a warning: the model misses a slow force."""
LOWER = {
    "mass_kg": 1e-3,
    "linear_damping_kg_s": 0.0,
    "quadratic_damping_kg_m": 0.0,
    "net_buoyancy_n": -np.inf,
    "gain_up": 0.05,
    "time_constant_s": 0.0,
    "delay_s": -0.5,
}
UPPER = {
    "mass_kg": np.inf,
    "linear_damping_kg_s": np.inf,
    "quadratic_damping_kg_m": np.inf,
    "net_buoyancy_n": np.inf,
    "gain_up": 20.0,
    "time_constant_s": 2.0,
    "delay_s": 0.5,
}
SCALE = {
    "mass_kg": 1.0,
    "linear_damping_kg_s": 1.0,
    "quadratic_damping_kg_m": 1.0,
    "net_buoyancy_n": 0.1,
    "gain_up": 0.01,
    "time_constant_s": 1e-3,
    "delay_s": 1e-3,
}
_G = len(PARAMS)


def andrews_lags(residuals: np.ndarray) -> int:
    """Newey-West bandwidth by Andrews' AR(1) plug-in rule for the Bartlett kernel:
    1.1447 (alpha T)^(1/3), alpha = 4 rho^2 / ((1 - rho)^2 (1 + rho)^2)."""
    r = residuals - residuals.mean()
    n = r.size
    den = float(r @ r)
    if n < 4 or den == 0.0:
        return 0
    rho = min(0.99, max(-0.99, float(r[1:] @ r[:-1]) / den))
    alpha = 4.0 * rho * rho / ((1.0 - rho) ** 2 * (1.0 + rho) ** 2)
    return int(min(n // 4, math.ceil(1.1447 * (alpha * n) ** (1.0 / 3.0))))


def decorrelation_lags(residuals: np.ndarray, threshold: float = 0.05) -> int:
    """The first lag at which the residuals' autocorrelation falls below ``threshold`` (at most a
    quarter of the series): a bandwidth that sees a slow component under white noise, where the
    AR(1) plug-in (:func:`andrews_lags`), fooled by a small lag-1 correlation, does not."""
    r = residuals - residuals.mean()
    n = r.size
    if n < 8 or not r.any():
        return 0
    spec = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[: n // 4]
    acf = acf / acf[0]
    below = np.flatnonzero(acf < threshold)
    return int(below[0]) if below.size else n // 4


class _Problem:
    """The stacked residuals of all segments and their Jacobian (forward differences, each
    segment's own initial state only on its own rows; z0's column is exact)."""

    def __init__(self, segs: Sequence[Segment], masks: Sequence[np.ndarray]) -> None:
        self.segs, self.masks = list(segs), list(masks)
        self.rows = [int(s.sample_s.size) for s in self.segs]
        self.offsets = np.r_[0, np.cumsum(self.rows)].astype(int)
        self._cache: tuple[bytes, np.ndarray] | None = None

    def seg_residual(self, theta: np.ndarray, i: int, z0: float, w0: float) -> np.ndarray:
        s = self.segs[i]
        return (s.depth_m - predict(theta.tolist(), s, z0, w0)) * self.masks[i]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        theta = x[:_G]
        r = np.concatenate(
            [self.seg_residual(theta, i, x[_G + 2 * i], x[_G + 2 * i + 1]) for i in range(len(self.segs))]
        )
        self._cache = (key, r)
        return r

    def jacobian(
        self, x: np.ndarray, lower: np.ndarray, upper: np.ndarray, scale: np.ndarray
    ) -> np.ndarray:
        r0 = self.residuals(x)
        jac = np.zeros((r0.size, x.size))
        theta = x[:_G]
        for k in range(_G):
            h = 1e-6 * max(abs(x[k]), scale[k])
            if x[k] + h > upper[k]:
                h = -h
            t2 = theta.copy()
            t2[k] += h
            for i in range(len(self.segs)):
                a, b = self.offsets[i], self.offsets[i + 1]
                jac[a:b, k] = (self.seg_residual(t2, i, x[_G + 2 * i], x[_G + 2 * i + 1]) - r0[a:b]) / h
        for i in range(len(self.segs)):
            a, b = self.offsets[i], self.offsets[i + 1]
            jac[a:b, _G + 2 * i] = -self.masks[i]
            w0 = x[_G + 2 * i + 1]
            h = 1e-6 * max(abs(w0), 1e-3)
            jac[a:b, _G + 2 * i + 1] = (self.seg_residual(theta, i, x[_G + 2 * i], w0 + h) - r0[a:b]) / h
        return jac


def _initial_state(seg: Segment) -> tuple[float, float]:
    """z0, w0 from a line through the first second of samples."""
    t, z = seg.sample_s, seg.depth_m
    first = t <= t[0] + 1.0
    if first.sum() >= 3:
        slope, icept = np.polyfit(t[first] - seg.grid_s[0], z[first], 1)
        return float(icept), float(slope)
    return float(z[0]), 0.0


def fit(
    segs: Sequence[Segment],
    start: Mapping[str, float],
    *,
    noise_hint_m: float,
    anchor: str,
    fixed_masks: Sequence[np.ndarray] | None = None,
) -> Identification:
    """The output-error fit of ``segs`` from ``start`` (a value per :data:`PARAMS` name)."""
    if not segs:
        raise NotIdentifiableError("no segment to fit")
    t_start = time.perf_counter()
    lower = np.array([LOWER[p] for p in PARAMS] + [-np.inf] * (2 * len(segs)))
    upper = np.array([UPPER[p] for p in PARAMS] + [np.inf] * (2 * len(segs)))
    scale = np.array([SCALE[p] for p in PARAMS] + [0.01, 0.01] * len(segs))
    x0 = [min(max(float(start[p]), LOWER[p] + 1e-3 * SCALE[p]), UPPER[p] - 1e-3 * SCALE[p]) for p in PARAMS]
    for s in segs:
        x0 += list(_initial_state(s))
    x = np.array(x0)
    masks = [np.ones(s.sample_s.size) for s in segs] if fixed_masks is None else list(fixed_masks)
    prob = _Problem(segs, masks)

    def jac(v: np.ndarray) -> np.ndarray:
        return prob.jacobian(v, lower, upper, scale)

    outliers = 0
    if fixed_masks is None:
        robust = least_squares(
            prob.residuals,
            x,
            jac=jac,
            bounds=(lower, upper),
            x_scale=scale,
            loss="soft_l1",
            f_scale=3.0 * noise_hint_m,
            max_nfev=60,
            xtol=1e-8,
            ftol=1e-8,
        )
        x = robust.x
        r = prob.residuals(x)
        sigma = 1.4826 * float(np.median(np.abs(r - np.median(r))))
        for i in range(len(segs)):
            a, b = prob.offsets[i], prob.offsets[i + 1]
            bad = np.abs(r[a:b]) > OUTLIER_SIGMAS * max(sigma, 1e-6)
            masks[i][bad] = 0.0
            outliers += int(bad.sum())
        prob._cache = None
    sol = least_squares(
        prob.residuals,
        x,
        jac=jac,
        bounds=(lower, upper),
        x_scale=scale,
        max_nfev=100,
        xtol=1e-10,
        ftol=1e-10,
        gtol=1e-10,
    )
    x = sol.x
    r = prob.residuals(x)
    jac_x = jac(x)
    used = np.concatenate(masks) > 0
    n = int(used.sum())
    p = x.size
    if n <= p + 10:
        raise NotIdentifiableError(f"{n} samples for {p} unknowns")
    ju, ru = jac_x[used], r[used]
    try:
        bread = np.linalg.inv(ju.T @ ju)
    except np.linalg.LinAlgError:
        raise NotIdentifiableError(
            "the parameters are not separable in this log (singular information matrix)"
        ) from None
    meat = np.zeros((p, p))
    slowest_s = 0.0
    lags_used = []
    for i in range(len(segs)):
        a, b = prob.offsets[i], prob.offsets[i + 1]
        keep = masks[i] > 0
        ri, ji = r[a:b][keep], jac_x[a:b][keep]
        if ri.size < 4:
            continue
        decorrelated = decorrelation_lags(ri)
        lags = max(andrews_lags(ri), decorrelated)
        lags_used.append(lags)
        slowest_s = max(slowest_s, decorrelated * float(np.median(np.diff(segs[i].grid_s))))
        meat += S_hac_simple(ji * ri[:, None], nlags=lags)  # a sum over the rows, not a mean
    cov = bread @ meat @ bread
    dof = n - p
    sigma = math.sqrt(float(ru @ ru) / dof)
    estimates = {
        name: Estimate(float(x[k]), math.sqrt(max(cov[k, k], 0.0))) for k, name in enumerate(PARAMS)
    }
    estimates["noise_m"] = Estimate(sigma, sigma / math.sqrt(2.0 * dof))
    # The loop's latency, lag plus delay: what the log determines even where it cannot split it.
    t, d = PARAMS.index("time_constant_s"), PARAMS.index("delay_s")
    estimates["latency_s"] = Estimate(
        float(x[t] + x[d]), math.sqrt(max(cov[t, t] + cov[d, d] + 2 * cov[t, d], 0.0))
    )
    notes = [f"least_squares: {sol.message} ({sol.nfev} evaluations)"]
    if slowest_s > COLORED_S:
        notes.append(
            f"warning: the residuals stay correlated over {slowest_s:.1f} s: a force the model "
            "lacks (a current, a tether, waves) biases output error beyond its intervals; "
            "compare --method both"
        )
    initial = {
        s.source + f"@{s.grid_s[0]:.2f}s": [float(x[_G + 2 * i]), float(x[_G + 2 * i + 1])]
        for i, s in enumerate(segs)
    }
    return Identification(
        method="output-error",
        estimates=estimates,
        covariance=cov[:_G, :_G].tolist(),
        uncertainty=(
            "sandwich (Gauss-Newton bread, Newey-West meat, Bartlett lags "
            f"{min(lags_used, default=0)}-{max(lags_used, default=0)}: the larger of Andrews' rule "
            "and the residuals' decorrelation lag)"
        ),
        samples=n,
        segments=len(segs),
        duration_s=float(sum(s.duration_s for s in segs)),
        residual_rms_m=float(np.sqrt(np.mean(ru * ru))),
        outliers=outliers,
        sources=tuple(dict.fromkeys(s.source for s in segs)),
        seconds=time.perf_counter() - t_start,
        anchor=anchor,
        initial=initial,
        notes=tuple(notes),
    )
