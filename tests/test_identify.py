"""``depthpilot-ground identify``: the model against the simulator, a hidden-truth flight identified
from its tlog alone, refusals, restarts and several vehicles in one log, spikes and dropouts,
ArduSub logs (a real one, and ours converted), the plan, and the vehicle file it writes."""

from __future__ import annotations

import dataclasses
import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from depthpilot.thrusters import CurveThrust, LinearThrust, ScaledThrust, load_table
from depthpilot.vehicle import VEHICLES, load_vehicle
from identify import model, plan
from identify.cli import read_series
from identify.core import Options, base_start, identify
from tools.identify_validate import _mission, _preset, draw

pytestmark = pytest.mark.timeout(300)
DATA = Path(__file__).parent / "data" / "ardusub"


def _fly(
    tmp: Path,
    vehicle,
    *,
    family: str = "bluerov2",
    sysid: int = 1,
    sensor: dict | None = None,
    mission_text: str | None = None,
    duration_s: float | None = None,
    initial_depth_m: float = 0.0,
) -> Path:
    from harness.inprocess import run_inprocess
    from harness.tlog_sink import TlogSink

    base = load_vehicle(family)
    legs = plan.plan(base)
    pre = _preset(family, vehicle, 0.0, plan.top_speed_m_s(base))
    sitl = dataclasses.replace(pre.sitl, initial_depth_m=initial_depth_m)
    if sensor:
        sitl = dataclasses.replace(sitl, sensor=dataclasses.replace(sitl.sensor, **sensor))
    path = tmp / f"flight-{sysid}.tlog"
    sink = TlogSink(path, pre.autopilot.control_rate_hz, sysid=sysid)
    text = mission_text or plan.mission_toml(legs, base, max_depth_m=10.0)
    run_inprocess(sitl, pre.autopilot, _mission(text), duration_s or plan.duration_s(legs), on_step=sink)
    sink.close()
    return path


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, float], object]:
    """The excitation plan flown by a BlueROV2 drawn around the shipped one (seed 3)."""
    vehicle, truth = draw("bluerov2", 3)
    return _fly(tmp_path_factory.mktemp("ident"), vehicle), truth, vehicle


def _identify(paths: list[Path], method: str = "output-error", sysid: int | None = None):
    base = load_vehicle("bluerov2")
    series = read_series([str(p) for p in paths], sysid=sysid, water_density_kg_m3=1025.0, servos=(5, 6))
    return identify(
        series,
        base.thrusters.thrust_map(),
        base_start(base, 1025.0),
        Options(min_depth_m=0.508, method=method),
        noise_hint_m=0.0054,
        anchor="down=1",
    )


def test_scaled_thrust_is_the_curve_times_its_gains() -> None:
    curve = CurveThrust(load_table("t200-2019"), 14.8, count=2)
    s = ScaledThrust(curve, 1.1, 0.9)
    for u in (-0.8, -0.3, 0.05, 0.4, 1.0):
        f = curve.thrust_n(u)
        assert s.thrust_n(u) == pytest.approx(f * (1.1 if f > 0 else 0.9), rel=1e-15)
        if f != 0.0:
            assert s.thrust_n(s.command_for(s.thrust_n(u))) == pytest.approx(s.thrust_n(u), rel=1e-9)
    assert s.max_down_n == curve.max_down_n * 1.1 and s.max_up_n == curve.max_up_n * 0.9
    assert ScaledThrust(LinearThrust(100.0), 2.0, 0.5).thrust_n(-1.0) == -50.0


@pytest.mark.parametrize(("tau_s", "tolerance_m"), [(0.0, 1e-7), (None, 4e-4)])
def test_identification_model_matches_the_simulator(tau_s: float | None, tolerance_m: float) -> None:
    """The fit's model (RK4 over the 10 ms command intervals, the lag's exact solution) against the
    simulator's 1 kHz RK4 (sitl.sim.VehicleSim) on a submerged BlueROV2 under random commands:
    equal to 0.1 um without lag; with the drawn lag (69 ms) within 0.4 mm over 30 s, the simulator
    holding the lagged force over each 1 ms tick (half a tick ahead of the continuous lag)."""
    from sitl.config import sitl_config_from_toml
    from sitl.sim import VehicleSim

    vehicle, truth = draw("bluerov2", 5)
    if tau_s is not None:
        vehicle = dataclasses.replace(
            vehicle, thrusters=dataclasses.replace(vehicle.thrusters, time_constant_s=tau_s)
        )
        truth["time_constant_s"] = tau_s
    vehicle = dataclasses.replace(vehicle, hull=dataclasses.replace(vehicle.hull, height_m=0.0))
    cfg = sitl_config_from_toml(
        {"sitl": {"initial_depth_m": 3.0, "disturbance": {"amplitude_n": 0.0}}}, vehicle
    )
    sim = VehicleSim(cfg)
    rng = np.random.default_rng(1)
    commands = np.repeat(rng.uniform(-0.5, 0.5, 60), 50)
    commands[:50] = 0.0  # the simulator's thrusters start at rest, the model's settled on the first command
    zs = [sim.plant.depth_m]
    for u in commands:
        sim.advance(float(u), 10)
        zs.append(sim.plant.depth_m)
    base = load_vehicle("bluerov2")
    f = np.array([base.thrusters.thrust_map().thrust_n(float(u)) for u in commands])
    grid = np.arange(commands.size + 1) * 0.01
    seg = model.Segment("sim", grid, np.maximum(f, 0), np.minimum(f, 0), commands, grid, np.asarray(zs))
    theta = [truth[p] for p in model.PARAMS]
    theta[model.PARAMS.index("delay_s")] = 0.0
    # The truth is in the down gain's unit: the simulator's thrust = gain_down x curve.
    predicted = model.predict(theta, seg, 3.0, 0.0)
    assert np.max(np.abs(predicted - np.asarray(zs))) < tolerance_m
    assert np.ptp(zs) > 0.5


