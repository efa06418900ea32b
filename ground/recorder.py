"""Record every frame of one vehicle (or all of them) from Zenoh into a tlog.

Library code: no printing. Progress goes to an optional ``status(line)`` callback (the CLI shows
it in a live line); the result is returned as a :class:`RecordResult`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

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
