"""Bounded random disturbance force d of eq. (1), seeded and reproducible.

d is uniform in [-amplitude, +amplitude] N, held for ``hold_s`` (a zero-order hold, like
Simulink's Uniform Random Number block whose default sample time is 0.1 s), and is non-zero only
for ``start_s <= t < stop_s`` (paper: 15 s to 35 s). The k-th held value is the k-th draw of a
generator seeded with ``seed``, so d(t) depends only on t and the seed, never on step rates.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from depthpilot.config import require


@dataclass(frozen=True, kw_only=True, slots=True)
class DisturbanceParams:
    """Disturbance window, bound and hold interval."""

    amplitude_n: float = 1.0
    """Bound of |d| (N); 0 disables."""
    hold_s: float = 0.1
    """Time each random value is held (s)."""
    start_s: float = 15.0
    """Start of the active window (s)."""
    stop_s: float = 35.0
    """End of the active window (s); inf keeps it on."""
    seed: int = 0
    """Seed of the draws."""

    def __post_init__(self) -> None:
        require(self.amplitude_n >= 0 and math.isfinite(self.amplitude_n),
                "amplitude_n must be finite and >= 0")
        require(self.hold_s > 0, "hold_s must be > 0")
        require(self.start_s >= 0, "start_s must be >= 0")
        require(self.stop_s >= self.start_s, "stop_s must be >= start_s")
        require(self.seed >= 0, "seed must be >= 0")


class Disturbance:
    """d(t) (N): piecewise constant, uniform, bounded."""

    _BLOCK = 1024

    def __init__(self, params: DisturbanceParams) -> None:
        self.params = params
        self._rng = np.random.default_rng(params.seed)
        self._values: list[float] = []

    def force_n(self, time_s: float) -> float:
        """Disturbance force at ``time_s`` (N)."""
        p = self.params
        if p.amplitude_n == 0.0 or not (p.start_s <= time_s < p.stop_s):
            return 0.0
        index = int((time_s - p.start_s) / p.hold_s + 1e-9)
        while index >= len(self._values):
            block = self._rng.uniform(-p.amplitude_n, p.amplitude_n, self._BLOCK)
            self._values.extend(block.tolist())
        return self._values[index]

    def _slot(self, time_s: float) -> int:
        """Which held value applies at ``time_s``: -1 before the window, the hold index inside it,
        ``sys.maxsize`` after it. Non-decreasing in time (every operation is monotone)."""
        p = self.params
        if time_s < p.start_s:
            return -1
        if time_s >= p.stop_s:
            return sys.maxsize
        return int((time_s - p.start_s) / p.hold_s + 1e-9)

    def segment(self, tick: int, rate_hz: float) -> tuple[float, int]:
        """``(d, end)``: d = :meth:`force_n` at ``tick / rate_hz`` and the first tick > ``tick`` at
        which it may change (``sys.maxsize`` if never): the value holds, bit for bit, over
        ``[tick, end)``. The physics loop reads d once per hold interval instead of every tick.
        """
        value = self.force_n(tick / rate_hz)
        p = self.params
        slot = self._slot(tick / rate_hz)
        if p.amplitude_n == 0.0 or slot == sys.maxsize:
            return value, sys.maxsize
        # The change is near the next boundary: try there first, search if that guess misses.
        boundary_s = p.start_s if slot < 0 else min(p.start_s + (slot + 1) * p.hold_s, p.stop_s)
        guess_tick = boundary_s * rate_hz
        if guess_tick < sys.maxsize:  # also False for inf (an infinite hold)
            guess = max(tick + 1, math.ceil(guess_tick))
            if self._slot((guess - 1) / rate_hz) == slot != self._slot(guess / rate_hz):
                return value, guess
        lo, step = tick, 1  # slot(lo) == slot; find hi with slot(hi) != slot, then bisect
        while True:
            hi = tick + step
            if hi >= sys.maxsize:
                return value, sys.maxsize
            if self._slot(hi / rate_hz) != slot:
                break
            lo, step = hi, 2 * step
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self._slot(mid / rate_hz) == slot:
                lo = mid
            else:
                hi = mid
        return value, hi
