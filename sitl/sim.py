"""The simulated vehicle: plant + thruster + disturbance + pressure sensor on one integer clock.

Time advances in whole physics ticks (``physics_rate_hz``), so simulated time is exact
(``tick / physics_rate_hz``) and a run with a given seed is bit-identical whoever drives it:
the in-process runner or the SITL process.

:meth:`VehicleSim.advance` is the hot path of both (1 kHz RK4 = ten steps per 100 Hz sample). It
runs :func:`~sitl.plant.rk4_hold` over spans of constant force: m(t) and c(t) come from a
half-tick grid computed a second at a time (:func:`~sitl.plant.stage_grid`), the disturbance
once per hold interval (:meth:`~sitl.disturbance.Disturbance.segment`), and the thrust once per
call when the thruster has neither lag nor slew limit (its force is then constant over the call);
with lag or slew the thruster is stepped every tick as before.
"""

from __future__ import annotations

from depthpilot.wire import USEC_PER_S
from sitl.config import SitlConfig
from sitl.disturbance import Disturbance
from sitl.plant import HeavePlant, StageGrid, TrueState, rk4_hold, stage_grid
from sitl.sensor import PressureSample, PressureSensor
from sitl.thruster import Thruster


class VehicleSim:
    """Steps the heave channel; the thrust command is normalized in [-1, 1] (+ pushes down)."""

    def __init__(self, config: SitlConfig, *, grid_ticks: int | None = None) -> None:
        """``grid_ticks``: ticks per stage grid (default: one second's). The SITL process uses two
        samples', each built by :meth:`prepare` while the autopilot computes (sitl.app)."""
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
        # m and c on the half-tick grid, a second of ticks at a time (built for these params).
        self._grid_ticks = max(1, round(self.physics_rate_hz) if grid_ticks is None else grid_ticks)
        self._grid: StageGrid | None = None
        self._grid_params = config.plant
        self._next_grid: StageGrid | None = None
        """The grid after ``_grid``, built ahead by :meth:`prepare` (None: built when needed)."""
        # The disturbance value and the first tick it may change at.
        self._dist_n = 0.0
        self._dist_end = 0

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

    def sense_pa(self) -> float | None:
        """:meth:`sense`'s pressure (Pa) alone, without building the sample (same draws)."""
        return self.sensor.sample_pa(self.time_s, self.plant.depth_m)

    def _new_grid(self, tick: int) -> StageGrid:
        """The stage grid of the second starting at ``tick``."""
        params = self.plant.params
        grid = self._next_grid
        if grid is None or grid.first_tick != tick or params is not self._grid_params:
            grid = stage_grid(params, tick, self._grid_ticks, self.physics_rate_hz)
        self._grid, self._next_grid = grid, None
        self._grid_params = params
        return grid

    def prepare(self, ticks: int) -> None:
        """Build ahead what the next :meth:`advance` of ``ticks`` will need and does not depend
        on its command: the next stage grid, if the current one ends within those ticks.

        The SITL calls it while the autopilot computes its answer, taking the grid off the
        lockstep's critical path. The grid is the one :meth:`advance` would build itself (same
        first tick, same parameters; each grid value depends on its tick alone, whatever the
        grid's length), so results are identical with or without it, for any ``grid_ticks``.
        """
        grid = self._grid
        if (grid is not None and self._next_grid is None and self.tick + ticks > grid.end_tick - 1
                and self.plant.params is self._grid_params):
            self._next_grid = stage_grid(self._grid_params, grid.end_tick, self._grid_ticks,
                                         self.physics_rate_hz)

    def advance(self, command: float, ticks: int = 1) -> None:
        """Hold the normalized thrust ``command`` for ``ticks`` physics steps."""
        plant, dt = self.plant, self.dt_s
        tick, end = self.tick, self.tick + ticks
        if tick < end:
            tp = self.thruster.params
            # Without lag or slew the thruster's output is the same every tick: step it once,
            # and integrate whole spans of constant force.
            lagged = tp.time_constant_s > 0.0 or tp.rate_limit_n_s > 0.0
            thrust_n = self.thruster.step(dt, command)
            buoyancy_n = plant.params.net_buoyancy_n
            z, w = plant.depth_m, plant.heave_rate_m_s
            while True:
                if tick >= self._dist_end:
                    self._dist_n, self._dist_end = self.disturbance.segment(tick, self.physics_rate_hz)
                grid = self._grid
                if (grid is None or not grid.first_tick <= tick < grid.end_tick
                        or plant.params is not self._grid_params):
                    grid = self._new_grid(tick)
                i = tick - grid.first_tick
                span = 1 if lagged else min(end, self._dist_end, grid.end_tick) - tick
                force_n = thrust_n - self._dist_n - buoyancy_n  # as HeavePlant.step forms it
                z, w = rk4_hold(z, w, force_n, grid.mass_kg[2 * i], grid.drag_kg_m[2 * i],
                                grid.stages[i:i + span], dt)
                tick += span
                if tick >= end:
                    break
                if lagged:
                    thrust_n = self.thruster.step(dt, command)
            m2, c2 = grid.mass_kg[2 * (i + span)], grid.drag_kg_m[2 * (i + span)]
            plant.depth_m, plant.heave_rate_m_s = z, w
            # Acceleration at the end of the step under the same inputs (ground truth for logs).
            plant.heave_accel_m_s2 = (force_n - c2 * w * abs(w)) / m2
            self.last_disturbance_n = self._dist_n
            self.tick = tick
        plant.time_s = tick / self.physics_rate_hz

    def truth(self) -> TrueState:
        """Ground truth now."""
        return self.plant.truth()
