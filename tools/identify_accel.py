"""The plan's trajectory acceleration and the mass's interval (docs/identification.md, "Fly the plan").

    python -m tools.identify_accel      # ~1.5 min

The shipped BlueROV2 flies the excitation plan in calm water, in process, at TRAJ_ACC 0.1 m/s^2
(the presets') and 0.5 m/s^2 (the plan's); prints each fit's effective mass, linear damping and
latency with their standard errors.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path


def main() -> int:
    from depthpilot.vehicle import load_vehicle
    from harness.inprocess import run_inprocess
    from harness.tlog_sink import TlogSink
    from identify.cli import read_series
    from identify.core import Options, base_start, identify
    from identify.plan import duration_s, mission_toml, plan, top_speed_m_s
    from tools.identify_validate import _mission, _preset

    base = load_vehicle("bluerov2")
    legs = plan(base)
    for acc in (0.1, 0.5):
        pre = _preset("bluerov2", base, 0.0, top_speed_m_s(base))
        traj = dataclasses.replace(pre.autopilot.trajectory, max_accel_m_s2=acc)
        pre = dataclasses.replace(pre, autopilot=dataclasses.replace(pre.autopilot, trajectory=traj))
        with tempfile.TemporaryDirectory() as tmp:
            tlog = Path(tmp) / "plan.tlog"
            sink = TlogSink(tlog, pre.autopilot.control_rate_hz)
            run_inprocess(pre.sitl, pre.autopilot, _mission(mission_toml(legs, base, max_depth_m=10.0)),
                          duration_s(legs), on_step=sink)
            sink.close()
            series = read_series([str(tlog)], sysid=None, water_density_kg_m3=1025.0, servos=(5, 6))
            r = identify(series, base.thrusters.thrust_map(), base_start(base, 1025.0),
                         Options(min_depth_m=0.508), noise_hint_m=0.0054, anchor="down=1")
        shown = ", ".join(f"{k} {r.estimates[k].value:.4g} +- {r.estimates[k].se:.2g}"
                          for k in ("mass_kg", "linear_damping_kg_s", "latency_s"))
        print(f"TRAJ_ACC {acc:g}: {shown}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