@pytest.fixture(scope="module")
def identified(flight, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """``identify --method both --json`` on the flight: the vehicle file and the JSON."""
    import json

    path = flight[0]
    out = tmp_path_factory.mktemp("identified") / "ident.toml"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "ground",
            "identify",
            str(path),
            "--vehicle",
            "bluerov2",
            "--out",
            str(out),
            "--json",
            "--method",
            "both",
        ],
        capture_output=True,
        text=True,
        timeout=280,
    )
    assert run.returncode == 0, run.stderr
    return out, json.loads(run.stdout)


def test_a_hidden_vehicle_is_identified_from_its_tlog_alone(flight, identified) -> None:
    """Output error recovers every physical parameter of the drawn vehicle inside its 95 % interval
    and within 2 % (the truth in the down-thrust unit); equation error gets drag, buoyancy and the
    asymmetry within 10 %, and a biased mass (its regressor is the smoothed acceleration)."""
    _, truth, _ = flight
    oe, ee = ({k: v for k, v in r["estimates"].items()} for r in identified[1]["results"])
    for name in ("mass_kg", "linear_damping_kg_s", "quadratic_damping_kg_m", "net_buoyancy_n", "gain_up"):
        e = oe[name]
        assert e["low"] <= truth[name] <= e["high"], (name, e, truth[name])
        assert e["value"] == pytest.approx(truth[name], rel=0.02), name
    assert oe["noise_m"]["value"] == pytest.approx(truth["noise_m"], rel=0.05)
    assert identified[1]["results"][0]["outliers"] == 0
    for name in ("linear_damping_kg_s", "quadratic_damping_kg_m", "net_buoyancy_n", "gain_up"):
        assert ee[name]["value"] == pytest.approx(truth[name], rel=0.1), name
    assert ee["mass_kg"]["value"] < 0.8 * truth["mass_kg"]


def test_the_cli_writes_a_vehicle_file_that_flies_like_the_truth(flight, identified) -> None:
    """identify --out FILE writes a vehicle file; flown on a held-out mission (the demo), with the
    autopilot's model from the file in both, it follows the true vehicle within 3 mm RMS."""
    from importlib import resources

    from harness.inprocess import run_inprocess

    path, _, vehicle = flight
    out = identified[0]
    ident = load_vehicle(out)
    assert "identified" in out.read_text() and str(path) in out.read_text()
    demo = _mission((resources.files("depthpilot") / "presets" / "demo-mission.toml").read_text())
    depth = []
    for v in (vehicle, ident):
        p = _preset("bluerov2", v, 0.0, None, model_vehicle=ident)  # the autopilot flies the file's model
        depth.append(run_inprocess(p.sitl, p.autopilot, demo, 60.0).depth_true_m)
    assert float(np.sqrt(np.mean((depth[0] - depth[1]) ** 2))) < 0.003


