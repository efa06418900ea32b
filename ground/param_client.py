"""Ground side of the MAVLink parameter protocol (PARAM_REQUEST_LIST / _READ / PARAM_SET, PARAM_ERROR).

Values are read by the ``param_type`` of their PARAM_VALUE (``depthpilot/param_codec.py``): REAL32
as a real (returned as float), integer types bytewise (returned as int). A set is sent with the
type the vehicle advertises (read first unless given): a real as REAL32, an integer bytewise. A
PARAM_ERROR answering the request raises :class:`GroundError` naming the error at once (with the
value in force and the vehicle's reason when they follow it), instead of waiting for a timeout.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, Protocol

from depthpilot import param_codec
from depthpilot.dialect import mavlink
from depthpilot.param_codec import ParamErrorCode, error_name, type_name
from depthpilot.wire import AUTOPILOT_COMPID
from ground.vehicle import GroundError

ParamValue = int | float
"""A parameter's value: int for integer-typed parameters, float for REAL32 ones."""

REFUSAL_DETAIL_S = 1.0
"""How long to wait, after a PARAM_ERROR, for the PARAM_VALUE in force and the reason."""


class ParamLink(Protocol):
    """What the parameter client needs of a vehicle (:class:`ground.vehicle.VehicleClient` has it)."""

    sysid: int
    mav: mavlink.MAVLink
    """Our encoder: its srcSystem / srcComponent are the targets of the vehicle's PARAM_ERROR."""

    def send(self, msg: Any) -> None: ...

    def recv(self, timeout_s: float) -> Any | None: ...

    def wait_for(self, predicate: Callable[[Any], bool], timeout_s: float) -> Any | None: ...


def _name(msg: Any) -> str:
    name = msg.param_id
    return name.decode() if isinstance(name, bytes) else str(name)


def param_value(msg: Any) -> ParamValue:
    """The value a PARAM_VALUE carries, by its ``param_type`` (a type 4 bytes cannot carry, which
    our vehicle never sends, is read as the plain float)."""
    param_type = int(msg.param_type)
    if param_type not in param_codec.CARRIED_TYPES:
        return float(msg.param_value)
    value = param_codec.decode_message(msg)
    return int(value) if param_codec.is_integer_type(param_type) else value


def format_value(value: ParamValue) -> str:
    """An integer as an integer, a real as ``%g``."""
    return str(value) if isinstance(value, int) else f"{value:g}"


def _error_for(vehicle: ParamLink, msg: Any, name: str, index: int) -> bool:
    """Whether ``msg`` is a PARAM_ERROR answering our request for ``name`` (or ``index``)."""
    if msg.get_type() != "PARAM_ERROR":
        return False
    if msg.target_system not in (0, vehicle.mav.srcSystem) or msg.target_component not in (
            0, vehicle.mav.srcComponent):
        return False
    return _name(msg) == name if name else int(msg.param_index) == index


def param_list(vehicle: ParamLink, timeout_s: float = 3.0) -> dict[str, ParamValue]:
    """All parameters; missing indices are re-requested one by one."""
    vehicle.send(vehicle.mav.param_request_list_encode(vehicle.sysid, AUTOPILOT_COMPID))
    values: dict[int, tuple[str, ParamValue]] = {}
    count: int | None = None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and (count is None or len(values) < count):
        msg = vehicle.recv(0.1)
        if msg is not None and msg.get_type() == "PARAM_VALUE":
            count = msg.param_count
            values[msg.param_index] = (_name(msg), param_value(msg))
            deadline = max(deadline, time.monotonic() + 0.5)
    if count is None:
        raise GroundError("timeout: no PARAM_VALUE received")
    for index in range(count):
        if index not in values:
            got = _read(vehicle, "", index)
            values[index] = (_name(got), param_value(got))
    return {name: value for _, (name, value) in sorted(values.items())}


