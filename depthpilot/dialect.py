"""The MAVLink dialect every depthpilot process speaks: MAVLink 2, ``development``, imported directly.

``development`` is ``common`` plus the messages still being standardised; of those we use the
standard-modes microservice (AVAILABLE_MODES 435, CURRENT_MODE 436; docs/protocol.md, "Modes").
Every ``common`` message is defined identically in both (same fields, same CRC extra; a test
checks it), so a client built on ``common`` or ``ardupilotmega`` reads everything else we send
and merely skips those two ids.

This is the only module that imports a pymavlink dialect. It does not touch ``MAVLINK20`` or
mavutil's global dialect: the encoders and parsers built here are MAVLink 2 whatever else the
process has loaded. mavutil is used for its sockets only (``depthpilot/link.py``).
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import development as mavlink

DIALECT_NAME = "development"
MAX_PAYLOAD_FLOATS = 58
"""DEBUG_FLOAT_ARRAY.data length."""


def encoder(sysid: int, compid: int, file: Any = None) -> mavlink.MAVLink:
    """A MAVLink 2 encoder/parser stamped with ``sysid``/``compid``; ``file.write(bytes)`` sends.

    Robust parsing is on: garbage becomes ``BAD_DATA`` messages instead of exceptions.
    """
    mav = mavlink.MAVLink(file, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


__all__ = ["DIALECT_NAME", "MAX_PAYLOAD_FLOATS", "encoder", "mavlink"]
