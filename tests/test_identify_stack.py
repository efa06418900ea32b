"""The excitation plan flown through the real processes (``sim``, the ground CLI over Zenoh, the
recorder), then identified from the recorded tlog: the shipped BlueROV2 comes back.

The bluerov2 preset's SITL adds its 1 N random force from 15 to 35 s: a process disturbance the
model lacks, so output error is a few per cent off (docs/identification.md); the tolerances say so.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from depthpilot.vehicle import load_vehicle
from tools.identify_flight import fly_plan


@pytest.mark.timeout(300)
def test_the_plan_flown_through_the_processes_identifies_the_bluerov2(tmp_path: Path) -> None:
    tlog = fly_plan(tmp_path, "bluerov2", speed=6.0)
    out = tmp_path / "identified.toml"
    done = subprocess.run([sys.executable, "-m", "ground", "identify", str(tlog), "--vehicle", "bluerov2",
                           "--out", str(out), "--json"], capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    est = json.loads(done.stdout)["results"][0]["estimates"]
    v = load_vehicle("bluerov2")
    h = v.hull
    assert est["mass_kg"]["value"] == pytest.approx(h.mass_kg + h.added_mass_kg, rel=0.05)
    assert est["linear_damping_kg_s"]["value"] == pytest.approx(h.linear_damping_kg_s, rel=0.08)
    assert est["quadratic_damping_kg_m"]["value"] == pytest.approx(h.quadratic_damping_kg_m, rel=0.08)
    assert est["net_buoyancy_n"]["value"] == pytest.approx(h.net_buoyancy_in(1025.0), abs=0.1)
    assert est["gain_up"]["value"] == pytest.approx(1.0, abs=0.03)
    ident = load_vehicle(out)
    assert ident.thrusters.table == "t200-2019" and ident.thrusters.count == 2
    # The file flies: the demo mission through SITL, autopilot and ground on the identified vehicle.
    demo = subprocess.run([sys.executable, "-m", "ground", "demo", "--vehicle", str(out), "--out",
                           str(tmp_path / "demo")], capture_output=True, text=True, timeout=240)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    assert (tmp_path / "demo" / "demo.tlog").stat().st_size > 0
