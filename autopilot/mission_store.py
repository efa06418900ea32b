"""The accepted mission on disk, so a restarted autopilot still has it (JSON, written durably).

Format: ``{"version": 1, "items": [{MissionItem fields}, ...]}`` (home included). Writes go
through :func:`depthpilot.files.write_json_atomic`: a failure raises
:class:`~depthpilot.files.PersistError` and leaves the old file. An unreadable file (empty,
truncated, not JSON, the wrong shape or version, unknown fields, a directory, no permission)
raises :class:`MissionFileCorruptError`; the autopilot then starts without a mission and sets
the file aside (:func:`set_aside`), docs/missions.md.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from depthpilot.files import write_json_atomic
from depthpilot.missions import MissionItem, MissionItemError

MISSION_FILE_VERSION = 1


class MissionFileCorruptError(ValueError):
    """The saved mission file cannot be read back (the message names the file and why)."""


def set_aside(path: Path) -> Path:
    """Rename an unreadable saved mission to ``<name>.corrupt`` (replacing an older one), so a
    restart starts clean and the bytes stay for inspection; returns the new path."""
    target = path.with_name(path.name + ".corrupt")
    if target.is_dir() and not target.is_symlink():
        shutil.rmtree(target)
    elif target.exists() or target.is_symlink():
        target.unlink()  # os.replace cannot put a directory over a file
    os.replace(path, target)
    return target


def save_mission_file(path: Path, items: Sequence[MissionItem]) -> None:
    """Write ``items`` (home included) to ``path``; raises PersistError, the old file kept."""
    write_json_atomic(path, {"version": MISSION_FILE_VERSION,
                             "items": [dataclasses.asdict(item) for item in items]})


def load_mission_file(path: Path) -> tuple[MissionItem, ...]:
    """The saved items; () when there is no file. Anything unreadable raises (nothing silent)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return ()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise MissionFileCorruptError(f"{path}: saved mission unreadable ({reason})") from None
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise MissionFileCorruptError(f"{path}: saved mission is not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("version") != MISSION_FILE_VERSION:
        raise MissionFileCorruptError(f"{path}: expected an object with version {MISSION_FILE_VERSION}")
    unknown = sorted(set(doc) - {"version", "items"})
    if unknown:
        raise MissionFileCorruptError(f"{path}: unknown field(s) {', '.join(map(repr, unknown))}")
    raw = doc.get("items")
    if not isinstance(raw, list) or not all(isinstance(item, dict) for item in raw):
        raise MissionFileCorruptError(f"{path}: expected 'items', a list of objects")
    try:
        return tuple(MissionItem(**item) for item in raw)
    except (TypeError, ValueError, MissionItemError) as exc:
        raise MissionFileCorruptError(f"{path}: bad saved item ({exc})") from None
