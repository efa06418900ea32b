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
    """Write ``doc`` as JSON to ``path`` durably (module docstring); raises :class:`PersistError`.

    If syncing the directory fails after the rename, the previous contents are put back (or the
    new file removed) before raising, so a refused write never leaves the new document in place.
    """
    text = json.dumps(doc, indent=2) + "\n"
    try:
        previous: bytes | None = path.read_bytes()
    except OSError:
        previous = None  # absent (or unreadable: then it is replaced, which is the point)
    try:
        _replace(path, text.encode("utf-8"))
        try:
            _fsync_dir(path.parent)
        except OSError:
            with contextlib.suppress(OSError):
                if previous is None:
                    path.unlink()
                else:
                    _replace(path, previous)
            raise
    except OSError as exc:
        raise PersistError(f"{path}: cannot write: {exc.strerror or exc}") from None


def _replace(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync it and rename it over ``path``."""
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = None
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
