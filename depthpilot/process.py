"""Shared process plumbing for the console scripts: signals to a stop flag, one-line errors."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from types import FrameType


def on_termination(stop: Callable[[], None]) -> None:
    """Call ``stop`` on SIGINT/SIGTERM so the main loop can finish its step and exit cleanly."""

    def handler(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        stop()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def fail(prog: str, message: str, code: int = 1) -> int:
    """Print ``prog: message`` on stderr and return ``code`` (the CLI exits with it)."""
    print(f"{prog}: {message}", file=sys.stderr)
    return code
