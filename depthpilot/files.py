"""Durable writes of the small state files a vehicle keeps (parameters, mission).

:func:`write_json_atomic` writes a temporary file in the target's directory, fsyncs it, renames
it over the target and fsyncs the directory, so after a crash or power cut the file holds either
the old or the new document, never a mix. Any failure raises :class:`PersistError` naming the
file, and leaves the old file in place. The directory must exist (it is not created: a missing
state directory is a configuration error to report, not to paper over).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any


class PersistError(OSError):
    """A state file could not be written; the message names the file and the reason."""


def write_json_atomic(path: Path, doc: Any) -> None:
    """Write ``doc`` as JSON to ``path`` durably (module docstring); raises :class:`PersistError`."""
    text = json.dumps(doc, indent=2) + "\n"
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = None
        _fsync_dir(path.parent)
    except OSError as exc:
        raise PersistError(f"{path}: cannot write: {exc.strerror or exc}") from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
