"""Depth estimators: pressure to depth, then depth, heave rate and heave acceleration.

Two estimators share one interface (:class:`DepthEstimator`):

* :class:`KalmanDepthEstimator`: constant-acceleration model driven by white jerk,
  state ``x = [z, z', z'']`` (m, m/s, m/s^2, + down), measurement ``z`` from pressure. The ASMC
  needs z'' (Assumption 4); a Kalman filter gives it without the noise amplification of a double
  finite difference. Noise matrices (docs/estimator.md):

      F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]
      Q = q * [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]
      R = sigma_z^2,  sigma_z = sensor noise sigma in metres of water

  with ``q`` the jerk power spectral density (m^2/s^5). The innovation is gated: a measurement
  whose normalized innovation y^2/S exceeds ``gate_sigma^2`` is rejected (predict only); after
  ``gate_reset_after`` consecutive rejections the filter re-initializes on the measurement
  (keeping its rate estimate), so a real step (or a fault that ended) cannot lock it out.

* :class:`FiniteDifferenceEstimator` (``none``): raw depth, first and second backward
  differences for the rates. Exact for noise-free data; useful to measure what the filter buys.

* :class:`InputKalmanEstimator` (``kalman_input``): input-aware Kalman filter (filterpy's
  equations) on ``x = [z, z', d]``, the thrust commanded as control input ``B u`` through the
  nominal model of eq. (1) and ``d`` (m/s^2) the acceleration the model misses (mismatch and
  disturbance) as a random walk; linearized drag in F (an extended Kalman filter), covariance,
  NEES and a statistical gate like the Kalman filter's (docs/estimator.md).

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
import statistics
from dataclasses import dataclass, field
from typing import Any, Protocol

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
class KalmanInputParams:
    """Input-aware Kalman filter (``kind = "kalman_input"``), docs/estimator.md."""

    disturbance_psd_m2_s5: float = field(default=3e-4, metadata=tunable(
        "QD", 1e-9, 10, "m^2/s^5", "input-aware Kalman: PSD of the random walk of the lumped disturbance d"))
    """q_d (m^2/s^5): white-noise PSD driving d' (d a random walk); NEES-calibrated."""
    initial_disturbance_sigma_m_s2: float = field(default=0.1, metadata=tunable(
        "D_SD0", 1e-6, 10, "m/s^2", "input-aware Kalman: prior sigma of d at initialization"))
    """Prior sigma of d (m/s^2) at initialization."""

    def __post_init__(self) -> None:
        require(1e-9 <= self.disturbance_psd_m2_s5 <= 10, "disturbance_psd_m2_s5 must be in [1e-9, 10]")
        require(1e-6 <= self.initial_disturbance_sigma_m_s2 <= 10,
                "initial_disturbance_sigma_m_s2 must be in [1e-6, 10]")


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


def _symmetric(p00: float, p01: float, p02: float, p11: float, p12: float, p22: float) -> np.ndarray:
    return np.array([[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]])


