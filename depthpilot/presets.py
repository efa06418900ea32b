"""Named presets shipped with the package (TOML files with [scenarios], [sitl], [autopilot])."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from depthpilot.config import ConfigError, load_toml

PRESETS = ("paper", "tuned")


def preset_document(name: str) -> dict[str, Any]:
    """The parsed TOML of preset ``name``."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    with resources.as_file(resources.files("depthpilot") / "presets" / f"{name}.toml") as path:
        return load_toml(Path(path))


def config_document(preset: str | None, path: Path | None) -> dict[str, Any]:
    """A config document from ``--preset`` and/or ``--config`` (the file's tables override)."""
    doc: dict[str, Any] = preset_document(preset) if preset else {}
    if path is not None:
        _merge(doc, load_toml(path))
    return doc


def _merge(base: dict[str, Any], top: dict[str, Any]) -> None:
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = value
