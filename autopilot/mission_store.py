"""The accepted mission on disk, so a restarted autopilot still has it (JSON, written atomically)."""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from autopilot.mission_items import MissionItem

MISSION_FILE_VERSION = 1


class MissionFileCorruptError(ValueError):
    """The saved mission file cannot be read back."""


def save_mission_file(path: Path, items: Sequence[MissionItem]) -> None:
    """Write ``items`` (home included) to ``path``: temp file in the same directory, then rename."""
    doc = {"version": MISSION_FILE_VERSION, "items": [dataclasses.asdict(item) for item in items]}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(doc, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_mission_file(path: Path) -> tuple[MissionItem, ...]:
    """The saved items; () when there is no file. A corrupt file raises (nothing silent)."""
    if not path.exists():
        return ()
    try:
        doc = json.loads(path.read_text())
        if doc.get("version") != MISSION_FILE_VERSION:
            raise ValueError(f"version {doc.get('version')!r}")
        return tuple(MissionItem(**item) for item in doc["items"])
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise MissionFileCorruptError(f"{path}: saved mission unreadable ({exc})") from None
