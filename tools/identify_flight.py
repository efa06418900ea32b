"""The excitation plan flown through the real processes, as a user would, then identified.

    python -m tools.identify_flight --out DIR [--vehicle bluerov2] [--speed 4]

``depthpilot-ground sim`` (SITL, autopilot, Zenoh router; free ports, a run directory in DIR),
then the ground CLI: ``identify plan``, ``param set`` TLM_FAST_HZ / TRAJ_ACC / TRAJ_VZ_DN /
TRAJ_VZ_UP as the plan's header says, ``mission upload``, ``log``, ``arm``, ``mission start``;
when the log ends, Ctrl-C to the sim, and ``identify DIR/flight.tlog --vehicle BASE --out
DIR/identified.toml --plot DIR/plots --json``. docs/identification.md shows a run of it.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
from pathlib import Path

from harness.stack import LineReader, free_tcp_port, free_udp_port, stop_process


def _ground(port: int, *args: str, timeout_s: float = 60.0) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "ground", *args, "--connect", f"tcp/127.0.0.1:{port}"],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"ground {' '.join(args)}: {done.stdout}{done.stderr}")
    return done.stdout


def fly_plan(out: Path, vehicle: str = "bluerov2", speed: float = 4.0, sysid: int = 1) -> Path:
    """Fly ``identify plan``'s mission for ``vehicle`` through the processes; the tlog's path."""
    from depthpilot.vehicle import load_vehicle
    from identify.plan import PLAN_ACCEL_M_S2, duration_s, plan, top_speed_m_s

    out.mkdir(parents=True, exist_ok=True)
    mission = out / "plan.toml"
    subprocess.run(
        [sys.executable, "-m", "ground", "identify", "plan", "--vehicle", vehicle, "--out", str(mission)],
        check=True,
        capture_output=True,
        text=True,
        timeout=60,
    )
    base = load_vehicle(vehicle)
    legs, top = plan(base), top_speed_m_s(base)
    zenoh, sim_port = free_tcp_port(), free_udp_port()
    cmd = [
        sys.executable,
        "-m",
        "ground",
        "sim",
        "--vehicles",
        "1",
        "--vehicle",
        vehicle,
        "--run-dir",
        str(out / "run"),
        "--zenoh-port",
        str(zenoh),
        "--sim-port",
        str(sim_port),
        "--speed",
        str(speed),
    ]
    sim = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True
    )
    assert sim.stdout is not None
    lines = LineReader(sim.stdout, "sim")
    logger = None
    tlog = out / "flight.tlog"
    try:
        if lines.wait_for("vehicle up", 120) is None:
            raise RuntimeError(f"sim did not come up:\n{lines.text()}")
        for name, value in (
            ("TLM_FAST_HZ", 100.0),
            ("TRAJ_ACC", PLAN_ACCEL_M_S2),
            ("TRAJ_VZ_DN", top),
            ("TRAJ_VZ_UP", top),
        ):
            _ground(zenoh, "param", "set", name, f"{value:g}", "--sysid", str(sysid))
        _ground(zenoh, "mission", "upload", str(mission), "--sysid", str(sysid))
        wall_s = duration_s(legs) / speed + 5.0
        logger = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "ground",
                "log",
                "--connect",
                f"tcp/127.0.0.1:{zenoh}",
                "--sysid",
                str(sysid),
                str(tlog),
                "--duration",
                f"{wall_s:.1f}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        _ground(zenoh, "arm", "--sysid", str(sysid))
        _ground(zenoh, "mission", "start", "--sysid", str(sysid))
        if logger.wait(timeout=wall_s + 60) != 0:
            raise RuntimeError(f"log failed: {logger.stderr.read() if logger.stderr else ''}")
    finally:
        if logger is not None:
            stop_process(logger)
        if sim.poll() is None:
            os.kill(sim.pid, signal.SIGINT)
        try:
            sim.wait(timeout=60)
        except subprocess.TimeoutExpired:
            stop_process(sim, kill=True, group=True)
    return tlog


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--vehicle", default="bluerov2")
    ap.add_argument("--speed", type=float, default=4.0)
    args = ap.parse_args()
    tlog = fly_plan(args.out, args.vehicle, args.speed)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "ground",
            "identify",
            str(tlog),
            "--vehicle",
            args.vehicle,
            "--out",
            str(args.out / "identified.toml"),
            "--plot",
            str(args.out / "plots"),
            "--method",
            "both",
        ],
        text=True,
        check=False,
    )
    return done.returncode


if __name__ == "__main__":
    raise SystemExit(main())
