"""Shared process plumbing for the console scripts: signals to a stop flag, one-line errors."""

from __future__ import annotations

import gc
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


def freeze_startup_heap() -> None:
    """Move every object start-up made (modules, the dialect's message classes, configs) out of
    the garbage collector's generations, just before the main loop (``gc.freeze``).

    The loop's periodic collections then scan only what the loop allocates, not the objects that
    live for the whole process (a process that imported numpy, scipy and pymavlink has hundreds
    of thousands): each collection is a stall of the lockstep exchange it lands in
    (docs/benchmarks.md). Objects are still freed by reference counting; only cycles among the
    frozen ones would never be collected, and start-up leaves none that matter.
    """
    gc.collect()
    gc.freeze()
