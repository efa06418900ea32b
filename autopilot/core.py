"""The autopilot's I/O-free depth loop: pressure sample -> estimate -> setpoint -> thrust.

The process wrapper (and the in-process simulator) call :meth:`DepthLoop.step` once per control
period with the simulated time; nothing here reads a clock.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.config import AutopilotConfig, make_controller
from autopilot.control.base import ControllerKind
from autopilot.estimator import make_estimator
from autopilot.trajectory import DepthTrajectory
from autopilot.types import ControlOutput, Reference, StateEstimate


@dataclass(frozen=True, slots=True)
class LoopStep:
    """What one control step produced."""

    time_s: float
    estimate: StateEstimate
    reference: Reference
    output: ControlOutput


class DepthLoop:
    """Estimator + trajectory + controller, stepped with injected time."""

    def __init__(self, config: AutopilotConfig, trajectory: DepthTrajectory,
                 controller: ControllerKind | None = None) -> None:
        self.config = config
        self.trajectory = trajectory
        self.estimator = make_estimator(config.estimator)
        self.controller = make_controller(config, controller)
        self._last_time_s: float | None = None

    def step(self, time_s: float, pressure_pa: float | None) -> LoopStep:
        """Fuse the sample taken at ``time_s`` (s) if any, then compute thrust for the next period."""
        dt_s = 0.0 if self._last_time_s is None else time_s - self._last_time_s
        self._last_time_s = time_s
        estimate = self.estimator.update(dt_s, pressure_pa)
        reference = self.trajectory.sample(time_s)
        output = self.controller.update(estimate, reference, dt_s)
        return LoopStep(time_s, estimate, reference, output)
