"""The accepted mission on disk, so a restarted autopilot still has it (JSON, written durably).

Format: ``{"version": 1, "items": [{MissionItem fields}, ...]}`` (home included). Writes go
through :func:`depthpilot.files.write_json_atomic`: a failure raises
:class:`~depthpilot.files.PersistError` and leaves the old file.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

from depthpilot.files import write_json_atomic
from depthpilot.missions import MissionItem, MissionItemError

MISSION_FILE_VERSION = 1


class MissionFileCorruptError(ValueError):
    """The saved mission file cannot be read back (the message names the file and why)."""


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
        raise MissionFileCorruptError(f"{path}: saved mission unreadable ({exc})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileCorruptError(f"{path}: saved mission is not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("version") != MISSION_FILE_VERSION:
        raise MissionFileCorruptError(f"{path}: expected an object with version {MISSION_FILE_VERSION}")
    raw = doc.get("items")
    if not isinstance(raw, list) or not all(isinstance(item, dict) for item in raw):
        raise MissionFileCorruptError(f"{path}: expected 'items', a list of objects")
    try:
        return tuple(MissionItem(**item) for item in raw)
    except (TypeError, ValueError, MissionItemError) as exc:
        raise MissionFileCorruptError(f"{path}: bad saved item ({exc})") from None