class ScalarKalmanFilter:
    """filterpy's ``KalmanFilter(dim_x=3, dim_z=1)`` with ``H = [1, 0, 0]``, in plain floats.

    The subset :class:`KalmanDepthEstimator` uses: ``x``, ``P``, ``F``, ``Q``, ``R``, ``K`` (numpy
    arrays in and out, filterpy's shapes and defaults), :meth:`predict` and :meth:`update`, with
    filterpy's equations written out per element:

        predict:  x = F x,  P = F P F' + Q
        update:   y = z - x0,  S = P00 + R,  K = P[:, 0] S^-1,  x = x + K y,
                  P = (I - K H) P (I - K H)' + K R K'          (Joseph form)

    P and Q are covariances and kept symmetric (their upper triangle is used). When F has the
    constant-acceleration form [[1, a, b], [0, 1, c], [0, 0, 1]] (:func:`transition_matrix`) its
    zeros and ones are not multiplied out; any other F takes the dense 3x3 path.
    """

    def __init__(self) -> None:
        self._x = (0.0, 0.0, 0.0)
        self._p = (1.0, 0.0, 0.0, 1.0, 0.0, 1.0)  # upper triangle: P00 P01 P02 P11 P12 P22
        self._q = (1.0, 0.0, 0.0, 1.0, 0.0, 1.0)
        self._f = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # row-major
        self._ca: tuple[float, float, float] | None = (0.0, 0.0, 0.0)
        self._r = 1.0
        self._k = (0.0, 0.0, 0.0)

    @staticmethod
    def _upper(value: np.ndarray) -> tuple[float, float, float, float, float, float]:
        m = np.asarray(value, dtype=np.float64).reshape(3, 3)
        return (float(m[0, 0]), float(m[0, 1]), float(m[0, 2]), float(m[1, 1]), float(m[1, 2]),
                float(m[2, 2]))

    @property
    def x(self) -> np.ndarray:
        """State [z, z', z''] (shape (3,))."""
        return np.array(self._x)

    @x.setter
    def x(self, value: np.ndarray) -> None:
        v = np.asarray(value, dtype=np.float64).reshape(3)
        self._x = (float(v[0]), float(v[1]), float(v[2]))

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (filterpy's name)
        """State covariance (3x3)."""
        return _symmetric(*self._p)

    @P.setter
    def P(self, value: np.ndarray) -> None:  # noqa: N802
        self._p = self._upper(value)

    @property
    def Q(self) -> np.ndarray:  # noqa: N802
        """Process noise covariance (3x3)."""
        return _symmetric(*self._q)

    @Q.setter
    def Q(self, value: np.ndarray) -> None:  # noqa: N802
        self._q = self._upper(value)

    @property
    def F(self) -> np.ndarray:  # noqa: N802
        """State transition matrix (3x3)."""
        return np.array(self._f).reshape(3, 3)

    @F.setter
    def F(self, value: np.ndarray) -> None:  # noqa: N802
        f = np.asarray(value, dtype=np.float64).reshape(9).tolist()
        self._f = (f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8])
        ca = f[0] == f[4] == f[8] == 1.0 and f[3] == f[6] == f[7] == 0.0
        self._ca = (f[1], f[2], f[5]) if ca else None

    @property
    def R(self) -> np.ndarray:  # noqa: N802
        """Measurement noise variance (1x1)."""
        return np.array([[self._r]])

    @R.setter
    def R(self, value: np.ndarray | float) -> None:  # noqa: N802
        self._r = float(np.asarray(value, dtype=np.float64).reshape(1)[0])

    @property
    def H(self) -> np.ndarray:  # noqa: N802
        """Measurement matrix (1x3), fixed: the filter measures z."""
        return np.array([[1.0, 0.0, 0.0]])

    @property
    def K(self) -> np.ndarray:  # noqa: N802
        """Kalman gain of the last update (3x1)."""
        return np.array(self._k).reshape(3, 1)

    def predict(self) -> None:
        """x = F x, P = F P F' + Q."""
        x0, x1, x2 = self._x
        p00, p01, p02, p11, p12, p22 = self._p
        q00, q01, q02, q11, q12, q22 = self._q
        if self._ca is not None:
            a, b, c = self._ca  # F = [[1, a, b], [0, 1, c], [0, 0, 1]]
            self._x = (x0 + a * x1 + b * x2, x1 + c * x2, x2)
            n00 = p00 + a * p01 + b * p02  # N = F P, the rows needed for the upper triangle
            n01 = p01 + a * p11 + b * p12
            n02 = p02 + a * p12 + b * p22
            n11 = p11 + c * p12
            n12 = p12 + c * p22
            self._p = (n00 + a * n01 + b * n02 + q00, n01 + c * n02 + q01, n02 + q02,
                       n11 + c * n12 + q11, n12 + q12, p22 + q22)
            return
        f00, f01, f02, f10, f11, f12, f20, f21, f22 = self._f
        self._x = (f00 * x0 + f01 * x1 + f02 * x2, f10 * x0 + f11 * x1 + f12 * x2,
                   f20 * x0 + f21 * x1 + f22 * x2)
        n00, n01, n02 = (f00 * p00 + f01 * p01 + f02 * p02, f00 * p01 + f01 * p11 + f02 * p12,
                         f00 * p02 + f01 * p12 + f02 * p22)
        n10, n11, n12 = (f10 * p00 + f11 * p01 + f12 * p02, f10 * p01 + f11 * p11 + f12 * p12,
                         f10 * p02 + f11 * p12 + f12 * p22)
        n20, n21, n22 = (f20 * p00 + f21 * p01 + f22 * p02, f20 * p01 + f21 * p11 + f22 * p12,
                         f20 * p02 + f21 * p12 + f22 * p22)
        self._p = (n00 * f00 + n01 * f01 + n02 * f02 + q00, n00 * f10 + n01 * f11 + n02 * f12 + q01,
                   n00 * f20 + n01 * f21 + n02 * f22 + q02, n10 * f10 + n11 * f11 + n12 * f12 + q11,
                   n10 * f20 + n11 * f21 + n12 * f22 + q12, n20 * f20 + n21 * f21 + n22 * f22 + q22)

    def update(self, z: float) -> None:
        """Fuse the measured depth ``z`` (m): gain, state, Joseph-form covariance."""
        x0, x1, x2 = self._x
        p00, p01, p02, p11, p12, p22 = self._p
        r = self._r
        y = z - x0
        si = 1.0 / (p00 + r)
        k0, k1, k2 = p00 * si, p01 * si, p02 * si
        self._k = (k0, k1, k2)
        self._x = (x0 + k0 * y, x1 + k1 * y, x2 + k2 * y)
        g = 1.0 - k0  # I - K H = [[g, 0, 0], [-k1, 1, 0], [-k2, 0, 1]]
        m00, m01, m02 = g * p00, g * p01, g * p02  # M = (I - K H) P
        m10, m11, m12 = p01 - k1 * p00, p11 - k1 * p01, p12 - k1 * p02
        m20, m22 = p02 - k2 * p00, p22 - k2 * p02
        self._p = (m00 * g + k0 * r * k0, m01 - k1 * m00 + k0 * r * k1, m02 - k2 * m00 + k0 * r * k2,
                   m11 - k1 * m10 + k1 * r * k1, m12 - k2 * m10 + k1 * r * k2,
                   m22 - k2 * m20 + k2 * r * k2)