def test_a_hold_at_one_depth_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    vehicle, _ = draw("bluerov2", 4)
    text = '[mission]\n[[mission.item]]\nkind = "waypoint"\ndepth_m = 2.0\nhold_s = 60\n'
    path = _fly(tmp_path, vehicle, mission_text=text, duration_s=60.0, initial_depth_m=2.0)
    out = tmp_path / "v.toml"
    run = subprocess.run(
        [sys.executable, "-m", "ground", "identify", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 1
    assert "one depth" in run.stderr and "nothing written" in run.stderr and len(run.stderr.splitlines()) == 1
    assert not out.exists()


def _records(path: Path) -> list[tuple[int, bytes]]:
    """(timestamp, frame) of every record of a tlog we wrote (frames are MAVLink 2, unsigned)."""
    buf, out, i = path.read_bytes(), [], 0
    while i < len(buf):
        (ts,) = struct.unpack(">Q", buf[i : i + 8])
        n = 12 + buf[i + 9]
        out.append((ts, buf[i + 8 : i + 8 + n]))
        i += 8 + n
    return out


def test_restarts_and_several_vehicles_are_kept_apart(flight, tmp_path: Path) -> None:
    """A log of two boots (two logs back to back) gives two series; a log of two vehicles
    (interleaved by time) gives one series each, equal to each alone; without --sysid the CLI asks."""
    path, _, _ = flight
    twice = tmp_path / "twice.tlog"
    twice.write_bytes(path.read_bytes() * 2)
    alone = read_series([str(path)], sysid=None, water_density_kg_m3=1025.0, servos=(5, 6))
    boots = read_series([str(twice)], sysid=None, water_density_kg_m3=1025.0, servos=(5, 6))
    assert len(alone) == 1 and len(boots) == 2
    for s in boots:
        np.testing.assert_array_equal(s.depth_m, alone[0].depth_m)
        np.testing.assert_array_equal(s.command, alone[0].command)
    other = _fly(tmp_path, draw("bluerov2", 6)[0], sysid=2, duration_s=60.0)
    mixed = sorted(_records(path) + _records(other), key=lambda r: r[0])
    both = tmp_path / "both.tlog"
    both.write_bytes(b"".join(struct.pack(">Q", t) + f for t, f in mixed))
    two = read_series([str(both)], sysid=None, water_density_kg_m3=1025.0, servos=(5, 6))
    assert sorted(s.sysid for s in two) == [1, 2]
    one = read_series([str(both)], sysid=1, water_density_kg_m3=1025.0, servos=(5, 6))
    np.testing.assert_array_equal(one[0].depth_m, alone[0].depth_m)
    run = subprocess.run(
        [sys.executable, "-m", "ground", "identify", str(both), "--out", str(tmp_path / "x.toml")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 1 and "pick one with --sysid" in run.stderr


def test_spikes_and_dropouts_leave_the_parameters_inside_their_intervals(tmp_path: Path) -> None:
    from sitl.sensor import FaultKind, SensorFault

    vehicle, truth = draw("bluerov2", 7)
    path = _fly(
        tmp_path,
        vehicle,
        sensor={
            "dropout_probability": 0.05,
            "faults": (
                SensorFault(kind=FaultKind.SPIKES, start_s=0.0, spike_probability=0.01, spike_pa=3000.0),
            ),
        },
    )
    oe = _identify([path])
    assert oe.outliers > 50
    for name in ("mass_kg", "linear_damping_kg_s", "quadratic_damping_kg_m", "net_buoyancy_n", "gain_up"):
        assert oe.estimates[name].covers(truth[name]), (name, oe.estimates[name], truth[name])


def _ardusub_copy(src: Path, dst: Path) -> None:
    """Our flight re-encoded as ArduSub sends it: HEARTBEAT (submarine, ArduPilot), SCALED_PRESSURE2,
    SERVO_OUTPUT_RAW with the heave command on servos 5 and 6 (5 reversed, MOT_5_DIRECTION = -1)."""
    from depthpilot.dialect import mavlink
    from ground.tlog import TlogWriter
    from ground.tlog_reader import read_tlog

    data = read_tlog(src, types=("SCALED_PRESSURE", "ACTUATOR_OUTPUT_STATUS"))
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    w = TlogWriter(dst)
    t0 = 1_767_225_600_000_000

    def put(msg: object, t_us: int) -> None:
        w.write(msg.pack(mav), t0 + t_us)  # type: ignore[attr-defined]
        mav.seq = (mav.seq + 1) % 256

    put(mav.param_value_encode(b"MOT_5_DIRECTION", -1.0, mavlink.MAV_PARAM_TYPE_INT8, 100, 1), 0)
    sp, ao = data.streams["SCALED_PRESSURE"], data.streams["ACTUATOR_OUTPUT_STATUS"]
    for k in range(len(sp["time_boot_ms"])):
        ms = int(sp["time_boot_ms"][k])
        if ms % 1000 == 0:
            put(mav.heartbeat_encode(12, 3, 0, 19, 4), ms * 1000)
        put(mav.scaled_pressure2_encode(ms, float(sp["press_abs"][k]), 0.0, 1500), ms * 1000)
    for k in range(len(ao["time_usec"])):
        us, u = int(ao["time_usec"][k]), float(ao["actuator"][k, 0])
        pwm = round(1500 + 400 * u)
        servos = [1500] * 16
        servos[4], servos[5] = 3000 - pwm, pwm
        put(mav.servo_output_raw_encode(us % 2**32, 0, *servos), us)
    w.close()


def test_an_ardusub_log_is_read_through_its_messages(flight, tmp_path: Path) -> None:
    path, _, _ = flight
    ours = read_series([str(path)], sysid=None, water_density_kg_m3=1025.0, servos=(5, 6))[0]
    converted = tmp_path / "ardusub.tlog"
    _ardusub_copy(path, converted)
    (sub,) = read_series([str(converted)], sysid=None, water_density_kg_m3=1025.0, servos=(5, 6))
    assert sub.kind.value == "ardusub" and sub.depth_message == "SCALED_PRESSURE2.press_abs"
    np.testing.assert_allclose(sub.depth_m, ours.depth_m, atol=1e-6)
    np.testing.assert_allclose(sub.command, ours.command, atol=0.5 / 400 + 1e-9)  # whole microseconds
    np.testing.assert_array_equal(sub.command_time_s, ours.command_time_s)


def test_a_real_ardusub_log_is_read_and_refused_with_its_reason(tmp_path: Path) -> None:
    """tests/data/ardusub/small.tlog (a BlueROV2 Heavy at the surface, real ArduSub telemetry)."""
    (s,) = read_series([str(DATA / "small.tlog")], sysid=None, water_density_kg_m3=997.0, servos=(5, 6, 7, 8))
    assert s.kind.value == "ardusub" and s.sysid == 1
    assert s.depth_message == "SCALED_PRESSURE2.press_abs" and s.command_message.startswith(
        "SERVO_OUTPUT_RAW"
    )
    assert s.sample_time_s.size > 100 and np.max(np.abs(s.depth_m)) < 1.0
    out = tmp_path / "v.toml"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "ground",
            "identify",
            str(DATA / "small.tlog"),
            "--out",
            str(out),
            "--water-density",
            "997",
            "--servos",
            "5,6,7,8",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 1 and "below" in run.stderr and not out.exists()


@pytest.mark.parametrize("name", VEHICLES)
def test_the_plan_is_a_valid_mission_inside_the_limits(name: str, tmp_path: Path) -> None:
    from depthpilot.missions import decode_items
    from ground.mission_files import load_mission_file

    vehicle = load_vehicle(name)
    out = tmp_path / "plan.toml"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "ground",
            "identify",
            "plan",
            "--vehicle",
            name,
            "--out",
            str(out),
            "--max-depth",
            "6",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    legs = decode_items(load_mission_file(out, depth_limit_m=6.0), 6.0)
    depths = [leg.depth_m for leg in legs]
    start = max(1.0, 2 * vehicle.hull.height_m)
    assert min(d for d in depths if d > 0) >= start and max(depths) <= 6.0
    rates = sorted({leg.rate_m_s for leg in legs if leg.rate_m_s is not None})
    assert len(rates) == 3 and rates[-1] == pytest.approx(plan.top_speed_m_s(vehicle), abs=1e-3)
    h, tm = vehicle.hull, vehicle.thrusters.thrust_map()
    b = h.net_buoyancy_in(1025.0)
    for force in (tm.max_up_n + b, tm.max_down_n - b):  # the top speed is below both terminal speeds
        assert h.quadratic_damping_kg_m * rates[-1] ** 2 + h.linear_damping_kg_s * rates[-1] < force
    assert math.isfinite(plan.duration_s(plan.plan(vehicle, max_depth_m=6.0)))
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "ground",
            "identify",
            "plan",
            "--vehicle",
            name,
            "--out",
            str(out),
            "--max-depth",
            "1.2",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and len(bad.stderr.splitlines()) == 1


def test_a_measured_down_gain_in_the_base_file_gives_absolute_forces(flight, tmp_path: Path) -> None:
    """With the truth's down-thrust gain in the base file (a bollard test), the forces come out in
    newtons: the effective mass is the true one, not the one in the curve's unit."""
    import json

    path, truth, vehicle = flight
    text = (Path(__file__).parent.parent / "depthpilot" / "vehicles" / "bluerov2.toml").read_text()
    gd = vehicle.thrusters.gain_down
    base = tmp_path / "measured.toml"
    base.write_text(text.replace("time_constant_s = 0.02", f"time_constant_s = 0.02\ngain_down = {gd!r}"))
    out = tmp_path / "abs.toml"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "ground",
            "identify",
            str(path),
            "--vehicle",
            str(base),
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=280,
    )
    assert run.returncode == 0, run.stderr
    est = json.loads(run.stdout)["results"][0]["estimates"]
    h = vehicle.hull
    assert est["mass_kg"]["value"] == pytest.approx(h.mass_kg + h.added_mass_kg, rel=0.01)
    assert est["net_buoyancy_n"]["value"] == pytest.approx(truth["net_buoyancy_n"] * gd, rel=0.01)
    ident = load_vehicle(out)
    assert ident.thrusters.gain_down == pytest.approx(gd, rel=1e-6)
    assert ident.thrusters.gain_up == pytest.approx(vehicle.thrusters.gain_up, rel=0.01)
