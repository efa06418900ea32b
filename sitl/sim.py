"""The simulated vehicle: plant + thruster + disturbance + pressure sensor on one integer clock.

Time advances in whole physics ticks (``physics_rate_hz``), so simulated time is exact
(``tick / physics_rate_hz``) and a run with a given seed is bit-identical whoever drives it:
the in-process runner or the SITL process.
"""

from __future__ import annotations

from depthpilot.wire import USEC_PER_S
from sitl.config import SitlConfig
from sitl.disturbance import Disturbance
from sitl.plant import HeavePlant, TrueState
from sitl.sensor import PressureSample, PressureSensor
from sitl.thruster import Thruster


class VehicleSim:
    """Steps the heave channel; the thrust command is normalized in [-1, 1] (+ pushes down)."""

    def __init__(self, config: SitlConfig) -> None:
        self.config = config
        self.plant = HeavePlant(config.plant, depth_m=config.initial_depth_m,
                                heave_rate_m_s=config.initial_heave_rate_m_s)
        self.thruster = Thruster(config.thruster)
        self.disturbance = Disturbance(config.disturbance)
        self.sensor = PressureSensor(config.sensor)
        self.tick = 0
        self.physics_rate_hz = config.plant.physics_rate_hz
        self.dt_s = 1.0 / self.physics_rate_hz
        self.ticks_per_sample = round(self.physics_rate_hz / config.sensor.rate_hz)
        self.last_disturbance_n = 0.0

    @property
    def time_s(self) -> float:
        """Simulated time (s)."""
        return self.tick / self.physics_rate_hz

    @property
    def time_usec(self) -> int:
        """Simulated time (us), as MAVLink carries it."""
        return self.tick * USEC_PER_S // round(self.physics_rate_hz)

    def sample_due(self) -> bool:
        """Whether a sensor sample is due at the current tick."""
        return self.tick % self.ticks_per_sample == 0

    def sense(self) -> PressureSample | None:
        """Take the sensor reading at the current time (None during dropout or delay fill)."""
        return self.sensor.sample(self.time_s, self.plant.depth_m)

    def advance(self, command: float, ticks: int = 1) -> None:
        """Hold the normalized thrust ``command`` for ``ticks`` physics steps."""
        plant, thruster, dist, dt = self.plant, self.thruster, self.disturbance, self.dt_s
        for _ in range(ticks):
            t = self.tick / self.physics_rate_hz
            d = dist.force_n(t)
            thrust_n = thruster.step(dt, command)
            plant.time_s = t
            plant.step(dt, thrust_n, d)
            self.tick += 1
            self.last_disturbance_n = d
        plant.time_s = self.time_s

    def truth(self) -> TrueState:
        """Ground truth now."""
        return self.plant.truth()
