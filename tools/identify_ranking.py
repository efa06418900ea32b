"""Does a campaign on the identified vehicle rank the controllers as one on the true vehicle?

    python -m tools.identify_ranking --out DIR [--seed 3] [--runs 32] [--workers 2]

Draws a BlueROV2 around the shipped one (tools/identify_validate.py's ``draw``), writes it as a
vehicle file (the truth), flies the excitation plan with it in process, identifies it from the
tlog (output error) into DIR/identified.toml, then runs the same campaign (every controller of
the bluerov2 preset on campaigns/bluerov2-mission.toml, sensor noise and a current as factors,
paired seeds) once on each file, through ``depthpilot-ground campaign``, the autopilot's model
being the identified file in both (what a user flies: no autopilot knows the true thrust gain).
Prints each arm's median RMSE on both, the two rankings and Kendall's tau between them (scipy),
and writes DIR/ranking.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ARMS = ("smc", "asmc", "sta", "pid", "ardusub")


def vehicle_file(vehicle: object) -> str:
    """A drawn vehicle as a vehicle file's text."""
    from depthpilot.vehicle import VehicleSpec

    assert isinstance(vehicle, VehicleSpec)
    h, t, s = vehicle.hull, vehicle.thrusters, vehicle.sensor
    return "\n".join(
        [
            "# A vehicle drawn by tools/identify_ranking.py (the hidden truth).",
            "[vehicle]",
            f'name = "{vehicle.name}"',
            "[vehicle.hull]",
            f"mass_kg = {h.mass_kg!r}",
            f"added_mass_kg = {h.added_mass_kg!r}",
            f"linear_damping_kg_s = {h.linear_damping_kg_s!r}",
            f"quadratic_damping_kg_m = {h.quadratic_damping_kg_m!r}",
            f"net_buoyancy_n = {h.net_buoyancy_n!r}",
            f"height_m = {h.height_m!r}",
            "[vehicle.thrusters]",
            f'kind = "{t.kind.value}"',
            f'table = "{t.table}"',
            f"count = {t.count}",
            f"supply_v = {t.supply_v!r}",
            f"deadband_us = {t.deadband_us!r}",
            f"time_constant_s = {t.time_constant_s!r}",
            f"gain_down = {t.gain_down!r}",
            f"gain_up = {t.gain_up!r}",
            "[vehicle.sensor]",
            f'kind = "{s.kind.value}"',
            f"osr = {s.osr}",
            f"rate_hz = {s.rate_hz!r}",
            f"noise_depth_m = {s.noise_depth_m!r}",
            f"delay_s = {s.delay_s!r}",
            "",
        ]
    )


def spec(vehicle_path: Path, model_path: Path, runs: int, mission: Path) -> str:
    lines = [
        "[campaign]",
        f"runs = {runs}",
        "seed = 23",
        'sampler = "sobol"',
        "duration_s = 130",
        f'mission = "{mission}"',
        "transient_s = 10",
        "convergence_band_m = 0.05",
        "convergence_window_s = 5",
        "",
    ]
    for arm in ARMS:
        lines += [
            "[[arm]]",
            f'name = "{arm}"',
            'preset = "bluerov2"',
            f'controller = "{arm}"',
            f'vehicle = "{vehicle_path}"',
            f'model_vehicle = "{model_path}"',
            "",
        ]
    lines += [
        "[factors]",
        "noise_m = [0.0, 0.02]",
        "current_sigma_n = [0.0, 2.0]",
        "buoyancy_offset_n = [-1.0, 1.0]",
        "",
    ]
    return "\n".join(lines)


def main() -> int:
    from scipy.stats import kendalltau

    from depthpilot.vehicle import load_vehicle
    from harness.inprocess import run_inprocess
    from harness.tlog_sink import TlogSink
    from identify.cli import read_series
    from identify.core import Options, base_start, identify
    from identify.plan import duration_s, mission_toml, plan, top_speed_m_s
    from identify.vehicle_file import vehicle_toml
    from tools.identify_validate import _mission, _preset, draw

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--runs", type=int, default=32)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    truth_vehicle, _ = draw("bluerov2", args.seed)
    (out / "truth.toml").write_text(vehicle_file(truth_vehicle))
    base = load_vehicle("bluerov2")
    legs = plan(base)
    pre = _preset("bluerov2", truth_vehicle, 0.0, top_speed_m_s(base))
    with tempfile.TemporaryDirectory() as tmp:
        tlog = Path(tmp) / "plan.tlog"
        sink = TlogSink(tlog, pre.autopilot.control_rate_hz)
        run_inprocess(
            pre.sitl,
            pre.autopilot,
            _mission(mission_toml(legs, base, max_depth_m=10.0)),
            duration_s(legs),
            on_step=sink,
        )
        sink.close()
        series = read_series([str(tlog)], sysid=None, water_density_kg_m3=1025.0, servos=(5, 6))
        result = identify(
            series,
            base.thrusters.thrust_map(),
            base_start(base, 1025.0),
            Options(min_depth_m=0.508),
            noise_hint_m=0.0054,
            anchor="down=1",
        )
    (out / "identified.toml").write_text(
        vehicle_toml(base, result, water_density_kg_m3=1025.0, name="identified", date="-")
    )
    mission = Path(__file__).resolve().parent.parent / "campaigns" / "bluerov2-mission.toml"
    medians: dict[str, dict[str, float]] = {}
    for which in ("truth", "identified"):
        spec_path = out / f"{which}-campaign.toml"
        # Both with the autopilot's model from the identified file (what a user flies: no autopilot
        # knows the true thrust gain); flown on the truth, and on the identified vehicle.
        spec_path.write_text(
            spec((out / f"{which}.toml").resolve(), (out / "identified.toml").resolve(), args.runs, mission)
        )
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "ground",
                "campaign",
                str(spec_path),
                "--out",
                str(out / which),
                "--workers",
                str(args.workers),
                "--no-plots",
                "--no-progress",
            ],
            capture_output=True,
            text=True,
            check=False,
        )
        if done.returncode != 0:
            print(done.stdout, done.stderr, file=sys.stderr)
            return 1
        import pyarrow.parquet as pq

        table = pq.read_table(out / which / "runs.parquet").to_pydict()
        arms, rmse = np.asarray(table["arm"]), np.asarray(table["rmse_m"], dtype=float)
        medians[which] = {a: float(np.nanmedian(rmse[arms == a])) for a in ARMS}
    rank = {w: sorted(ARMS, key=lambda a: medians[w][a]) for w in medians}
    tau = kendalltau([medians["truth"][a] for a in ARMS], [medians["identified"][a] for a in ARMS])
    summary = {
        "seed": args.seed,
        "runs": args.runs,
        "median_rmse_m": medians,
        "ranking": rank,
        "kendall_tau": float(tau.statistic),
        "same_order": rank["truth"] == rank["identified"],
    }
    (out / "ranking.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
