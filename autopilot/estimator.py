"""Depth estimators: pressure to depth, then depth, heave rate and heave acceleration.

Two estimators share one interface (:class:`DepthEstimator`):

* :class:`KalmanDepthEstimator` (filterpy): constant-acceleration model driven by white jerk,
  state ``x = [z, z', z'']`` (m, m/s, m/s^2, + down), measurement ``z`` from pressure. The ASMC
  needs z'' (Assumption 4); a Kalman filter gives it without the noise amplification of a double
  finite difference. Noise matrices (docs/estimator.md):

      F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]
      Q = q * [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]
      R = sigma_z^2,  sigma_z = sensor noise sigma in metres of water

  with ``q`` the jerk power spectral density (m^2/s^5). The innovation is gated: a measurement
  whose normalized innovation y^2/S exceeds ``gate_sigma^2`` is rejected (predict only); after
  ``gate_reset_after`` consecutive rejections the filter re-initializes on the measurement, so a
  real step (or a fault that ended) cannot lock it out.

* :class:`FiniteDifferenceEstimator` (``none``): raw depth, first and second backward
  differences for the rates. Exact for noise-free data; useful to measure what the filter buys.

Time is injected: ``update(dt_s, pressure_pa)`` never reads a clock.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from scipy.linalg import solve_discrete_are

from autopilot.types import StateEstimate
from depthpilot.config import require

STANDARD_GRAVITY_M_S2 = 9.80665


class EstimatorKind(enum.Enum):
    """Which estimator the autopilot runs."""

    KALMAN = "kalman"
    NONE = "none"


@dataclass(frozen=True, kw_only=True, slots=True)
class EstimatorParams:
    """Estimator settings (also the pressure-to-depth conversion)."""

    kind: EstimatorKind = EstimatorKind.KALMAN
    measurement_noise_m: float = 0.02
    """sigma_z (m): the sensor's noise in metres of water; R = sigma_z^2."""
    jerk_psd_m2_s5: float = 3e-4
    """q (m^2/s^5): white-jerk power spectral density of the process model."""
    initial_rate_sigma_m_s: float = 0.5
    initial_accel_sigma_m_s2: float = 0.5
    gate_sigma: float = 6.0
    """Innovation gate in standard deviations; 0 disables gating."""
    gate_reset_after: int = 50
    """Consecutive rejected samples after which the filter re-initializes on the measurement."""
    water_density_kg_m3: float = 1025.0
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    atmospheric_pa: float = 101_325.0
    """Surface pressure (Pa) subtracted before converting to depth."""

    def __post_init__(self) -> None:
        require(self.measurement_noise_m > 0, "measurement_noise_m must be > 0")
        require(self.jerk_psd_m2_s5 > 0, "jerk_psd_m2_s5 must be > 0")
        require(self.initial_rate_sigma_m_s > 0, "initial_rate_sigma_m_s must be > 0")
        require(self.initial_accel_sigma_m_s2 > 0, "initial_accel_sigma_m_s2 must be > 0")
        require(self.gate_sigma == 0 or self.gate_sigma >= 2, "gate_sigma must be 0 or >= 2")
        require(self.gate_reset_after >= 1, "gate_reset_after must be >= 1")
        require(self.water_density_kg_m3 > 0, "water_density_kg_m3 must be > 0")
        require(self.gravity_m_s2 > 0, "gravity_m_s2 must be > 0")
        require(self.atmospheric_pa > 0, "atmospheric_pa must be > 0")

    def depth_from_pressure_m(self, pressure_pa: float) -> float:
        """z = (p - p_atm) / (rho g) (m, + down)."""
        return (pressure_pa - self.atmospheric_pa) / (self.water_density_kg_m3 * self.gravity_m_s2)


class DepthEstimator(Protocol):
    """Common interface: advance by ``dt_s``, fuse a pressure sample (Pa) if one arrived."""

    params: EstimatorParams
    rejected_count: int

    def update(self, dt_s: float, pressure_pa: float | None) -> StateEstimate: ...

    @property
    def initialized(self) -> bool: ...


def transition_matrix(dt_s: float) -> np.ndarray:
    """Constant-acceleration state transition F for step ``dt_s``."""
    return np.array([[1.0, dt_s, 0.5 * dt_s * dt_s], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])


def process_noise(dt_s: float, jerk_psd_m2_s5: float) -> np.ndarray:
    """Discretized white-jerk process noise Q (filterpy's continuous white-noise model)."""
    return np.asarray(Q_continuous_white_noise(dim=3, dt=dt_s, spectral_density=jerk_psd_m2_s5))


