"""Mission files: QGC WPL 110 (read and written by pymavlink's mavwp) and a TOML depth format.

Both load into :class:`MissionItem` lists with home at seq 0, validated as the vehicle will
validate them (:func:`depthpilot.missions.decode_items`, with ``depth_limit_m`` if given).
Errors are :class:`MissionFileError` naming the file and, where it can be found, the line.
The TOML format is documented in docs/missions.md::

    [mission]
    [[mission.item]]
    kind = "waypoint"   # "waypoint" | "loiter" | "speed" | "surface"
    depth_m = 2.0
    hold_s = 5.0
"""

from __future__ import annotations

import enum
import math
import re
import tomllib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn, TextIO

from pymavlink import mavwp

from depthpilot.dialect import mavlink
from depthpilot.missions import (
    RELATIVE_ALT_FRAMES,
    MissionItem,
    MissionItemError,
    MissionResult,
    decode_items,
    home_item,
    loiter_item,
    speed_item,
    surface_item,
    waypoint_item,
    xy_scale,
)


class MissionFileError(ValueError):
    """A mission file cannot be read, parsed or flown: ``line`` is 1-based, None if unknown."""

    def __init__(self, path: str | Path, line: int | None, message: str) -> None:
        self.path = str(path)
        self.line = line
        self.message = message
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {message}")


class ItemKind(enum.Enum):
    """``kind`` of a TOML mission item."""

    WAYPOINT = "waypoint"
    LOITER = "loiter"
    SPEED = "speed"
    SURFACE = "surface"


# (required keys, optional keys) besides "kind".
_TOML_KEYS: dict[ItemKind, tuple[frozenset[str], frozenset[str]]] = {
    ItemKind.WAYPOINT: (frozenset({"depth_m"}), frozenset({"hold_s"})),
    ItemKind.LOITER: (frozenset({"depth_m", "hold_s"}), frozenset()),
    ItemKind.SPEED: (frozenset({"rate_m_s"}), frozenset()),
    ItemKind.SURFACE: (frozenset(), frozenset()),
}
_RESULT_KEY = {MissionResult.INVALID_PARAM7: "depth_m", MissionResult.DENIED: "depth_m",
               MissionResult.INVALID_PARAM1: "hold_s", MissionResult.INVALID_PARAM2: "rate_m_s"}


def _validate(items: Sequence[MissionItem], depth_limit_m: float, line_of: Any, path: str | Path) -> None:
    try:
        decode_items(items, depth_limit_m)
    except MissionItemError as exc:
        raise MissionFileError(path, line_of(exc), str(exc)) from None


# -- QGC WPL ------------------------------------------------------------------------------------


class _LineError(Exception):
    def __init__(self, line: int, message: str) -> None:
        super().__init__(message)
        self.line = line


