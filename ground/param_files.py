"""Parameter files a ground station sends: ``NAME VALUE`` lines (MAVProxy's ``param save`` /
``param load``, ArduPilot ``.parm``), QGroundControl's tab-separated ``.params`` rows
(``sysid compid NAME VALUE type``), or ``--params-file`` / ``tune``'s JSON (``{"version": 1,
"params": {...}}``). Pure: reads the one file."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from ground.vehicle import GroundError

_NAME = re.compile(r"^[A-Z0-9_]{1,16}$")


def load_param_file(path: Path) -> dict[str, float]:
    """NAME -> value, in file order; GroundError with the line for anything else."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GroundError(f"{path}: {getattr(exc, 'strerror', None) or exc}") from None
    if path.suffix == ".json":
        try:
            doc = json.loads(text)
        except ValueError as exc:
            raise GroundError(f"{path}: not valid JSON: {exc}") from None
        if not isinstance(doc, dict) or doc.get("version") != 1 or not isinstance(doc.get("params"), dict):
            raise GroundError(f'{path}: expected {{"version": 1, "params": {{NAME: value}}}}')
        items = [(str(k), v) for k, v in doc["params"].items()]
        out = {}
        for name, value in items:
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise GroundError(f"{path}: {name}: expected a finite number, got {value!r}")
            out[_check(name, path, 0)] = float(value)
        return out
    out = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f for f in re.split(r"[\s,]+", line) if f]
        if len(fields) == 5 and fields[0].isdigit() and fields[1].isdigit():  # QGC: sysid compid NAME VALUE
            fields = fields[2:4]
        if len(fields) != 2:
            raise GroundError(f"{path}:{n}: expected 'NAME VALUE', got {raw.strip()!r}")
        try:
            value = float(fields[1])
        except ValueError:
            raise GroundError(f"{path}:{n}: {fields[1]!r} is not a number") from None
        if not math.isfinite(value):
            raise GroundError(f"{path}:{n}: {fields[1]!r} is not finite")
        out[_check(fields[0], path, n)] = value
    if not out:
        raise GroundError(f"{path}: no parameter in it")
    return out


def _check(name: str, path: Path, line: int) -> str:
    name = name.upper()
    if not _NAME.match(name):
        raise GroundError(f"{path}{':' + str(line) if line else ''}: {name!r} is not a parameter name")
    return name