class RejectedRun:
    """The samples of a streak of gated-out measurements: times (s, any origin) and depths (m).

    When a streak is long enough to re-initialize an estimator (a real depth step, or a fault that
    ended), its own rate estimate is half a second of prediction only: stale, and while manoeuvring
    far off. The re-initialization takes depth and rate from the rejected samples instead, by a
    Theil-Sen fit (median of the pairwise slopes, then the median intercept): robust to the spikes
    that may be among them (up to ~29 %), and with 2 cm noise, 50 samples over 0.5 s give the rate
    to ~2-3 cm/s. O(n^2) in the streak, once per re-initialization.
    """

    __slots__ = ("_depths", "_times")

    def __init__(self) -> None:
        self._times: list[float] = []
        self._depths: list[float] = []

    def clear(self) -> None:
        self._times.clear()
        self._depths.clear()

    def add(self, time_s: float, depth_m: float) -> None:
        self._times.append(time_s)
        self._depths.append(depth_m)

    def fit(self, depth_m: float, rate_m_s: float) -> tuple[float, float]:
        """(depth at the last sample (m), rate (m/s)); the arguments when the streak cannot say."""
        t, z = self._times, self._depths
        n = len(t)
        slopes = [(z[j] - z[i]) / (t[j] - t[i]) for i in range(n) for j in range(i + 1, n) if t[j] > t[i]]
        if not slopes:
            return depth_m, rate_m_s
        slope = statistics.median(slopes)
        t_end = t[-1]
        return statistics.median(zi + slope * (t_end - ti) for ti, zi in zip(t, z, strict=True)), slope


