"""Benchmarks of the I/O-free core (a command, not a test): step cost and in-process speed."""

from __future__ import annotations

import dataclasses
import statistics
import time
from typing import Any

import numpy as np

from autopilot.config import AutopilotConfig
from autopilot.registry import ControllerKind, EstimatorKind, make_controller, make_estimator
from autopilot.trajectory import paper_reference
from depthpilot.config import evolve
from lab.paper import SCENARIOS, load_preset, run_scenario


def _step_cost_us(kind: ControllerKind, estimator: EstimatorKind, steps: int) -> dict[str, float]:
    config = AutopilotConfig()
    est = make_estimator(evolve(config.estimator, kind=estimator), config.model)
    ctrl = make_controller(kind, config)
    rng = np.random.default_rng(0)
    params = config.estimator
    pa_per_m = params.water_density_kg_m3 * params.gravity_m_s2
    pressures = params.atmospheric_pa + pa_per_m * (0.5 + 0.02 * rng.standard_normal(steps))
    refs = [paper_reference(0.01 * i) for i in range(steps)]
    samples = []
    for rep in range(5):
        t0 = time.perf_counter_ns()
        for i in range(steps):
            e = est.update(0.01, float(pressures[i]))
            ctrl.update(0.01, e, refs[i])
        samples.append((time.perf_counter_ns() - t0) / steps / 1000.0)
        del rep
    return {"median_us": statistics.median(samples), "min_us": min(samples)}


def run_core_bench(steps: int = 20_000) -> dict[str, Any]:
    """Step cost (us) per estimator + controller pair and in-process RTF for the paper mission."""
    result: dict[str, Any] = {"step_us": {}}
    for est in EstimatorKind:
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


def run_adaptation_soak(duration_s: float) -> dict[str, Any]:
    """theta_1, theta_2 after ``duration_s`` of noisy ASMC flight, paper law vs robust law.

    Scenario fig8 (2 cm noise, Kalman filter) with the disturbance on for the whole run.
    """
    import math

    from autopilot.control.asmc import AdaptationMode
    from autopilot.supervisor import Mission
    from lab.inprocess import run_inprocess
    from lab.paper import scenario_configs
    from sitl.disturbance import DisturbanceParams

    preset = load_preset("paper")
    scenario = next(s for s in SCENARIOS if s.name == "fig8")
    sitl, ap = scenario_configs(preset, scenario)
    sitl = dataclasses.replace(sitl, disturbance=DisturbanceParams(start_s=0.0, stop_s=math.inf))
    result: dict[str, Any] = {"duration_s": duration_s}
    for mode in AdaptationMode:
        cfg = evolve(ap, asmc=dataclasses.replace(ap.asmc, adaptation=mode))
        t0 = time.perf_counter()
        rec = run_inprocess(sitl, cfg, Mission.paper(duration_s), duration_s)
        n = rec.time_s.size
        result[mode.value] = {
            "theta_1_at_quarters": [round(float(rec.internals["theta1"][max(0, n * q // 4 - 1)]), 4)
                                    for q in (1, 2, 3, 4)],
            "theta_2_at_quarters": [round(float(rec.internals["theta2"][max(0, n * q // 4 - 1)]), 4)
                                    for q in (1, 2, 3, 4)],
            "rmse_m": round(float(np.sqrt(np.mean(np.square(rec.error_m)))), 4),
            "wall_s": round(time.perf_counter() - t0, 1),
        }
    return result


def run_stack_bench(duration_s: float = 60.0, realtime_s: float = 10.0,
                    preset: str = "paper") -> dict[str, Any]:
    """The headline benchmark: SITL + autopilot processes, paper trajectory, lockstep.

    One run as fast as possible (``rtf``, step latency HIL_SENSOR sent -> HIL_ACTUATOR_CONTROLS
    received, measured in the simulator) and one at ``--speed 1`` for ``realtime_s`` seconds
    (pacing jitter: actual minus scheduled send time of each HIL_SENSOR).
    """
    from lab.stack import Stack, StackConfig

    fly = ("--preset", preset, "--arm", "--mode", "auto", "--mission", "paper",
           "--mission-duration", str(duration_s))
    result: dict[str, Any] = {}
    for speed, seconds in ((0.0, duration_s), (1.0, realtime_s)):
        cfg = StackConfig(sitl_args=("--preset", preset, "--speed", str(speed), "--duration", str(seconds),
                                     "--noise", "0.02", "--initial-depth", "-1"),
                          autopilot_args=fly)
        with Stack(cfg) as stack:
            stack.start()
            summary = stack.wait_sitl(timeout_s=seconds * 10 + 60)
        if speed == 0.0:
            result.update({
                "rtf": round(summary["rtf"], 1),
                "step_latency_us_p50": round(summary["step_latency_us_p50"], 1),
                "step_latency_us_p99": round(summary["step_latency_us_p99"], 1),
                "preset": preset,
                "control_rate_hz": load_preset(preset).autopilot.control_rate_hz,
                "physics_rate_hz": summary["physics_rate_hz"],
                "sim_s": summary["sim_s"],
                "wall_s": round(summary["wall_s"], 3),
                "actuator_timeouts": summary["actuator_timeouts"],
            })
        else:
            result.update({
                "realtime_rtf": round(summary["rtf"], 4),
                "jitter_us_p50": round(summary["jitter_us_p50"], 1),
                "jitter_us_p99": round(summary["jitter_us_p99"], 1),
                "realtime_step_latency_us_p99": round(summary["step_latency_us_p99"], 1),
            })
    return result
