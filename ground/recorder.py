"""Record every frame of one vehicle (or all of them) from Zenoh into a tlog.

Library code: no printing. Progress goes to an optional ``status(line)`` callback (the CLI shows
it in a live line); the result is returned as a :class:`RecordResult`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from depthpilot.dialect import mavlink
from depthpilot.frames import frame_header
from depthpilot.wire import GROUND_COMPID, GROUND_SYSID
from depthpilot.zenoh_link import ZenohGroundEndpoint, ZenohOptions, open_session
from ground.tlog import TlogWriter

STATUS_EVERY_S = 0.25


@dataclass(frozen=True, slots=True)
class RecordResult:
    """What a recording wrote: frames, their rate (1/s), MAVLink sequence gaps, non-frames,
    wall duration (s) and the longest time without a frame (s)."""

    frames: int
    rate_hz: float
    lost: int
    bad: int
    duration_s: float
    longest_silence_s: float


def record_tlog(options: ZenohOptions, path: Path, *, sysid: int | None, duration_s: float | None = None,
                stop: Callable[[], bool] | None = None, stop_after: Callable[[bytes], bool] | None = None,
                ready: Callable[[], None] | None = None,
                status: Callable[[str], None] | None = None) -> RecordResult:
    """Write every frame of vehicle ``sysid`` (all vehicles when None) to ``path``.

    Stops when ``duration_s`` (wall) passes, ``stop()`` is true, or right after writing a frame
    for which ``stop_after(frame)`` holds. ``ready()`` is called once subscribed; ``status`` gets
    a progress line every 0.25 s. Ctrl-C ends the recording cleanly (the file is closed).
    """
    session = open_session(options)
    link = ZenohGroundEndpoint(options, sysid=sysid, src_sysid=GROUND_SYSID, src_compid=GROUND_COMPID,
                               session=session)
    writer = TlogWriter(path)
    if ready is not None:
        ready()
    start = time.monotonic()
    end = start + duration_s if duration_s else float("inf")
    last_frame: float | None = None
    longest = 0.0

    def line() -> str:
        c = writer.counter
        elapsed = max(1e-9, time.monotonic() - start)
        return (f"{path}: {c.frames} frames, {c.frames / elapsed:.0f} frames/s, {c.lost} lost (sequence "
                f"gaps), {writer.bad} bad, longest silence {longest:.2f} s")

    try:
        last_status = 0.0
        finished = False
        while not finished and time.monotonic() < end and not (stop is not None and stop()):
            for _, frame in link.samples(0.05):
                writer.write(frame)
                arrived = time.monotonic()
                if last_frame is not None:
                    longest = max(longest, arrived - last_frame)
                last_frame = arrived
                if stop_after is not None and stop_after(frame):
                    finished = True
                    break
            now = time.monotonic()
            if status is not None and now - last_status > STATUS_EVERY_S:
                status(line())
                last_status = now
        if not finished:
            for _, frame in link.samples(0.0):
                writer.write(frame)
    except KeyboardInterrupt:
        pass
    finally:
        writer.close()
        link.close()
        session.close()
    elapsed = time.monotonic() - start
    c = writer.counter
    return RecordResult(frames=c.frames, rate_hz=c.frames / elapsed if elapsed else 0.0, lost=c.lost,
                        bad=writer.bad, duration_s=elapsed, longest_silence_s=longest)


class RecordingError(RuntimeError):
    """A background recording did not start or did not finish in time."""


class BackgroundRecording:
    """:func:`record_tlog` in a thread, for flights scripted from the same process.

    :meth:`start` returns once subscribed. :meth:`finish` arms the stop: the recording ends right
    after the next COMMAND_ACK it writes, so the caller sends any command afterwards and, Zenoh
    keeping one publisher's order, everything the vehicle sent before that ACK is in the file.
    """

    def __init__(self, options: ZenohOptions, path: Path, *, sysid: int | None,
                 timeout_s: float = 600.0) -> None:
        self._finishing = threading.Event()
        self._cancelled = threading.Event()
        self._subscribed = threading.Event()
        self._result: list[RecordResult] = []
        self._thread = threading.Thread(target=lambda: self._result.append(record_tlog(
            options, path, sysid=sysid, duration_s=timeout_s, ready=self._subscribed.set,
            stop=self._cancelled.is_set, stop_after=self._is_stop)), daemon=True)

    def _is_stop(self, frame: bytes) -> bool:
        header = frame_header(frame)
        return (self._finishing.is_set() and header is not None
                and header.msgid == mavlink.MAVLINK_MSG_ID_COMMAND_ACK)

    def start(self, timeout_s: float = 30.0) -> None:
        self._thread.start()
        if not self._subscribed.wait(timeout_s):
            raise RecordingError("timeout: the recording did not subscribe")

    def finish(self) -> None:
        """Stop after the next COMMAND_ACK (send a command after this call)."""
        self._finishing.set()

    def cancel(self, timeout_s: float = 5.0) -> None:
        """Stop now (an interrupted flight) and wait up to ``timeout_s`` for the thread to close
        its session: a session left open in a thread can hold up the interpreter's exit."""
        self._cancelled.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)

    def join(self, timeout_s: float = 60.0) -> RecordResult:
        self._thread.join(timeout_s)
        if not self._result:
            raise RecordingError("timeout: the recording did not finish")
        return self._result[0]
