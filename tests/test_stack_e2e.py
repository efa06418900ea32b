"""End to end: real SITL and autopilot processes over real UDP sockets, in lockstep.

Every wait is on a condition with a timeout; ports are free ones picked per test; the Stack
context manager leaves no process behind.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from autopilot.supervisor import Mission
from depthpilot.debug_arrays import CTRL, SIM_TRUTH
from lab.collect import MavCollector
from lab.inprocess import run_inprocess
from lab.paper import SCENARIOS, load_preset, scenario_configs
from lab.stack import Stack, StackConfig, free_tcp_port, free_udp_port

PAPER_ARGS = ("--preset", "paper")
FLY_ARGS = ("--arm", "--mode", "auto", "--mission", "paper")


@pytest.fixture
def collector() -> Iterator[tuple[MavCollector, int]]:
    port = free_udp_port()
    col = MavCollector(f"udpin:127.0.0.1:{port}")
    yield col, port
    col.close()


def _arrays(col: MavCollector) -> tuple[np.ndarray, np.ndarray]:
    """(ctrl rows, truth rows) keyed by time_usec, both [time_usec, fields...]."""
    ctrl = np.array([[m.time_usec, *m.data[:len(CTRL.fields)]] for m in col.of_type("DEBUG_FLOAT_ARRAY")
                     if m.name == CTRL.name])
    truth = np.array([[m.time_usec, *m.data[:len(SIM_TRUTH.fields)]] for m in col.of_type("DEBUG_FLOAT_ARRAY")
                      if m.name == SIM_TRUTH.name])
    return ctrl, truth


def _fly(col: MavCollector, gcs_port: int, duration_s: float, sitl_extra: tuple[str, ...] = (),
         ) -> dict:
    cfg = StackConfig(gcs_port=gcs_port,
                      sitl_args=(*PAPER_ARGS, "--speed", "0", "--duration", str(duration_s), *sitl_extra),
                      autopilot_args=(*PAPER_ARGS, *FLY_ARGS, "--controller", "asmc",
                                      "--estimator", "kalman"))
    with Stack(cfg) as stack:
        stack.start()
        deadline = time.monotonic() + 120
        while stack.sitl is not None and stack.sitl.poll() is None and time.monotonic() < deadline:
            col.pump(0.05)
        summary = stack.wait_sitl(10)
        while col.pump(0.3):  # drain what is still in flight
            pass
    return summary


def test_lockstep_matches_in_process_and_is_deterministic(collector: tuple[MavCollector, int]) -> None:
    col, port = collector
    summary = _fly(col, port, 20.0, ("--initial-depth", "-1", "--noise", "0.02", "--seed", "0"))
    assert summary["actuator_timeouts"] == 0 and summary["exchanges"] == 2000
    ctrl, truth = _arrays(col)
    assert ctrl.shape[0] == 1001  # 50 Hz over [0, 20] s
    # Reference: the same scenario in process (fig10: ASMC, noise, z0 = -1; seed 0 / 1 as --seed 0).
    preset = load_preset("paper")
    scenario = next(s for s in SCENARIOS if s.name == "fig10")
    sitl, ap = scenario_configs(preset, scenario)
    rec = run_inprocess(sitl, ap, Mission.paper(60.0), 20.0)
    idx = np.searchsorted(np.round(rec.time_s * 1e6).astype(np.int64), ctrl[:, 0].astype(np.int64))
    # Same code, same inputs, same floats: equal to the last bit of the float32 telemetry (the
    # in-process thrust is recorded after the wire's float32 normalization, hence 1e-5 N there).
    np.testing.assert_allclose(ctrl[:, 1], rec.thrust_n[idx], rtol=0, atol=1e-5)
    assert np.array_equal(ctrl[:, 1 + CTRL.index("depth_est_m")], rec.depth_est_m[idx].astype(np.float32))
    t_idx = np.searchsorted(np.round(rec.time_s * 1e6).astype(np.int64), truth[:, 0].astype(np.int64))
    assert np.array_equal(truth[:, 1], rec.depth_true_m[t_idx].astype(np.float32))
    # Second run, same seed: identical telemetry, bit for bit.
    col.messages.clear()
    _fly(col, port, 20.0, ("--initial-depth", "-1", "--noise", "0.02", "--seed", "0"))
    ctrl2, truth2 = _arrays(col)
    assert np.array_equal(ctrl, ctrl2, equal_nan=True) and np.array_equal(truth, truth2)


def _statustext(col: MavCollector, fragment: str, timeout_s: float, since: int | None = None) -> Any | None:
    return col.wait_for(lambda m: m.get_type() == "STATUSTEXT" and fragment in m.text, timeout_s, since=since)


def test_killing_sitl_triggers_failsafe_within_1s_and_restart_recovers(
        collector: tuple[MavCollector, int]) -> None:
    col, port = collector
    cfg = StackConfig(gcs_port=port, sitl_args=(*PAPER_ARGS, "--speed", "1"),
                      autopilot_args=(*PAPER_ARGS, *FLY_ARGS))
    with Stack(cfg) as stack:
        stack.start()
        assert col.wait_for(lambda m: m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name == "ctrl"
                            and m.time_usec > 500_000, 10) is not None
        killed = time.monotonic()
        stack.kill_sitl()
        msg = _statustext(col, "failsafe", 3)
        assert msg is not None and "link lost" in msg.text
        assert col.arrivals[col.messages.index(msg)] - killed < 1.0
        hb = col.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.system_status == 5, 2.5)  # CRITICAL
        assert hb is not None
        restart_index = len(col.messages)
        stack.start_sitl()
        assert _statustext(col, "simulator restarted", 10, since=restart_index) is not None
        assert _statustext(col, "depth sensor back", 5, since=restart_index) is not None
        resumed = col.wait_for(lambda m: m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name == "ctrl"
                               and m.time_usec > 200_000 and CTRL.decode(m.data)["failsafe"] == 0.0, 10)
        assert resumed is not None  # stepping again, failsafe cleared, flying (depth hold)
        assert CTRL.decode(resumed.data)["mode"] == 1.0


def test_killing_autopilot_makes_sitl_apply_zero_thrust(collector: tuple[MavCollector, int]) -> None:
    col, port = collector
    cfg = StackConfig(monitor_port=port, sitl_args=(*PAPER_ARGS, "--speed", "1", "--initial-depth", "-1"),
                      autopilot_args=(*PAPER_ARGS, *FLY_ARGS))
    with Stack(cfg) as stack:
        stack.start()

        def thrust_row(m: Any, pred: Callable[[float], bool]) -> bool:
            return (m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name == SIM_TRUTH.name
                    and pred(SIM_TRUTH.decode(m.data)["thrust_applied_n"]))

        assert col.wait_for(lambda m: thrust_row(m, lambda u: abs(u) > 1.0), 10) is not None
        stack.kill_autopilot()
        assert _statustext(col, "autopilot silent", 3) is not None
        zero = col.wait_for(lambda m: thrust_row(m, lambda u: u == 0.0), 1.0)
        assert zero is not None
        # Zero thrust holds while the autopilot is away, and the simulator keeps running.
        more = [col.wait_for(lambda m: thrust_row(m, lambda u: True), 1.0) for _ in range(10)]
        assert all(m is not None and SIM_TRUTH.decode(m.data)["thrust_applied_n"] == 0.0 for m in more)
        stack.start_autopilot()
        assert _statustext(col, "autopilot back", 10) is not None


def test_random_bytes_on_the_link_change_nothing(collector: tuple[MavCollector, int]) -> None:
    col, port = collector
    reference = _fly(col, port, 5.0, ("--seed", "3", "--noise", "0.02"))
    ctrl_ref, _ = _arrays(col)
    col.messages.clear()
    sim_port = free_udp_port()
    cfg = StackConfig(sim_port=sim_port, gcs_port=port,
                      sitl_args=(*PAPER_ARGS, "--speed", "0", "--duration", "5", "--seed", "3",
                                 "--noise", "0.02"),
                      autopilot_args=(*PAPER_ARGS, *FLY_ARGS, "--controller", "asmc", "--estimator", "kalman"))
    rng = np.random.default_rng(7)
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    valid = bytes.fromhex("fd09000001010000000000000000000000030303")  # HEARTBEAT-sized frame
    with Stack(cfg) as stack:
        stack.start()
        sent = 0
        while stack.sitl is not None and stack.sitl.poll() is None:
            kind = sent % 4
            if kind == 0:
                payload = rng.bytes(int(rng.integers(1, 280)))
            elif kind == 1:
                payload = b"\xfd" + rng.bytes(int(rng.integers(1, 20)))  # truncated frame
            elif kind == 2:
                flipped = bytearray(valid)
                flipped[-1] ^= 0xFF  # bad CRC
                payload = bytes(flipped)
            else:
                payload = b"\xfd\x02\x00\x00\x07\x01\x01\xee\xee\xee\x00\x00\x00\x00"  # unknown id
            junk.sendto(payload, ("127.0.0.1", sim_port))
            sent += 1
            col.pump(0.0005)
        summary = stack.wait_sitl(10)
        while col.pump(0.3):
            pass
    junk.close()
    assert sent > 200
    assert summary["actuator_timeouts"] == 0 == reference["actuator_timeouts"]
    ctrl, _ = _arrays(col)
    assert np.array_equal(ctrl, ctrl_ref, equal_nan=True)
    errors = [m.errors_comm for m in col.of_type("SYS_STATUS")]
    assert max(errors) > 100  # counted, not raised
    assert math.isfinite(summary["final_depth_m"])


def test_tcp_link_works_too(collector: tuple[MavCollector, int]) -> None:
    col, port = collector
    cfg = StackConfig(sim_port=free_tcp_port(), transport="tcp", gcs_port=port,
                      sitl_args=(*PAPER_ARGS, "--speed", "0", "--duration", "3"),
                      autopilot_args=(*PAPER_ARGS, *FLY_ARGS))
    with Stack(cfg) as stack:
        stack.start()
        while stack.sitl is not None and stack.sitl.poll() is None:
            col.pump(0.05)
        summary = stack.wait_sitl(60)
        while col.pump(0.3):
            pass
    assert summary["exchanges"] == 300 and summary["actuator_timeouts"] == 0
    ctrl, _ = _arrays(col)
    assert ctrl.shape[0] == 151 and np.all(np.isfinite(ctrl[:, 1]))
