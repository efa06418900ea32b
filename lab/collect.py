"""Receive MAVLink from a plain endpoint and wait on conditions over what arrived."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from depthpilot.link import open_endpoint
from depthpilot.wire import GROUND_COMPID, GROUND_SYSID


class MavCollector:
    """Keeps every valid message received on ``url`` (with its wall arrival time)."""

    def __init__(self, url: str) -> None:
        self.endpoint = open_endpoint(url, sysid=GROUND_SYSID, compid=GROUND_COMPID)
        self.messages: list[Any] = []
        self.arrivals: list[float] = []

    def pump(self, timeout_s: float) -> int:
        """Receive for at most ``timeout_s``; returns how many messages arrived."""
        n = 0
        if self.endpoint.wait(timeout_s):
            for msg in self.endpoint.poll():
                self.messages.append(msg)
                self.arrivals.append(time.monotonic())
                n += 1
        return n

    def wait_for(self, predicate: Callable[[Any], bool], timeout_s: float, *,
                 since: int | None = None) -> Any | None:
        """First message for which ``predicate`` holds among those received from index ``since``
        (default: from now on), waiting up to ``timeout_s``; None on timeout."""
        start = len(self.messages) if since is None else since
        deadline = time.monotonic() + timeout_s
        while True:
            for msg in self.messages[start:]:
                if predicate(msg):
                    return msg
            start = len(self.messages)
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self.pump(min(remaining, 0.1))

    def of_type(self, mtype: str) -> list[Any]:
        return [m for m in self.messages if m.get_type() == mtype]

    def close(self) -> None:
        self.endpoint.close()