class _Loader(mavwp.MAVWPLoader):  # type: ignore[misc]
    """mavwp's loader, remembering the file line of each item and of a parse error."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: list[int] = []
        self._line = 1

    def _numbered(self, file: TextIO) -> Iterator[str]:
        for self._line, text in enumerate(file, start=2):  # self._line is read by add()
            yield text

    def add(self, w: Any, comment: str = "") -> None:
        self.lines.append(self._line)
        super().add(w, comment)

    def _read(self, reader: Any, file: TextIO) -> None:
        try:
            reader(self._numbered(file))
        except (mavwp.MAVWPError, ValueError, IndexError) as exc:
            file.close()
            message = exc.message if isinstance(exc, mavwp.MAVWPError) else f"invalid waypoint line: {exc}"
            raise _LineError(self._line, message) from None

    def _read_waypoints_v110(self, file: TextIO) -> None:
        self._read(super()._read_waypoints_v110, file)

    def _read_waypoints_v100(self, file: TextIO) -> None:
        self._read(super()._read_waypoints_v100, file)


def load_qgc_wpl(path: str | Path, *, depth_limit_m: float = math.inf) -> list[MissionItem]:
    """Items of a QGC WPL file (parsed by mavwp; the file's seq column is renumbered 0..n-1).

    mavwp builds MISSION_ITEM messages of whatever dialect mavutil has loaded; only their fields
    are read here (:meth:`MissionItem.from_message`), so the dialect does not matter.
    """
    loader = _Loader()
    try:
        loader.load(str(path))
    except _LineError as exc:
        raise MissionFileError(path, exc.line, str(exc)) from None
    except mavwp.MAVWPError as exc:
        raise MissionFileError(path, 1, exc.message) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(path, None, str(exc)) from None
    items: list[MissionItem] = []
    for msg, line in zip(loader.wpoints, loader.lines, strict=True):
        try:
            items.append(MissionItem.from_message(msg))
        except MissionItemError as exc:
            raise MissionFileError(path, line, str(exc)) from None
    _validate(items, depth_limit_m, lambda exc: loader.lines[exc.seq], path)
    return items


def save_qgc_wpl(items: Iterable[MissionItem], path: str | Path) -> None:
    """Write ``items`` as QGC WPL 110 through mavwp (6 decimals: lat/lon to 1e-6 deg)."""
    loader = mavwp.MAVWPLoader()
    for i, item in enumerate(items):
        if item.seq != i:
            raise MissionFileError(path, None, f"item {i} has seq {item.seq} (must be {i})")
        scale = xy_scale(item.frame)
        loader.add(mavlink.MAVLink_mission_item_message(
            0, 0, item.seq, item.frame, item.command, item.current, item.autocontinue, item.param1,
            item.param2, item.param3, item.param4, item.x / scale, item.y / scale, item.z, item.mission_type))
    try:
        loader.save(str(path))
    except OSError as exc:
        raise MissionFileError(path, None, str(exc)) from None


_COMMAND_NAMES = {mavlink.MAV_CMD_NAV_WAYPOINT: "waypoint", mavlink.MAV_CMD_NAV_LOITER_TIME: "loiter",
                  mavlink.MAV_CMD_DO_CHANGE_SPEED: "speed", mavlink.MAV_CMD_NAV_LAND: "surface"}


def describe(item: MissionItem) -> str:
    """One line for people, e.g. ``2: waypoint depth 5.00 m hold 10.0 s (MAV_FRAME_LOCAL_NED)``."""
    frame = mavlink.enums["MAV_FRAME"].get(item.frame)
    frame_name = frame.name if frame is not None else f"frame {item.frame}"
    if item.seq == 0:
        return f"0: home ({frame_name})"
    kind = _COMMAND_NAMES.get(item.command)
    if kind is None:
        command = mavlink.enums["MAV_CMD"].get(item.command)
        return f"{item.seq}: {command.name if command is not None else item.command} (unsupported)"
    if kind == "speed":
        return f"{item.seq}: speed {item.param2:g} m/s"
    if kind == "surface":
        return f"{item.seq}: surface"
    depth_m = -item.z if item.frame in RELATIVE_ALT_FRAMES else item.z
    return f"{item.seq}: {kind} depth {depth_m:.2f} m hold {item.param1:g} s ({frame_name})"


# -- TOML ---------------------------------------------------------------------------------------

_ITEM_HEADER = re.compile(r'^[ \t]*\[\[[ \t]*"?mission"?[ \t]*\.[ \t]*"?item"?[ \t]*\]\]', re.MULTILINE)
_TOML_POSITION = re.compile(r"\(at line (\d+), column \d+\)")
_Fail = Callable[[str | None, str], NoReturn]


class _TomlLines:
    """Best-effort line numbers of ``[[mission.item]]`` tables and their keys."""

    def __init__(self, text: str, count: int) -> None:
        self.text = text
        starts = [m.start() for m in _ITEM_HEADER.finditer(text)]
        self.starts = starts if len(starts) == count else None

    def line(self, index: int, key: str | None = None) -> int | None:
        if self.starts is None:
            return None
        start = self.starts[index]
        end = self.starts[index + 1] if index + 1 < len(self.starts) else len(self.text)
        offset = start
        if key is not None:
            pattern = re.compile(rf'^[ \t]*"?{re.escape(key)}"?[ \t]*=', re.MULTILINE)
            found = pattern.search(self.text, start, end)
            if found:
                offset = found.start()
        return self.text.count("\n", 0, offset) + 1


def _number(table: Mapping[str, Any], key: str, fail: _Fail) -> float:
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(key, f"{key} must be a number, got {value!r}")
    return float(value)


def _toml_item(seq: int, table: Any, fail: _Fail) -> MissionItem:
    if not isinstance(table, Mapping):
        fail(None, "must be a table")
    raw_kind = table.get("kind")
    try:
        kind = ItemKind(raw_kind)
    except ValueError:
        choices = ", ".join(k.value for k in ItemKind)
        fail("kind" if "kind" in table else None, f"kind {raw_kind!r} is not one of {choices}")
    required, optional = _TOML_KEYS[kind]
    keys = set(table) - {"kind"}
    for key in sorted(keys - required - optional):
        fail(key, f"unknown key {key!r} for kind {kind.value!r}")
    for key in sorted(required - keys):
        fail(None, f"missing {key} for kind {kind.value!r}")
    values = {key: _number(table, key, fail) for key in keys}
    if kind is ItemKind.WAYPOINT:
        return waypoint_item(seq, values["depth_m"], values.get("hold_s", 0.0))
    if kind is ItemKind.LOITER:
        return loiter_item(seq, values["depth_m"], values["hold_s"])
    if kind is ItemKind.SPEED:
        return speed_item(seq, values["rate_m_s"])
    return surface_item(seq)


def loads_toml(text: str, path: str | Path = "<string>", *,
               depth_limit_m: float = math.inf) -> list[MissionItem]:
    """Items of a TOML depth mission (frame MAV_FRAME_LOCAL_NED), home first."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        found = _TOML_POSITION.search(str(exc))
        line = int(found.group(1)) if found else max(1, text.count("\n") + (not text.endswith("\n")))
        raise MissionFileError(path, line, f"TOML syntax: {_TOML_POSITION.sub('', str(exc)).strip()}") from None
    unknown = sorted(set(doc) - {"mission"})
    if unknown:
        raise MissionFileError(path, None, f"unknown top-level key {unknown[0]!r} (only [mission])")
    mission = doc.get("mission")
    if not isinstance(mission, Mapping):
        raise MissionFileError(path, None, "no [mission] table")
    extra = sorted(set(mission) - {"item"})
    if extra:
        raise MissionFileError(path, None, f"unknown key mission.{extra[0]} (only [[mission.item]])")
    tables = mission.get("item", [])
    if not isinstance(tables, list) or not tables:
        raise MissionFileError(path, None, "the mission has no [[mission.item]]")
    lines = _TomlLines(text, len(tables))
    items = [home_item()]
    for index, table in enumerate(tables):
        def fail(key: str | None, message: str, index: int = index) -> NoReturn:
            raise MissionFileError(path, lines.line(index, key), f"mission.item[{index}]: {message}")

        items.append(_toml_item(index + 1, table, fail))

    def line_of(exc: MissionItemError) -> int | None:
        return lines.line(exc.seq - 1, _RESULT_KEY.get(exc.result))

    try:
        decode_items(items, depth_limit_m)
    except MissionItemError as exc:
        raise MissionFileError(path, line_of(exc), f"mission.item[{exc.seq - 1}]: {exc.detail}"
                               f" ({exc.result.mav_name})") from None
    return items


def load_toml(path: str | Path, *, depth_limit_m: float = math.inf) -> list[MissionItem]:
    """Items of a TOML depth mission file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(path, None, str(exc)) from None
    return loads_toml(text, path, depth_limit_m=depth_limit_m)


def load_mission_file(path: str | Path, *, depth_limit_m: float = math.inf) -> list[MissionItem]:
    """Items of a ``.toml`` depth mission, or of a QGC WPL file (any other name)."""
    if Path(path).suffix.lower() == ".toml":
        return load_toml(path, depth_limit_m=depth_limit_m)
    return load_qgc_wpl(path, depth_limit_m=depth_limit_m)