class KalmanDepthEstimator:
    """Kalman filter on ``[z, z', z'']`` with innovation gating.

    ``backend="scalar"`` (default) runs :class:`ScalarKalmanFilter`, pure-Python floats: about
    3 us a step instead of filterpy's ~20 us of numpy small-matrix overhead, and reproducible bit
    for bit on any machine (IEEE 754 arithmetic in a fixed order). ``backend="filterpy"`` runs
    filterpy's ``KalmanFilter``, the same equations through numpy's ``dot``, i.e. OpenBLAS kernels
    chosen per CPU at run time (FMA or not): results can differ in the last bits between
    machines. The two agree to a few 1e-14 relative (tests/test_estimator.py).
    """

    def __init__(self, params: EstimatorParams, *, backend: str = "scalar") -> None:
        require(backend in ("scalar", "filterpy"), f"unknown Kalman backend {backend!r}")
        self.params = params
        self.backend = backend
        self.kf: Any
        """The filter: :class:`ScalarKalmanFilter`, or filterpy's ``KalmanFilter``."""
        self._scalar: ScalarKalmanFilter | None = None
        if backend == "scalar":
            self.kf = self._scalar = ScalarKalmanFilter()
        else:
            self.kf = KalmanFilter(dim_x=3, dim_z=1)
            self.kf.H = np.array([[1.0, 0.0, 0.0]])
            # filterpy lets the inverse be replaced; S is 1x1 here, and numpy.linalg.inv's
            # general path is a third of the filter's cost in lockstep.
            self.kf.inv = _inverse_1x1
        self.kf.R = np.array([[params.measurement_noise_m**2]])
        self._dt_s = -1.0
        self._initialized = False
        self.rejected_count = 0
        self._consecutive_rejects = 0
        self._rejected = RejectedRun()
        self._clock_s = 0.0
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

    def _initialize(self, depth_m: float, rate_m_s: float = 0.0) -> None:
        p = self.params
        self.kf.x = np.array([depth_m, rate_m_s, 0.0])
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
        return np.asarray(self.kf.P)

    def update(self, dt_s: float, pressure_pa: float | None) -> StateEstimate:
        """Predict over ``dt_s`` (s), then fuse ``pressure_pa`` (Pa) unless None or gated out."""
        self._clock_s += dt_s
        if not self._initialized:
            if pressure_pa is None:
                return self._estimate
            self._initialize(self.params.depth_from_pressure_m(pressure_pa))
        else:
            if dt_s > 0.0:
                if abs(dt_s - self._dt_s) > 1e-9:
                    self._set_dt(dt_s)
                self.kf.predict()
            if pressure_pa is not None:
                depth_m = self.params.depth_from_pressure_m(pressure_pa)
                fast = self._scalar
                if fast is not None:
                    innovation_var = fast._p[0] + fast._r
                    innovation = depth_m - fast._x[0]
                else:
                    innovation_var = self.kf.P[0, 0] + self.kf.R[0, 0]
                    innovation = depth_m - self.kf.x[0]
                self.last_nis = innovation * innovation / innovation_var
                gate = self.params.gate_sigma
                if gate > 0.0 and self.last_nis > gate * gate:
                    self.rejected_count += 1
                    self._consecutive_rejects += 1
                    self._rejected.add(self._clock_s, depth_m)
                    if self._consecutive_rejects >= self.params.gate_reset_after:
                        # Re-initialize (a real step, or a fault that ended) on depth and rate of
                        # the rejected samples (RejectedRun): the vehicle did not stop. z''
                        # restarts from 0 (its prior sigma covers it).
                        rate = fast._x[1] if fast is not None else float(self.kf.x[1])
                        self._initialize(*self._rejected.fit(depth_m, rate))
                        self._rejected.clear()
                elif fast is not None:
                    self._consecutive_rejects = 0
                    self._rejected.clear()
                    fast.update(depth_m)
                else:
                    self._consecutive_rejects = 0
                    self._rejected.clear()
                    self._z[0] = depth_m
                    self.kf.update(self._z)
        if self._scalar is not None:
            x0, x1, x2 = self._scalar._x
            p00, _, _, p11, _, p22 = self._scalar._p
            self._estimate = StateEstimate(x0, x1, x2, 0.0, p00, p11, p22)
            return self._estimate
        x = self.kf.x
        p = self.kf.P
        self._estimate = StateEstimate(float(x[0]), float(x[1]), float(x[2]), 0.0, float(p[0, 0]),
                                       float(p[1, 1]), float(p[2, 2]))
        return self._estimate


