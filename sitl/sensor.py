"""Pressure (depth) sensor: ``p = p_atm + rho g z`` sampled with noise, drift, delay, faults.

Output is absolute pressure in pascals; the link converts to hPa only at the MAVLink boundary.
Depth z is positive down (m), so pressure grows with depth. The linear law is extrapolated for
z < 0 (the paper starts a run at z(0) = -1 m as an offset from the trajectory, not as a vehicle
in the air; docs/derivations.md, I6).

Noise default: sigma equal to 2 cm of water (about 201 Pa = 2.0 mbar), the level of
MS5837-30BA / Bar30-class sensors at their fast oversampling settings.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from depthpilot.config import require
from depthpilot.wire import STANDARD_ATMOSPHERE_PA, STANDARD_GRAVITY_M_S2


class FaultKind(enum.Enum):
    """Injectable sensor faults."""

    DROPOUT = "dropout"
    """No samples at all during the window (the sensor goes silent)."""
    STUCK = "stuck"
    """Samples keep coming but repeat the last good value."""
    SPIKES = "spikes"
    """Each sample has probability ``spike_probability`` of a +-``spike_pa`` outlier."""


@dataclass(frozen=True, kw_only=True, slots=True)
class SensorFault:
    """One fault active for ``start_s <= t < stop_s``."""

    kind: FaultKind
    start_s: float
    stop_s: float = math.inf
    spike_probability: float = 0.05
    spike_pa: float = 5_000.0

    def __post_init__(self) -> None:
        require(self.start_s >= 0 and self.stop_s > self.start_s, "fault window must be t0 < t1")
        require(0 <= self.spike_probability <= 1, "spike_probability must be in [0, 1]")
        require(self.spike_pa >= 0, "spike_pa must be >= 0")


@dataclass(frozen=True, kw_only=True, slots=True)
class SensorParams:
    """Pressure sensor model."""

    rate_hz: float = 100.0
    """Sample rate (Hz)."""
    noise_depth_m: float = 0.02
    """Gaussian noise sigma expressed in metres of water; 0 disables noise."""
    water_density_kg_m3: float = 1025.0
    """rho (kg/m^3): 1025 sea water, 997 fresh."""
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    atmospheric_pa: float = STANDARD_ATMOSPHERE_PA
    temperature_c: float = 15.0
    """Reported water temperature (degC), constant."""
    bias_drift_pa_sqrt_s: float = 0.0
    """Random-walk bias intensity (Pa/sqrt(s)); 0 disables."""
    delay_s: float = 0.0
    """Transport delay, rounded to whole sample periods (s)."""
    quantization_pa: float = 0.0
    """Output resolution (Pa); 0 disables (MS5837-30BA: 20 Pa at OSR 8192)."""
    seed: int = 1
    dropout_probability: float = 0.0
    """Probability that a sample is lost (independent per sample; a random packet loss, where a
    DROPOUT fault is a window of silence); 0 disables."""
    faults: tuple[SensorFault, ...] = ()

    def __post_init__(self) -> None:
        require(0 < self.rate_hz <= 10_000, "rate_hz must be in (0, 10000]")
        require(self.noise_depth_m >= 0, "noise_depth_m must be >= 0")
        require(self.water_density_kg_m3 > 0, "water_density_kg_m3 must be > 0")
        require(self.gravity_m_s2 > 0, "gravity_m_s2 must be > 0")
        require(self.atmospheric_pa > 0, "atmospheric_pa must be > 0")
        require(self.bias_drift_pa_sqrt_s >= 0, "bias_drift_pa_sqrt_s must be >= 0")
        require(0 <= self.delay_s <= 10, "delay_s must be in [0, 10]")
        require(self.quantization_pa >= 0, "quantization_pa must be >= 0")
        require(self.seed >= 0, "seed must be >= 0")
        require(0 <= self.dropout_probability < 1, "dropout_probability must be in [0, 1)")

    @property
    def pa_per_m(self) -> float:
        """Hydrostatic gradient rho g (Pa/m)."""
        return self.water_density_kg_m3 * self.gravity_m_s2

    @property
    def noise_pa(self) -> float:
        """Noise sigma in pascals."""
        return self.noise_depth_m * self.pa_per_m


@dataclass(frozen=True, slots=True)
class PressureSample:
    """One sensor reading: absolute pressure (Pa) and temperature (degC) taken at ``time_s``."""

    time_s: float
    pressure_pa: float
    temperature_c: float


class PressureSensor:
    """Samples the true depth into noisy absolute pressure; call :meth:`sample` at ``rate_hz``.

    Every random draw goes through :meth:`_normal` or :meth:`_uniform`. Without spike faults every
    draw is a standard normal, so the normals are drawn a block at a time (numpy's Generator
    gives the same sequence drawn one by one or in blocks); a spike fault or a dropout probability
    interleaves uniform draws, and then every draw is made one by one. A new kind of draw must
    clear ``_blocked``
    for the settings that need it, or the sequence changes: :meth:`_uniform` refuses to run on a
    blocked sensor.
    """

    _NORMAL_BLOCK = 1024

    def __init__(self, params: SensorParams) -> None:
        self.params = params
        self._rng = np.random.default_rng(params.seed)
        self._bias_pa = 0.0
        self._last_time_s: float | None = None
        self._last_good_pa: float | None = None
        self._pipeline: deque[tuple[float, float]] = deque()
        self._delay_samples = round(params.delay_s * params.rate_hz)
        self._pa_per_m = params.pa_per_m
        self._noise_pa = params.noise_pa
        self._blocked = (not any(f.kind is FaultKind.SPIKES for f in params.faults)
                         and params.dropout_probability == 0.0)
        self._normals: list[float] = []
        self._next_normal = 0

    def ideal_pressure_pa(self, depth_m: float) -> float:
        """Noise-free ``p_atm + rho g z`` (Pa)."""
        return self.params.atmospheric_pa + self.params.pa_per_m * depth_m

    def _active(self, kind: FaultKind, time_s: float) -> SensorFault | None:
        for fault in self.params.faults:
            if fault.kind is kind and fault.start_s <= time_s < fault.stop_s:
                return fault
        return None

    def _normal(self) -> float:
        if not self._blocked:
            return float(self._rng.standard_normal())
        i = self._next_normal
        if i >= len(self._normals):
            self._normals, i = self._rng.standard_normal(self._NORMAL_BLOCK).tolist(), 0
        self._next_normal = i + 1
        return self._normals[i]

    def _uniform(self) -> float:
        if self._blocked:
            raise RuntimeError("uniform draw on a sensor that draws its normals in blocks")
        return float(self._rng.random())

    def _measure(self, time_s: float, depth_m: float) -> tuple[float, float] | None:
        """(time, pressure) of the reading that leaves the sensor now, or None."""
        p = self.params
        if self._last_time_s is not None and p.bias_drift_pa_sqrt_s > 0.0:
            dt_s = max(0.0, time_s - self._last_time_s)
            self._bias_pa += p.bias_drift_pa_sqrt_s * math.sqrt(dt_s) * self._normal()
        self._last_time_s = time_s
        noise_pa = self._noise_pa * self._normal() if self._noise_pa > 0.0 else 0.0
        pressure_pa = p.atmospheric_pa + self._pa_per_m * depth_m + self._bias_pa + noise_pa
        faults = p.faults
        if faults:
            spikes = self._active(FaultKind.SPIKES, time_s)
            if spikes is not None and self._uniform() < spikes.spike_probability:
                pressure_pa += spikes.spike_pa if self._uniform() < 0.5 else -spikes.spike_pa
        if p.quantization_pa > 0.0:
            pressure_pa = round(pressure_pa / p.quantization_pa) * p.quantization_pa
        if faults and self._active(FaultKind.STUCK, time_s) is not None and self._last_good_pa is not None:
            pressure_pa = self._last_good_pa
        else:
            self._last_good_pa = pressure_pa
        out = (time_s, pressure_pa)
        if self._delay_samples:
            self._pipeline.append(out)
            if len(self._pipeline) <= self._delay_samples:
                return None
            out = self._pipeline.popleft()
        if faults and self._active(FaultKind.DROPOUT, time_s) is not None:
            return None
        if p.dropout_probability > 0.0 and self._uniform() < p.dropout_probability:
            return None
        return out

    def sample(self, time_s: float, depth_m: float) -> PressureSample | None:
        """Reading for true depth ``depth_m`` at ``time_s``; None while a dropout is active."""
        out = self._measure(time_s, depth_m)
        return None if out is None else PressureSample(out[0], out[1], self.params.temperature_c)

    def sample_pa(self, time_s: float, depth_m: float) -> float | None:
        """:meth:`sample`'s pressure (Pa) alone (the same reading and draws)."""
        out = self._measure(time_s, depth_m)
        return None if out is None else out[1]
