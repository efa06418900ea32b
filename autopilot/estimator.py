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

* :class:`ExtendedStateObserver` (``eso``): input-aware, for the ``tuned`` preset
  (docs/tuned.md, eqs. E1-E3). A linear extended state observer on depth driven by the thrust
  actually commanded (:meth:`~ExtendedStateObserver.set_thrust`), with the controller's nominal
  model of eq. (1); its third state d^ (m/s^2) lumps what the model misses (mass and drag
  mismatch, disturbance). It corrects either on the pressure depth (``eso.source = "pressure"``)
  or on the Kalman filter's depth (``"kalman"``, the cascade, which keeps the filter's gating).

Time is injected: ``update(dt_s, pressure_pa)`` never reads a clock. Estimators that use the
input expose ``set_thrust(thrust_n)``; the others accept and ignore it. The kinds and their
config sections are listed once, in ``autopilot/registry.py``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from scipy.linalg import solve_discrete_are

from autopilot.control.base import ModelParams
from autopilot.tunable import tunable
from autopilot.types import StateEstimate
from depthpilot.config import require
from depthpilot.wire import STANDARD_ATMOSPHERE_PA, STANDARD_GRAVITY_M_S2


class EsoSource(enum.Enum):
    """What the extended state observer corrects on."""

    PRESSURE = "pressure"
    """The depth from each pressure sample, directly."""
    KALMAN = "kalman"
    """The Kalman filter's depth (cascade): the filter's gating guards the observer."""


@dataclass(frozen=True, kw_only=True, slots=True)
class EsoParams:
    """Extended state observer (``kind = "eso"``), eqs. (E1)-(E3) of docs/tuned.md."""

    bandwidth_rad_s: float = field(default=2.0, metadata=tunable(
        "BW", 0.01, 20, "rad/s", "ESO triple-pole bandwidth w_o"))
    """w_o (rad/s): the observer's triple pole; gains 3 w_o, 3 w_o^2, w_o^3."""
    source: EsoSource = field(default=EsoSource.PRESSURE, metadata=tunable(
        "SRC", 0, 1, "", "ESO corrects on the pressure depth or on the Kalman depth (cascade)"))

    def __post_init__(self) -> None:
        require(0 < self.bandwidth_rad_s <= 20, "eso bandwidth_rad_s must be in (0, 20]")


@dataclass(frozen=True, kw_only=True, slots=True)
class EstimatorParams:
    """Settings every estimator shares (also the pressure-to-depth conversion).

    The config's ``[autopilot.estimator]`` table is :data:`autopilot.registry.EstimatorConfig`:
    these fields plus ``kind`` and each estimator's own section (``eso``).
    """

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
    atmospheric_pa: float = STANDARD_ATMOSPHERE_PA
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

    def set_thrust(self, thrust_n: float) -> None:
        """The thrust (N) commanded for the coming period (input-aware estimators use it)."""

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


