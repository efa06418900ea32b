"""Benchmarks of the I/O-free core (a command, not a test): step cost and in-process speed."""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from autopilot.config import AutopilotConfig, make_controller
from autopilot.control.base import ControllerKind
from autopilot.estimator import EstimatorKind, EstimatorParams, make_estimator
from autopilot.trajectory import paper_reference
from ground.paper import SCENARIOS, load_preset, run_scenario


def _step_cost_us(kind: ControllerKind, estimator: EstimatorKind, steps: int) -> dict[str, float]:
    config = AutopilotConfig()
    est = make_estimator(EstimatorParams(kind=estimator))
    ctrl = make_controller(config, kind)
    rng = np.random.default_rng(0)
    pressures = 101_325.0 + 10_052.0 * (0.5 + 0.02 * rng.standard_normal(steps))
    refs = [paper_reference(0.01 * i) for i in range(steps)]
    samples = []
    for rep in range(5):
        t0 = time.perf_counter_ns()
        for i in range(steps):
            e = est.update(0.01, float(pressures[i]))
            ctrl.update(e, refs[i], 0.01)
        samples.append((time.perf_counter_ns() - t0) / steps / 1000.0)
        del rep
    return {"median_us": statistics.median(samples), "min_us": min(samples)}


def run_core_bench(steps: int = 20_000) -> dict[str, Any]:
    """Step cost (us) per estimator + controller pair and in-process RTF for the paper mission."""
    result: dict[str, Any] = {"step_us": {}}
    for est in (EstimatorKind.KALMAN, EstimatorKind.NONE):
        for kind in ControllerKind:
            cost = _step_cost_us(kind, est, steps)
            result["step_us"][f"{est.value}+{kind.value}"] = round(cost["median_us"], 2)
    preset = load_preset("paper")
    scenario = next(s for s in SCENARIOS if s.name == "fig10")
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        run_scenario(preset, scenario)
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    result["inprocess_rtf"] = round(preset.scenarios.duration_s / wall, 1)
    result["inprocess_wall_s"] = round(wall, 3)
    result["physics_rate_hz"] = preset.sitl.plant.physics_rate_hz
    result["control_rate_hz"] = preset.autopilot.control_rate_hz
    return result