def steady_state_gain(params: EstimatorParams, dt_s: float) -> np.ndarray:
    """Steady-state Kalman gain from the discrete algebraic Riccati equation (reference)."""
    f = transition_matrix(dt_s)
    h = np.array([[1.0, 0.0, 0.0]])
    q = process_noise(dt_s, params.jerk_psd_m2_s5)
    r = np.array([[params.measurement_noise_m**2]])
    p_prior = solve_discrete_are(f.T, h.T, q, r)
    return (p_prior @ h.T / (h @ p_prior @ h.T + r)[0, 0]).ravel()


class KalmanDepthEstimator:
    """filterpy Kalman filter on ``[z, z', z'']`` with innovation gating."""

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self.kf = KalmanFilter(dim_x=3, dim_z=1)
        self.kf.H = np.array([[1.0, 0.0, 0.0]])
        self.kf.R = np.array([[params.measurement_noise_m**2]])
        self._dt_s = -1.0
        self._initialized = False
        self.rejected_count = 0
        self._consecutive_rejects = 0
        self.last_nis = math.nan
        self._z = np.zeros(1)
        self._estimate = StateEstimate(0.0, 0.0, 0.0)

    @property
    def initialized(self) -> bool:
        return self._initialized

    def _set_dt(self, dt_s: float) -> None:
        if dt_s != self._dt_s:
            self.kf.F = transition_matrix(dt_s)
            self.kf.Q = process_noise(dt_s, self.params.jerk_psd_m2_s5)
            self._dt_s = dt_s

    def _initialize(self, depth_m: float) -> None:
        p = self.params
        self.kf.x = np.array([depth_m, 0.0, 0.0])
        self.kf.P = np.diag([p.measurement_noise_m**2, p.initial_rate_sigma_m_s**2,
                             p.initial_accel_sigma_m_s2**2])
        self._initialized = True
        self._consecutive_rejects = 0

    @property
    def covariance(self) -> np.ndarray:
        """Posterior covariance P (3x3)."""
        return self.kf.P

    def update(self, dt_s: float, pressure_pa: float | None) -> StateEstimate:
        """Predict over ``dt_s`` (s), then fuse ``pressure_pa`` (Pa) unless None or gated out."""
        if not self._initialized:
            if pressure_pa is None:
                return self._estimate
            self._initialize(self.params.depth_from_pressure_m(pressure_pa))
        else:
            if dt_s > 0.0:
                self._set_dt(dt_s)
                self.kf.predict()
            if pressure_pa is not None:
                depth_m = self.params.depth_from_pressure_m(pressure_pa)
                x, p = self.kf.x, self.kf.P
                innovation_var = p[0, 0] + self.kf.R[0, 0]
                innovation = depth_m - x[0]
                self.last_nis = innovation * innovation / innovation_var
                gate = self.params.gate_sigma
                if gate > 0.0 and self.last_nis > gate * gate:
                    self.rejected_count += 1
                    self._consecutive_rejects += 1
                    if self._consecutive_rejects >= self.params.gate_reset_after:
                        self._initialize(depth_m)
                else:
                    self._consecutive_rejects = 0
                    self._z[0] = depth_m
                    self.kf.update(self._z)
        x = self.kf.x
        self._estimate = StateEstimate(float(x[0]), float(x[1]), float(x[2]))
        return self._estimate


class FiniteDifferenceEstimator:
    """The ``none`` estimator: raw depth, backward differences for rate and acceleration.

    Holds the last estimate while no sample arrives; rates are 0 until enough samples exist.
    """

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self.rejected_count = 0
        self._depth_m: float | None = None
        self._rate_m_s: float | None = None
        self._since_s = 0.0
        self._estimate = StateEstimate(0.0, 0.0, 0.0)

    @property
    def initialized(self) -> bool:
        return self._depth_m is not None

    def update(self, dt_s: float, pressure_pa: float | None) -> StateEstimate:
        """Advance by ``dt_s``; differentiate over the time since the previous sample."""
        self._since_s += dt_s
        if pressure_pa is None:
            return self._estimate
        depth_m = self.params.depth_from_pressure_m(pressure_pa)
        rate_m_s, accel_m_s2 = 0.0, 0.0
        if self._depth_m is not None and self._since_s > 0.0:
            rate_m_s = (depth_m - self._depth_m) / self._since_s
            if self._rate_m_s is not None:
                accel_m_s2 = (rate_m_s - self._rate_m_s) / self._since_s
            self._rate_m_s = rate_m_s
        self._depth_m = depth_m
        self._since_s = 0.0
        self._estimate = StateEstimate(depth_m, rate_m_s, accel_m_s2)
        return self._estimate


def make_estimator(params: EstimatorParams) -> KalmanDepthEstimator | FiniteDifferenceEstimator:
    """Build the estimator ``params.kind`` names."""
    if params.kind is EstimatorKind.KALMAN:
        return KalmanDepthEstimator(params)
    return FiniteDifferenceEstimator(params)
