"""Who this autopilot is and what it can do: AUTOPILOT_VERSION and HOME_POSITION.

Pure builders on a pymavlink encoder. Ground stations ask for AUTOPILOT_VERSION on connect
(MAV_CMD_REQUEST_MESSAGE 148, or MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES) and gate protocol
features on its capability bits; only bits this autopilot honours are set (docs/protocol.md,
"Identity and capabilities").
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import re
from typing import Any

from depthpilot.dialect import mavlink
from depthpilot.missions import GLOBAL_FRAMES, HOME_SEQ, MissionItem
from depthpilot.wire import MM_PER_M, float32

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT      # MISSION_ITEM_INT / MISSION_REQUEST_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT    # MISSION_ITEM / MISSION_REQUEST too
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT      # every COMMAND_LONG command as COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE  # integer params: int32 bytes
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED  # guided depth (z only)
)
"""MAV_PROTOCOL_CAPABILITY bits. Not set: MISSION_FENCE / MISSION_RALLY (fence and rally lists are
always empty), FTP, terrain, attitude or global position targets, PARAM_ENCODE_C_CAST."""

_VERSION_RE = re.compile(r"^(\d+)\.(\d+)\.(\d+)(.*)$")


def package_version() -> str:
    """The installed depthpilot version ("0.0.0" when run from a tree that is not installed)."""
    try:
        return importlib.metadata.version("depthpilot")
    except importlib.metadata.PackageNotFoundError:
        return "0.0.0"


def flight_sw_version(version: str) -> int:
    """AUTOPILOT_VERSION.flight_sw_version of a version string, in the PX4/ArduPilot layout:
    major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE (OFFICIAL for a plain release,
    DEV for anything with a suffix such as ``.dev3`` or ``+g1234``)."""
    match = _VERSION_RE.match(version)
    if match is None:
        return mavlink.FIRMWARE_VERSION_TYPE_DEV
    major, minor, patch = (min(int(part), 0xFF) for part in match.group(1, 2, 3))
    kind = mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL if not match.group(4) else mavlink.FIRMWARE_VERSION_TYPE_DEV
    return major << 24 | minor << 16 | patch << 8 | kind


def vehicle_uid(sysid: int) -> tuple[int, bytes]:
    """(uid, uid2) of system ``sysid``: the same on every start and machine, different per sysid
    (a ground station keys its per-vehicle settings on them). Derived from a hash, never 0."""
    digest = hashlib.blake2b(f"depthpilot/vehicle/{sysid}".encode(), digest_size=26).digest()
    uid = int.from_bytes(digest[:8], "little") or 1
    return uid, digest[8:]


def autopilot_version(mav: mavlink.MAVLink, sysid: int, version: str | None = None) -> Any:
    """AUTOPILOT_VERSION of this autopilot (``version`` defaults to the installed package's)."""
    version = version or package_version()
    uid, uid2 = vehicle_uid(sysid)
    # flight_custom_version is "commonly the first 8 bytes of the git hash", and clients read it so
    # (MAVSDK shows bytes 2..0 as a vendor version): an installed package has no hash, so zeros.
    return mav.autopilot_version_encode(CAPABILITIES, flight_sw_version(version), 0, 0, 0, [0] * 8,
                                        [0] * 8, [0] * 8, 0, 0, uid, list(uid2))


def home_position(mav: mavlink.MAVLink, items: tuple[MissionItem, ...], time_usec: int) -> Any:
    """HOME_POSITION: the surface at the origin of the local NED frame (x = y = z = 0: depth is
    measured from the surface). Latitude, longitude and altitude are mission item 0's when it is in
    a global frame (QGC WPL files carry one), else 0: the vehicle has no global position."""
    lat = lon = alt_mm = 0
    if items and items[HOME_SEQ].frame in GLOBAL_FRAMES:
        home = items[HOME_SEQ]
        lat, lon = home.x, home.y
        alt_mm = round(float32(home.z) * MM_PER_M)
    identity = [1.0, 0.0, 0.0, 0.0]  # no attitude: the identity quaternion
    return mav.home_position_encode(lat, lon, alt_mm, 0.0, 0.0, 0.0, identity, 0.0, 0.0, 0.0, time_usec)


__all__ = ["CAPABILITIES", "autopilot_version", "flight_sw_version", "home_position", "package_version",
           "vehicle_uid"]