class InputKalmanEstimator:
    """Kalman filter on ``x = [z, z', d]`` with the commanded thrust as control input.

    The nominal model of eq. (1), ``m^ z'' + c^ z'|z'| = u``, with ``d`` (m/s^2) the acceleration
    it misses: the plant ``m z'' + c z'|z'| + d_force = u`` gives ``d = z'' - (u - c^ z'|z'|)/m^``
    (mass and drag mismatch, disturbance). d is a random walk driven by white noise of PSD q_d, so
    the process noise is filterpy's ``Q_continuous_white_noise(3, dt, q_d)``. Over a period with
    the thrust u held (:meth:`set_thrust`, the command of the previous step) and
    ``a = (u - c^ w|w|)/m^ + d``:

        z+ = z + dt w + dt^2/2 a,   w+ = w + dt a,   d+ = d                    (K1)
        F  = [[1, dt - dt^2 g/2, dt^2/2], [0, 1 - dt g, dt], [0, 0, 1]],  g = 2 c^ |w| / m^
        B  = [dt^2 / (2 m^), dt / m^, 0]',   u_B = u + c^ w|w|                  (K2)
        H  = [1, 0, 0],   R = sigma_z^2

    F is the Jacobian of (K1) (drag linearized at the estimate: an extended Kalman filter), and
    with ``u_B`` the linear form ``F x + B u_B`` equals (K1) exactly, so filterpy's
    ``predict(u, B, F, Q)`` propagates the nonlinear model's mean and the EKF covariance. Feeding
    the *commanded* (clipped) thrust keeps d an estimate, not an error integrator.

    The reported z'' is the model's, ``a`` with the last thrust, and its variance
    ``g^2 P_ww - 2 g P_wd + P_dd``; ``disturbance_accel_m_s2`` is d. Gating as the Kalman
    filter's: normalized innovation above ``gate_sigma^2`` is dropped, and after
    ``gate_reset_after`` drops the filter re-initializes on depth and rate fitted to the rejected
    samples (:class:`RejectedRun`; a depth step does not stop the vehicle), d from its prior.

    ``backend="scalar"`` (default) runs the equations in Python floats (reproducible bit for bit on
    any machine, ~4x faster); ``backend="filterpy"`` runs filterpy's ``KalmanFilter``;
    tests/test_estimator.py checks they agree to ~1e-12.
    """

    def __init__(self, params: EstimatorParams, section: KalmanInputParams, model: ModelParams,
                 *, backend: str = "scalar") -> None:
        require(backend in ("scalar", "filterpy"), f"unknown Kalman backend {backend!r}")
        self.params = params
        self.section = section
        self.model = model
        self.backend = backend
        self.kf: Any
        """The filter: :class:`ScalarKalmanFilter` or filterpy's ``KalmanFilter``."""
        self._scalar: ScalarKalmanFilter | None = None
        if backend == "scalar":
            self.kf = self._scalar = ScalarKalmanFilter()
        else:
            self.kf = KalmanFilter(dim_x=3, dim_z=1)
            self.kf.H = np.array([[1.0, 0.0, 0.0]])
            self.kf.inv = _inverse_1x1
        self.kf.R = np.array([[params.measurement_noise_m**2]])
        self._q_dt = -1.0
        self._q = (0.0,) * 6
        self._initialized = False
        self.rejected_count = 0
        self._consecutive_rejects = 0
        self._rejected = RejectedRun()
        self._clock_s = 0.0
        self.last_nis = math.nan
        self.thrust_n = 0.0
        self._z = np.zeros(1)
        self._estimate = StateEstimate(0.0, 0.0, 0.0)

    @property
    def initialized(self) -> bool:
        return self._initialized

    def set_thrust(self, thrust_n: float) -> None:
        """The thrust (N) commanded for the coming period (held until the next update)."""
        self.thrust_n = thrust_n

    def retune(self, params: EstimatorParams) -> None:
        """New noise settings (a parameter change), keeping the state and its covariance."""
        self.params = params
        self.section = getattr(params, "kalman_input", self.section)
        self.kf.R = np.array([[params.measurement_noise_m**2]])
        self._q_dt = -1.0

    @property
    def covariance(self) -> np.ndarray:
        """Posterior covariance P of [z, z', d] (3x3)."""
        return np.asarray(self.kf.P)

    @property
    def state(self) -> tuple[float, float, float]:
        """[z (m), z' (m/s), d (m/s^2)]."""
        if self._scalar is not None:
            return self._scalar._x
        x = np.asarray(self.kf.x).ravel()
        return float(x[0]), float(x[1]), float(x[2])

    def _initialize(self, depth_m: float, rate_m_s: float, disturbance_m_s2: float) -> None:
        p = self.params
        self.kf.x = np.array([depth_m, rate_m_s, disturbance_m_s2])
        self.kf.P = np.diag([p.measurement_noise_m**2, p.initial_rate_sigma_m_s**2,
                             self.section.initial_disturbance_sigma_m_s2**2])
        self._initialized = True
        self._consecutive_rejects = 0

    def _predict(self, dt_s: float) -> None:
        m = self.model
        z, w, d = self.state
        if abs(dt_s - self._q_dt) > 1e-9:
            q = process_noise(dt_s, self.section.disturbance_psd_m2_s5)
            self._q = (float(q[0, 0]), float(q[0, 1]), float(q[0, 2]), float(q[1, 1]), float(q[1, 2]),
                       float(q[2, 2]))
            self._q_dt = dt_s
            if self._scalar is None:
                self.kf.Q = q
        half = 0.5 * dt_s * dt_s
        g = 2.0 * m.drag_kg_m * abs(w) / m.mass_kg
        f01, f02, f11, f12 = dt_s - half * g, half, 1.0 - dt_s * g, dt_s  # (K2)
        fast = self._scalar
        if fast is None:
            f = np.array([[1.0, f01, f02], [0.0, f11, f12], [0.0, 0.0, 1.0]])
            b = np.array([[half / m.mass_kg], [dt_s / m.mass_kg], [0.0]])
            self.kf.predict(u=np.array([self.thrust_n + m.drag_kg_m * w * abs(w)]), B=b, F=f)
            return
        acc = (self.thrust_n - m.drag_kg_m * w * abs(w)) / m.mass_kg + d  # (K1)
        fast._x = (z + dt_s * w + half * acc, w + dt_s * acc, d)
        p00, p01, p02, p11, p12, p22 = fast._p
        q00, q01, q02, q11, q12, q22 = self._q
        n00 = p00 + f01 * p01 + f02 * p02  # N = F P, the rows needed for the upper triangle
        n01 = p01 + f01 * p11 + f02 * p12
        n02 = p02 + f01 * p12 + f02 * p22
        n11 = f11 * p11 + f12 * p12
        n12 = f11 * p12 + f12 * p22
        fast._p = (n00 + f01 * n01 + f02 * n02 + q00, f11 * n01 + f12 * n02 + q01, n02 + q02,
                   f11 * n11 + f12 * n12 + q11, n12 + q12, p22 + q22)

    def update(self, dt_s: float, pressure_pa: float | None) -> StateEstimate:
        """Predict over ``dt_s`` (s) under the held thrust, then fuse ``pressure_pa`` (Pa) unless
        None or gated out."""
        self._clock_s += dt_s
        if not self._initialized:
            if pressure_pa is None:
                return self._estimate
            self._initialize(self.params.depth_from_pressure_m(pressure_pa), 0.0, 0.0)
        else:
            if dt_s > 0.0:
                self._predict(dt_s)
            if pressure_pa is not None:
                depth_m = self.params.depth_from_pressure_m(pressure_pa)
                fast = self._scalar
                if fast is not None:
                    innovation_var = fast._p[0] + fast._r
                    innovation = depth_m - fast._x[0]
                else:
                    innovation_var = self.kf.P[0, 0] + self.kf.R[0, 0]
                    innovation = depth_m - self.kf.x[0]
                self.last_nis = innovation * innovation / innovation_var
                gate = self.params.gate_sigma
                if gate > 0.0 and self.last_nis > gate * gate:
                    self.rejected_count += 1
                    self._consecutive_rejects += 1
                    self._rejected.add(self._clock_s, depth_m)
                    if self._consecutive_rejects >= self.params.gate_reset_after:
                        # Depth and rate from the rejected samples; d restarts from its prior:
                        # the model disagreed with the data for the whole streak (a stuck sensor
                        # drives d to -u/m^), so its d is suspect.
                        self._initialize(*self._rejected.fit(depth_m, self.state[1]), 0.0)
                        self._rejected.clear()
                elif fast is not None:
                    self._consecutive_rejects = 0
                    self._rejected.clear()
                    fast.update(depth_m)
                else:
                    self._consecutive_rejects = 0
                    self._rejected.clear()
                    self._z[0] = depth_m
                    self.kf.update(self._z)
        m = self.model
        z, w, d = self.state
        if self._scalar is not None:
            p00, _, _, p11, p12, p22 = self._scalar._p
        else:
            pm = self.kf.P
            p00, p11, p12, p22 = float(pm[0, 0]), float(pm[1, 1]), float(pm[1, 2]), float(pm[2, 2])
        g = 2.0 * m.drag_kg_m * abs(w) / m.mass_kg
        accel = (self.thrust_n - m.drag_kg_m * w * abs(w)) / m.mass_kg + d
        self._estimate = StateEstimate(z, w, accel, d, p00, p11, g * g * p11 - 2.0 * g * p12 + p22)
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
    consecutive drops the observer re-initializes on depth and rate fitted to the rejected samples,
    d^ = 0, as the Kalman filters do.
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
        self._started = False
        self._consecutive_rejects = 0
        self._rejected = RejectedRun()
        self._clock_s = 0.0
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

    def update(self, dt_s: float, pressure_pa: float | None) -> StateEstimate:
        """Predict over ``dt_s`` (s) under the held thrust, then correct if a sample arrived."""
        measured: float | None = None
        self._clock_s += dt_s
        kalman = self._kalman
        if kalman is not None:
            if kalman.initialized or pressure_pa is not None:
                kf = kalman.update(dt_s, pressure_pa)
                self.rejected_count = kalman.rejected_count
                if pressure_pa is not None:
                    measured = kf.depth_m
        elif pressure_pa is not None:
            params = self.params
            measured = params.depth_from_pressure_m(pressure_pa)
            if self._initialized:
                gate_m = params.gate_sigma * params.measurement_noise_m
                if gate_m > 0.0 and abs(measured - self.depth_m - dt_s * self.rate_m_s) > gate_m:
                    self.rejected_count += 1
                    self._consecutive_rejects += 1
                    self._rejected.add(self._clock_s, measured)
                    if self._consecutive_rejects >= params.gate_reset_after:
                        self._initialized = False  # a real step: start afresh on it
                        measured, self.rate_m_s = self._rejected.fit(measured, self.rate_m_s)
                        self.disturbance_m_s2 = 0.0  # suspect after a streak (a stuck sensor)
                        self._rejected.clear()
                    else:
                        measured = None
                else:
                    self._consecutive_rejects = 0
                    self._rejected.clear()
        m = self.model
        if not self._initialized:
            if measured is None:
                return self._estimate
            # First sample: at rest. A re-initialization (a real step) takes depth and rate fitted
            # to the rejected samples and d^ = 0 (RejectedRun, set above).
            rate, disturbance = (self.rate_m_s, self.disturbance_m_s2) if self._started else (0.0, 0.0)
            self._initialized = self._started = True
            self._consecutive_rejects = 0
            depth = measured
            self._since_s = 0.0
        else:
            depth, rate, disturbance = self.depth_m, self.rate_m_s, self.disturbance_m_s2  # locals: a hot path
            since = self._since_s + dt_s
            if dt_s > 0.0:  # the model's acceleration (u - c^ w^|w^|)/m^ + d^ under the held thrust
                acc = (self.thrust_n - m.drag_kg_m * rate * abs(rate)) / m.mass_kg + disturbance
                depth += dt_s * rate + 0.5 * dt_s * dt_s * acc
                rate += dt_s * acc
            if measured is not None and since > 0.0:
                l1, l2, l3 = self._gains
                innovation = measured - depth
                depth += l1 * since * innovation  # (E1)
                rate += l2 * since * innovation  # (E2)
                disturbance += l3 * since * innovation  # (E3)
                since = 0.0
            self._since_s = since
        self.depth_m, self.rate_m_s, self.disturbance_m_s2 = depth, rate, disturbance
        accel = (self.thrust_n - m.drag_kg_m * rate * abs(rate)) / m.mass_kg + disturbance
        self._estimate = StateEstimate(depth, rate, accel, disturbance)
        return self._estimate