def _inverse_1x1(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a 1x1 matrix (the innovation covariance S of a scalar measurement)."""
    return np.array([[1.0 / matrix[0, 0]]])


class KalmanDepthEstimator:
    """filterpy Kalman filter on ``[z, z', z'']`` with innovation gating."""

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self.kf = KalmanFilter(dim_x=3, dim_z=1)
        self.kf.H = np.array([[1.0, 0.0, 0.0]])
        self.kf.R = np.array([[params.measurement_noise_m**2]])
        # filterpy lets the inverse be replaced; S is 1x1 here, and numpy.linalg.inv's general
        # path is a third of the filter's cost in lockstep.
        self.kf.inv = _inverse_1x1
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
        # Times arrive as floats (time_usec / 1e6): consecutive differences of a fixed period
        # differ in the last bits. Rebuilding F and Q for those costs ~70 us a step for nothing.
        if abs(dt_s - self._dt_s) > 1e-9:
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

    def set_thrust(self, thrust_n: float) -> None:
        """Input-blind: ignored."""

    def retune(self, params: EstimatorParams) -> None:
        """New noise settings (a parameter change), keeping the state and its covariance."""
        self.params = params
        self.kf.R = np.array([[params.measurement_noise_m**2]])
        self._dt_s = -1.0  # rebuild Q at the next step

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
        p = self.kf.P
        self._estimate = StateEstimate(float(x[0]), float(x[1]), float(x[2]), 0.0, float(p[0, 0]),
                                       float(p[1, 1]), float(p[2, 2]))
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

    def set_thrust(self, thrust_n: float) -> None:
        """Input-blind: ignored."""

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


class ExtendedStateObserver:
    """Linear ESO on depth, driven by the commanded thrust (docs/tuned.md, eqs. E1-E3).

    State [z^, w^, d^] (m, m/s, m/s^2); with the nominal model m^, c^ and the thrust u held over
    the period (:meth:`set_thrust`), measurement y (pressure depth, or the Kalman depth):

        z^' = w^ + l1 (y - z^)                                    (E1)
        w^' = (u - c^ w^|w^|) / m^ + d^ + l2 (y - z^)              (E2)
        d^' = l3 (y - z^),    l1 = 3 w_o, l2 = 3 w_o^2, l3 = w_o^3  (E3)

    discretized as a prediction under held u and d^ (exact for constant acceleration), then a
    correction scaled by the time since the previous correction. d^ is the acceleration the
    nominal model misses: with the plant m z'' + c z'|z'| + d = u, at steady state
    d^ = z'' - (u - c^ z'|z'|)/m^. Feeding the *clipped* thrust keeps d^ an estimate, not an
    error integrator, so thrust saturation cannot wind it up. Knowing u, the observer does not
    lag in a manoeuvre the way the input-blind Kalman filter does, so w_o can be low (strong
    noise rejection) without destabilizing the loop.

    The reported acceleration is the model's, (u - c^ w^|w^|)/m^ + d^, with the last thrust.

    Gating (source ``pressure``): a sample whose innovation exceeds ``gate_sigma`` times
    ``measurement_noise_m`` is dropped (predict only) and counted; after ``gate_reset_after``
    consecutive drops the observer re-initializes on the measurement, as the Kalman filter does.
    With source ``kalman`` the filter gates and the observer corrects on its depth.
    """

    def __init__(self, params: EstimatorParams, eso: EsoParams, model: ModelParams) -> None:
        self.params = params
        self.eso = eso
        self.model = model
        self._kalman = KalmanDepthEstimator(params) if eso.source is EsoSource.KALMAN else None
        w_o = eso.bandwidth_rad_s
        self._gains = (3.0 * w_o, 3.0 * w_o * w_o, w_o ** 3)
        self.rejected_count = 0
        self._initialized = False
        self._consecutive_rejects = 0
        self._since_s = 0.0
        self.thrust_n = 0.0
        self.depth_m = self.rate_m_s = self.disturbance_m_s2 = 0.0
        self._estimate = StateEstimate(0.0, 0.0, 0.0)

    @property
    def initialized(self) -> bool:
        return self._initialized

    def set_thrust(self, thrust_n: float) -> None:
        """The thrust (N) commanded for the coming period (held until the next update)."""
        self.thrust_n = thrust_n

    def _accel_m_s2(self) -> float:
        m = self.model
        return (self.thrust_n - m.drag_kg_m * self.rate_m_s * abs(self.rate_m_s)) / m.mass_kg \
            + self.disturbance_m_s2

    def update(self, dt_s: float, pressure_pa: float | None) -> StateEstimate:
        """Predict over ``dt_s`` (s) under the held thrust, then correct if a sample arrived."""
        measured: float | None = None
        if self._kalman is not None:
            if self._kalman.initialized or pressure_pa is not None:
                kf = self._kalman.update(dt_s, pressure_pa)
                self.rejected_count = self._kalman.rejected_count
                if pressure_pa is not None:
                    measured = kf.depth_m
        elif pressure_pa is not None:
            measured = self.params.depth_from_pressure_m(pressure_pa)
        if measured is not None and self._initialized and self._kalman is None:
            gate_m = self.params.gate_sigma * self.params.measurement_noise_m
            if gate_m > 0.0 and abs(measured - self.depth_m - dt_s * self.rate_m_s) > gate_m:
                self.rejected_count += 1
                self._consecutive_rejects += 1
                if self._consecutive_rejects >= self.params.gate_reset_after:
                    self._initialized = False  # a real step: start afresh on it
                else:
                    measured = None
            else:
                self._consecutive_rejects = 0
        if not self._initialized:
            if measured is None:
                return self._estimate
            self._initialized = True
            self._consecutive_rejects = 0
            self.depth_m, self.rate_m_s, self.disturbance_m_s2 = measured, 0.0, 0.0
            self._since_s = 0.0
        else:
            self._since_s += dt_s
            if dt_s > 0.0:
                acc = self._accel_m_s2()
                self.depth_m += dt_s * self.rate_m_s + 0.5 * dt_s * dt_s * acc
                self.rate_m_s += dt_s * acc
            if measured is not None and self._since_s > 0.0:
                l1, l2, l3 = self._gains
                h, innovation = self._since_s, measured - self.depth_m
                self.depth_m += l1 * h * innovation  # (E1)
                self.rate_m_s += l2 * h * innovation  # (E2)
                self.disturbance_m_s2 += l3 * h * innovation  # (E3)
                self._since_s = 0.0
        self._estimate = StateEstimate(self.depth_m, self.rate_m_s, self._accel_m_s2(),
                                       self.disturbance_m_s2)
        return self._estimate
