"""The README's main job: `depthpilot-ground demo` end to end, and its cleanup on Ctrl-C."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from depthpilot.wire import Mode
from ground.logread import read_flight
from ground.tlog_reader import read_tlog


def _children_of(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True,
                         check=False).stdout
    return [int(x) for x in out.split()]


def _alive(pids: list[int]) -> list[int]:
    alive = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split()[2]
        except OSError:
            continue
        if state != "Z":
            alive.append(pid)
    return alive


@pytest.mark.parametrize("controller", ["asmc", "sta"])
def test_demo_flies_logs_and_analyses(tmp_path: Path, controller: str) -> None:
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "ground", "demo", "--out", str(out),
                           "--controller", controller],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "mission complete" in proc.stdout and "frames_lost" in proc.stdout
    assert (out / "demo.png").stat().st_size > 20_000
    log = read_tlog(out / "demo.tlog")
    assert log.lost_frames == 0 and log.bad_crc == 0  # every frame the vehicle sent is in the log
    flight = read_flight(out / "demo.tlog")
    assert set(flight.internals) == {controller}  # the log says which controller flew
    auto = flight.ctrl["mode"] == Mode.AUTO.value
    err = flight.truth["depth_m"][auto] - flight.ctrl["depth_ref_m"][auto]
    assert auto.sum() > 5000  # > 100 s of AUTO at 50 Hz
    assert float((err**2).mean() ** 0.5) < 0.02
    assert abs(float(flight.truth["depth_m"][auto].max()) - 5.0) < 0.05  # the deepest waypoint


def test_demo_ctrl_c_leaves_no_process(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "ground", "demo", "--out", str(tmp_path / "d")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: list[int] = []
    deadline = time.monotonic() + 60
    assert proc.stdout is not None
    for line in proc.stdout:  # wait until the flight is under way, then interrupt
        seen = sorted(set(seen) | set(_children_of(proc.pid)))
        if "mission started" in line or time.monotonic() > deadline:
            break
    children = _children_of(proc.pid)
    assert len(children) >= 2  # SITL and autopilot
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert _alive(children + seen) == []