def _read(vehicle: ParamLink, name: str, index: int, retries: int = 3) -> Any:
    """The PARAM_VALUE of ``name`` (or of ``index`` when ``name`` is empty)."""
    what = name or f"index {index}"
    for _ in range(retries):
        vehicle.send(vehicle.mav.param_request_read_encode(vehicle.sysid, AUTOPILOT_COMPID,
                                                           name.encode(), index))
        msg = vehicle.wait_for(lambda m: (m.get_type() == "PARAM_VALUE" and (
            _name(m) == name if name else m.param_index == index)) or _error_for(vehicle, m, name, index), 1.0)
        if msg is None:
            continue
        if msg.get_type() == "PARAM_ERROR":
            if msg.error == ParamErrorCode.DOES_NOT_EXIST:
                raise GroundError(f"no parameter {what} (DOES_NOT_EXIST)")
            raise GroundError(f"parameter {what}: {error_name(msg.error)}")
        return msg
    raise GroundError(f"timeout: no value for parameter {what}")


def param_get(vehicle: ParamLink, name: str) -> ParamValue:
    return param_value(_read(vehicle, name.upper(), -1))


def param_set(vehicle: ParamLink, name: str, value: float, retries: int = 3, *,
              param_type: int | None = None) -> ParamValue:
    """Set and confirm; return the value in force. ``param_type``: the type the vehicle advertises
    for ``name`` (read from the vehicle when None).

    Raises GroundError when the vehicle answers PARAM_ERROR (refused: the error's name, the
    vehicle's reason and the value that stays), keeps another value, or does not answer; and,
    before sending, for a non-integer value of an integer parameter.
    """
    name = name.upper()
    if not math.isfinite(value):
        raise GroundError(f"{name}: value must be finite")
    if param_type is None:
        param_type = int(_read(vehicle, name, -1).param_type)
    wire: float
    if param_type == param_codec.REAL32:
        wire = float(value)
    elif param_codec.is_integer_type(param_type):
        if value != int(value):
            raise GroundError(f"{name} is an integer parameter ({type_name(param_type)}): "
                              f"{value:g} is not an integer")
        wire = int(value)
    else:
        raise GroundError(f"{name}: the vehicle advertises it as MAV_PARAM_TYPE {type_name(param_type)}, "
                          "which this client cannot send")
    try:
        msg = param_codec.param_set_message(vehicle.sysid, AUTOPILOT_COMPID, name.encode(), wire, param_type)
    except ValueError as exc:
        raise GroundError(f"{name} = {value:g}: {exc}") from None
    for _ in range(retries):
        vehicle.send(msg)
        reply = vehicle.wait_for(lambda m: (m.get_type() == "PARAM_VALUE" and _name(m) == name)
                                 or _error_for(vehicle, m, name, -1), 1.0)
        if reply is None:
            continue
        if reply.get_type() == "PARAM_ERROR":
            raise _refusal(vehicle, name, value, int(reply.error))
        got = param_value(reply)
        same = got == wire if isinstance(got, int) else math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-6)
        if not same:
            raise GroundError(f"{name} = {value:g} refused (out of range or invalid); "
                              f"it stays {format_value(got)}")
        return got
    raise GroundError(f"timeout: no PARAM_VALUE for {name}; unknown parameter?")


def _refusal(vehicle: ParamLink, name: str, value: float, error: int) -> GroundError:
    """The GroundError for a PARAM_ERROR ``error`` answering our set of ``name``: with the value in
    force (the PARAM_VALUE that follows it) and the reason (the STATUSTEXT after that) if they come."""
    if error == ParamErrorCode.DOES_NOT_EXIST:
        return GroundError(f"no parameter {name} (DOES_NOT_EXIST)")
    in_force: ParamValue | None = None
    reason: str | None = None
    prefix = f"{name} refused: "
    deadline = time.monotonic() + REFUSAL_DETAIL_S
    while reason is None and (remaining := deadline - time.monotonic()) > 0:
        msg = vehicle.recv(min(remaining, 0.1))
        if msg is None:
            continue
        if msg.get_type() == "PARAM_VALUE" and _name(msg) == name:
            in_force = param_value(msg)
            deadline = min(deadline, time.monotonic() + 0.3)  # the reason comes right after, if at all
        elif msg.get_type() == "STATUSTEXT" and str(msg.text).startswith(prefix):
            reason = str(msg.text).removeprefix(prefix)
    text = f"{name} = {value:g} refused: {error_name(error)}"
    if reason:
        text += f" ({reason})"
    if in_force is not None:
        text += f"; it stays {format_value(in_force)}"
    return GroundError(text)
