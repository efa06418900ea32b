"""The MAVLink dialect every depthpilot process speaks: MAVLink 2, ``common``, imported directly.

This is the only module that imports a pymavlink dialect. It does not touch ``MAVLINK20`` or
mavutil's global dialect: the encoders and parsers built here are MAVLink 2 whatever else the
process has loaded. mavutil is used for its sockets only (``depthpilot/link.py``).
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as mavlink

DIALECT_NAME = "common"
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
