"""What identification reads from a log: depth samples and thruster commands, per vehicle and boot.

Two kinds of log, chosen by what they hold:

* **depthpilot** (ours): depth from SCALED_PRESSURE (``press_abs``, hPa, stamped ``time_boot_ms``:
  the simulated time) and the heave command from ACTUATOR_OUTPUT_STATUS ``actuator[0]`` (the
  normalized command sent to the simulator, + down, stamped ``time_usec``). A vehicle is a sysid
  sending ACTUATOR_OUTPUT_STATUS; boots are cut as ``analyze`` cuts them (:mod:`ground.logread`).
* **ArduSub**: a sysid whose HEARTBEAT says MAV_TYPE_SUBMARINE and MAV_AUTOPILOT_ARDUPILOTMEGA.
  Depth from SCALED_PRESSURE2 (ArduSub's external Bar30 is its second barometer; ``time_boot_ms``),
  else GLOBAL_POSITION_INT ``relative_alt`` (mm, = -depth; ``time_boot_ms``), else VFR_HUD ``alt``
  (m, = -depth; no time field: its receive time, put on the boot clock by the median offset of
  the receive times of SERVO_OUTPUT_RAW). The command from SERVO_OUTPUT_RAW (``time_usec``): the
  mean over the vertical thrusters' channels (BlueROV2 vectored frame: servo 5 and 6) of
  ``(PWM - 1500) / 400``, ArduSub's mixer mapping, so the vehicle file's thruster table applies.
  A boot ends where ``time_boot_ms`` goes back.

Pressure becomes depth with ``z = (p - p_atm) / (rho g)``; ``p_atm`` only offsets z, which the fit
absorbs in each segment's initial depth.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from depthpilot.wire import STANDARD_ATMOSPHERE_PA, STANDARD_GRAVITY_M_S2

Streams = Mapping[str, Mapping[str, np.ndarray]]

PWM_NEUTRAL_US = 1500.0
PWM_SPAN_US = 400.0
ARDUSUB_VERTICAL_SERVOS = (5, 6)
"""BlueROV2 (ArduSub vectored frame): motors 5 and 6 are the vertical thrusters."""
MAV_TYPE_SUBMARINE = 12
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
TYPES = (
    "SCALED_PRESSURE",
    "ACTUATOR_OUTPUT_STATUS",
    "HEARTBEAT",
    "SCALED_PRESSURE2",
    "GLOBAL_POSITION_INT",
    "VFR_HUD",
    "SERVO_OUTPUT_RAW",
    "PARAM_VALUE",
)
"""The message types identification decodes."""


class LogKind(enum.Enum):
    DEPTHPILOT = "depthpilot"
    ARDUSUB = "ardusub"


@dataclass(frozen=True)
class Series:
    """One vehicle's boot: depth samples and commands on one clock (s since the boot's t = 0)."""

    source: str
    """Where it came from: ``file.tlog#sysid=1,boot=2``."""
    kind: LogKind
    sysid: int
    boot: int
    sample_time_s: np.ndarray
    depth_m: np.ndarray
    """Measured depth (m, + down) at ``sample_time_s``."""
    command_time_s: np.ndarray
    command: np.ndarray
    """Normalized heave command in [-1, 1] (+ down) from ``command_time_s`` to the next one."""
    depth_message: str
    command_message: str

    @property
    def duration_s(self) -> float:
        t = self.command_time_s
        return float(t[-1] - t[0]) if t.size > 1 else 0.0


@dataclass(frozen=True, slots=True)
class Water:
    """How pressure becomes depth."""

    density_kg_m3: float = 1025.0
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    atmospheric_pa: float = STANDARD_ATMOSPHERE_PA

    def depth_m(self, pressure_pa: np.ndarray) -> np.ndarray:
        return (pressure_pa - self.atmospheric_pa) / (self.density_kg_m3 * self.gravity_m_s2)


def _sorted_unique(t: np.ndarray, *cols: np.ndarray) -> tuple[np.ndarray, ...]:
    """Rows sorted by time, the last row of each time kept."""
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.r_[t[1:] != t[:-1], True] if t.size else np.zeros(0, dtype=bool)
    return (t[keep], *(c[order][keep] for c in cols))


def _rows(cols: Mapping[str, np.ndarray], sysid: int) -> dict[str, np.ndarray]:
    if "sysid" not in cols or len(cols["sysid"]) == 0:
        return {}
    mask = np.asarray(cols["sysid"]) == sysid
    return {k: np.asarray(v)[mask] for k, v in cols.items()}


def depthpilot_vehicles(streams: Streams) -> list[int]:
    """Sysids sending ACTUATOR_OUTPUT_STATUS (our autopilots)."""
    cols = streams.get("ACTUATOR_OUTPUT_STATUS", {})
    return sorted({int(s) for s in np.asarray(cols.get("sysid", ()))})


def ardusub_vehicles(streams: Streams) -> list[int]:
    """Sysids whose HEARTBEAT is an ArduSub's (submarine, ArduPilot)."""
    hb = streams.get("HEARTBEAT", {})
    if len(hb.get("sysid", ())) == 0:
        return []
    mask = (np.asarray(hb["type"]) == MAV_TYPE_SUBMARINE) & (
        np.asarray(hb["autopilot"]) == MAV_AUTOPILOT_ARDUPILOTMEGA
    )
    return sorted({int(s) for s in np.asarray(hb["sysid"])[mask]})


