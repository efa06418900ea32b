"""Ground side of the MAVLink parameter protocol (PARAM_REQUEST_LIST / _READ / PARAM_SET)."""

from __future__ import annotations

import math
import time
from typing import Any

from depthpilot.dialect import mavlink
from depthpilot.wire import AUTOPILOT_COMPID
from ground.vehicle import GroundError, VehicleClient


def _name(msg: Any) -> str:
    name = msg.param_id
    return name.decode() if isinstance(name, bytes) else str(name)


def param_list(vehicle: VehicleClient, timeout_s: float = 3.0) -> dict[str, float]:
    """All parameters; missing indices are re-requested one by one."""
    vehicle.send(vehicle.mav.param_request_list_encode(vehicle.sysid, AUTOPILOT_COMPID))
    values: dict[int, tuple[str, float]] = {}
    count: int | None = None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and (count is None or len(values) < count):
        msg = vehicle.recv(0.1)
        if msg is not None and msg.get_type() == "PARAM_VALUE":
            count = msg.param_count
            values[msg.param_index] = (_name(msg), float(msg.param_value))
            deadline = max(deadline, time.monotonic() + 0.5)
    if count is None:
        raise GroundError("timeout: no PARAM_VALUE received")
    for index in range(count):
        if index not in values:
            got = _read(vehicle, "", index)
            values[index] = (_name(got), float(got.param_value))
    return {name: value for _, (name, value) in sorted(values.items())}


def _read(vehicle: VehicleClient, name: str, index: int, retries: int = 3) -> Any:
    for _ in range(retries):
        vehicle.send(vehicle.mav.param_request_read_encode(vehicle.sysid, AUTOPILOT_COMPID,
                                                           name.encode(), index))
        msg = vehicle.wait_for(lambda m: m.get_type() == "PARAM_VALUE" and (
            _name(m) == name if name else m.param_index == index), 1.0)
        if msg is not None:
            return msg
    raise GroundError(f"timeout: no value for parameter {name or index}")


def param_get(vehicle: VehicleClient, name: str) -> float:
    return float(_read(vehicle, name.upper(), -1).param_value)


def param_set(vehicle: VehicleClient, name: str, value: float, retries: int = 3) -> float:
    """Set and confirm; raises GroundError when the vehicle keeps another value (refused)."""
    name = name.upper()
    if not math.isfinite(value):
        raise GroundError(f"{name}: value must be finite")
    for _ in range(retries):
        vehicle.send(vehicle.mav.param_set_encode(vehicle.sysid, AUTOPILOT_COMPID, name.encode(), value,
                                                  mavlink.MAV_PARAM_TYPE_REAL32))
        msg = vehicle.wait_for(lambda m: m.get_type() == "PARAM_VALUE" and _name(m) == name, 1.0)
        if msg is None:
            continue
        got = float(msg.param_value)
        if not math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-6):
            raise GroundError(f"{name} = {value:g} refused (out of range or invalid); it stays {got:g}")
        return got
    raise GroundError(f"timeout: no PARAM_VALUE for {name}; unknown parameter?")