def depthpilot_series(streams: Streams, sysid: int, source: str, boot: int, water: Water) -> Series | None:
    """Our log's series of ``sysid`` in one boot's ``streams`` (None without both messages)."""
    sp = _rows(streams.get("SCALED_PRESSURE", {}), sysid)
    ao = _rows(streams.get("ACTUATOR_OUTPUT_STATUS", {}), sysid)
    if not sp or not ao or sp["time_boot_ms"].size == 0 or ao["time_usec"].size == 0:
        return None
    ts, p = _sorted_unique(sp["time_boot_ms"].astype(np.int64), sp["press_abs"].astype(np.float64))
    tc, u = _sorted_unique(ao["time_usec"].astype(np.int64), ao["actuator"][:, 0].astype(np.float64))
    return Series(
        source,
        LogKind.DEPTHPILOT,
        sysid,
        boot,
        ts / 1e3,
        water.depth_m(p * 100.0),
        tc / 1e6,
        np.clip(u, -1.0, 1.0),
        "SCALED_PRESSURE.press_abs",
        "ACTUATOR_OUTPUT_STATUS.actuator[0]",
    )


def _boot_edges(t: np.ndarray) -> list[int]:
    """Indices where a clock goes back (a reboot): the start of each boot."""
    return [0, *(np.flatnonzero(np.diff(t) < 0) + 1).tolist(), t.size]


def motor_directions(streams: Streams, sysid: int) -> dict[int, float]:
    """ArduSub's ``MOT_n_DIRECTION`` parameters (+1 or -1, per motor) as the log's PARAM_VALUEs
    give them (the last value of each); motors not in the log are +1."""
    pv = _rows(streams.get("PARAM_VALUE", {}), sysid)
    out: dict[int, float] = {}
    if not pv:
        return out
    for pid, value in zip(pv["param_id"].tolist(), pv["param_value"].tolist(), strict=True):
        name = str(pid)
        if name.startswith("MOT_") and name.endswith("_DIRECTION"):
            try:
                out[int(name[4:-10])] = -1.0 if float(value) < 0 else 1.0
            except ValueError:
                continue
    return out


def ardusub_series(
    streams: Streams,
    sysid: int,
    source: str,
    water: Water,
    servos: Sequence[int] = ARDUSUB_VERTICAL_SERVOS,
    directions: Mapping[int, float] | None = None,
) -> list[Series]:
    """An ArduSub vehicle's series, one per boot (module doc for the messages). ``directions``:
    MOT_n_DIRECTION per motor (a reversed motor's PWM offset counts with its sign flipped)."""
    so = _rows(streams.get("SERVO_OUTPUT_RAW", {}), sysid)
    if not so or so["time_usec"].size == 0:
        return []
    names = [f"servo{n}_raw" for n in servos]
    missing = [n for n in names if n not in so]
    if missing:
        raise ValueError(f"SERVO_OUTPUT_RAW has no {', '.join(missing)}")
    dirs = directions or {}
    offset_us = np.mean(
        [dirs.get(n, 1.0) * (so[f"servo{n}_raw"].astype(np.float64) - PWM_NEUTRAL_US) for n in servos], axis=0
    )
    t_cmd = so["time_usec"].astype(np.int64)
    wall_cmd = np.asarray(so["wall_time_s"], dtype=np.float64)
    command = np.clip(offset_us / PWM_SPAN_US, -1.0, 1.0)
    depth_t: np.ndarray
    sp2 = _rows(streams.get("SCALED_PRESSURE2", {}), sysid)
    gp = _rows(streams.get("GLOBAL_POSITION_INT", {}), sysid)
    vh = _rows(streams.get("VFR_HUD", {}), sysid)
    if sp2 and sp2["time_boot_ms"].size:
        depth_t, depth = sp2["time_boot_ms"].astype(np.float64) * 1e3, water.depth_m(sp2["press_abs"] * 100.0)
        msg = "SCALED_PRESSURE2.press_abs"
    elif gp and gp["time_boot_ms"].size:
        depth_t, depth = (
            gp["time_boot_ms"].astype(np.float64) * 1e3,
            -gp["relative_alt"].astype(np.float64) / 1e3,
        )
        msg = "GLOBAL_POSITION_INT.relative_alt"
    elif vh and vh["alt"].size:
        offset = np.nanmedian(wall_cmd * 1e6 - t_cmd)
        depth_t, depth = (
            np.asarray(vh["wall_time_s"], dtype=np.float64) * 1e6 - offset,
            -vh["alt"].astype(np.float64),
        )
        msg = "VFR_HUD.alt (receive time)"
    else:
        return []
    cmd_edges, dep_edges = _boot_edges(t_cmd), _boot_edges(depth_t)
    out = []
    for b, (lo, hi) in enumerate(pairwise(cmd_edges), start=1):
        tc, u = _sorted_unique(t_cmd[lo:hi], command[lo:hi])
        if tc.size < 2:
            continue
        # The depth rows of this boot: the piece of the depth clock overlapping these commands.
        best = None
        for dlo, dhi in pairwise(dep_edges):
            td = depth_t[dlo:dhi]
            overlap = min(td.max(), tc[-1]) - max(td.min(), tc[0]) if td.size else -1.0
            if overlap > 0 and (best is None or overlap > best[0]):
                best = (overlap, dlo, dhi)
        if best is None:
            continue
        ts, z = _sorted_unique(
            depth_t[best[1] : best[2]], np.asarray(depth[best[1] : best[2]], dtype=np.float64)
        )
        out.append(
            Series(
                f"{source}#sysid={sysid},boot={b}",
                LogKind.ARDUSUB,
                sysid,
                b,
                ts / 1e6,
                z,
                tc / 1e6,
                u,
                msg,
                f"SERVO_OUTPUT_RAW.{'/'.join(names)}",
            )
        )
    return out
