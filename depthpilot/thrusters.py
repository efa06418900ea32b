"""Thrust of a vehicle's vertical thrusters vs the normalized actuator command, both ways.

Shared by the simulator (command -> force, what the water gets) and the autopilot (desired force
-> command, through its own copy of the curve, which may be wrong: a testable mismatch). The HIL
command is the normalized actuator value in [-1, 1], as PX4 and ArduSub use it; positive pushes
the vehicle down (z + down). Two kinds:

* :class:`LinearThrust`: force = command x full scale (the paper's ideal thruster, 100 N);
* :class:`CurveThrust`: a table-driven thruster (the T200: Blue Robotics' published bollard thrust
  vs ESC PWM at 10-20 V, ``depthpilot/components/t200-2019.csv``). The command maps to PWM as
  ArduSub's motor mixer does, ``PWM = 1500 + 400 u`` (AP_Motors6DOF ``calc_thrust_to_pwm``); PWM
  within the ESC's signal deadband (+-25 us of 1500, Blue Robotics Basic ESC) gives nothing; the
  force at a supply voltage is the published force, linear in PWM between the table's 4 us points
  and linear in voltage between its sheets, times the number of vertical thrusters. The curve is
  asymmetric (forward 5.25 kgf, reverse 4.07 kgf at 16 V) and has a zero band (1468-1532 us at
  16 V, where the table drops rotation below 300 RPM to zero).

Mounting: a vertical T200 is taken to push the vehicle *down* when run forward (PWM > 1500), so a
positive (down) command is the stronger direction. This follows ArduSub's vectored frames, whose
vertical motors have throttle factor -1 (a climb drives them below 1500 us) with the default
``MOT_n_DIRECTION = 1`` (docs/vehicles.md).

The inverse, :meth:`CurveThrust.command_for`, inverts the same curve at the model's voltage and
jumps the zero band (deadband compensation: a small nonzero demand gets the first PWM that gives
it). Pure Python on lists: the autopilot inverts once per control step.
"""

from __future__ import annotations

import bisect
import csv
import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Protocol

KGF_N = 9.80665
"""Newtons per kilogram-force (the table's unit)."""
PWM_NEUTRAL_US = 1500.0
PWM_SPAN_US = 400.0
"""ArduSub: ``PWM = 1500 + 400 thrust`` for a normalized thrust in [-1, 1] (MOT_PWM_MIN/MAX 1100/1900)."""
ESC_DEADBAND_US = 25.0
"""Blue Robotics Basic ESC: signal deadband +-25 us centred on 1500 us (bluerobotics.github.io bescr3)."""


DEADBAND_MARGIN_US = 1e-3
"""How far past the deadband's edge the inverse puts a demand smaller than the first force past it
(us): far above the float32 rounding of the command (3e-6 us near the edge)."""


class ThrusterKind(enum.Enum):
    """How the heave command becomes force."""

    LINEAR = "linear"
    """Force = command x full scale (ideal, symmetric: the paper's)."""
    CURVE = "curve"
    """A published thrust table at a supply voltage (:class:`CurveThrust`)."""


class ThrustMap(Protocol):
    """Normalized command <-> total heave force of the vertical thrusters (N, + down)."""

    @property
    def max_down_n(self) -> float:
        """The largest force pushing down (N, > 0)."""

    @property
    def max_up_n(self) -> float:
        """The largest force pushing up, as a magnitude (N, > 0)."""

    def thrust_n(self, command: float) -> float:
        """The steady force for ``command`` in [-1, 1] (clipped)."""

    def command_for(self, thrust_n: float) -> float:
        """The command in [-1, 1] whose steady force is ``thrust_n`` (clipped to what is possible)."""


@dataclass(frozen=True, slots=True)
class LinearThrust:
    """Force = command x ``full_scale_n``: ideal, symmetric, instantaneous (the paper's thruster)."""

    full_scale_n: float

    @property
    def max_down_n(self) -> float:
        return self.full_scale_n

    @property
    def max_up_n(self) -> float:
        return self.full_scale_n

    def thrust_n(self, command: float) -> float:
        return max(-1.0, min(1.0, command)) * self.full_scale_n

    def command_for(self, thrust_n: float) -> float:
        return max(-1.0, min(1.0, thrust_n / self.full_scale_n))


@dataclass(frozen=True, slots=True)
class ThrustTable:
    """A published thruster table: per supply voltage (sorted), force (N) at PWM points (us)."""

    name: str
    supply_v: tuple[float, ...]
    pwm_us: tuple[float, ...]
    """The PWM grid every sheet shares (increasing)."""
    thrust_n: tuple[tuple[float, ...], ...]
    """One row per supply voltage, one force per PWM point (N, + = forward)."""
    current_a: tuple[tuple[float, ...], ...]

    def sheet(self, supply_v: float) -> tuple[list[float], list[float]]:
        """(force, current) per PWM point at ``supply_v``: linear between the two nearest sheets."""
        v = self.supply_v
        if not v[0] <= supply_v <= v[-1]:
            raise ValueError(f"supply voltage {supply_v:g} V outside the {self.name} table's "
                             f"{v[0]:g}-{v[-1]:g} V")
        i = min(bisect.bisect_right(v, supply_v), len(v) - 1)
        lo, hi = i - 1, i
        w = (supply_v - v[lo]) / (v[hi] - v[lo])
        force = [a + w * (b - a) for a, b in zip(self.thrust_n[lo], self.thrust_n[hi], strict=True)]
        current = [a + w * (b - a) for a, b in zip(self.current_a[lo], self.current_a[hi], strict=True)]
        return force, current


@functools.cache
def load_table(name: str) -> ThrustTable:
    """A shipped thruster table by name (``t200-2019``: ``depthpilot/components/t200-2019.csv``)."""
    path = resources.files("depthpilot") / "components" / f"{name}.csv"
    if not path.is_file():
        raise ValueError(f"unknown thruster table {name!r}")
    rows: dict[float, list[tuple[float, float, float]]] = {}
    with path.open() as fh:
        for row in csv.DictReader(line for line in fh if not line.startswith("#")):
            rows.setdefault(float(row["supply_v"]), []).append(
                (float(row["pwm_us"]), float(row["thrust_kgf"]) * KGF_N, float(row["current_a"])))
    volts = tuple(sorted(rows))
    grids = {tuple(p for p, _, _ in sorted(rows[v])) for v in volts}
    if len(grids) != 1:
        raise ValueError(f"{name}: the sheets do not share one PWM grid")
    (grid,) = grids
    return ThrustTable(name, volts, grid, tuple(tuple(f for _, f, _ in sorted(rows[v])) for v in volts),
                       tuple(tuple(c for _, _, c in sorted(rows[v])) for v in volts))


def _monotone_branch(pwm: Sequence[float], force: Sequence[float], start: int, step: int
                     ) -> tuple[list[float], list[float], list[float]]:
    """From the neutral index ``start`` outwards (``step`` +1 forward, -1 reverse): the PWM points,
    the running maximum of |force| (what an inverse can reach, monotone: it is searched) and |force|
    itself (where the curve crosses a value first: it is interpolated)."""
    p_out, f_out, a_out, best = [], [], [], 0.0
    i = start
    while 0 <= i < len(pwm):
        best = max(best, abs(force[i]))
        p_out.append(pwm[i])
        f_out.append(best)
        a_out.append(abs(force[i]))
        i += step
    return p_out, f_out, a_out


class CurveThrust:
    """``count`` table-driven thrusters at ``supply_v`` volts on one command (module docstring)."""

    def __init__(self, table: ThrustTable, supply_v: float, *, count: int = 1,
                 deadband_us: float = ESC_DEADBAND_US) -> None:
        if count < 1:
            raise ValueError("count must be >= 1")
        self.table, self.supply_v, self.count, self.deadband_us = table, supply_v, count, deadband_us
        force, self._current = table.sheet(supply_v)
        self._pwm = list(table.pwm_us)
        self._force = [count * f for f in force]
        neutral = bisect.bisect_left(self._pwm, PWM_NEUTRAL_US)
        if self._pwm[neutral] != PWM_NEUTRAL_US:
            raise ValueError(f"{table.name}: no point at {PWM_NEUTRAL_US:g} us")
        self._fwd = _monotone_branch(self._pwm, self._force, neutral, 1)
        self._rev = _monotone_branch(self._pwm, self._force, neutral, -1)
        self._max_down = self._fwd[1][-1]
        self._max_up = self._rev[1][-1]

    @property
    def max_down_n(self) -> float:
        return self._max_down

    @property
    def max_up_n(self) -> float:
        return self._max_up

    def pwm_us(self, command: float) -> float:
        """The ESC pulse for ``command`` (ArduSub's mapping, clipped to 1100-1900 us)."""
        return PWM_NEUTRAL_US + PWM_SPAN_US * max(-1.0, min(1.0, command))

    def _at(self, values: list[float], pwm: float) -> float:
        p = self._pwm
        if abs(pwm - PWM_NEUTRAL_US) <= self.deadband_us:
            return 0.0
        i = min(max(bisect.bisect_right(p, pwm) - 1, 0), len(p) - 2)
        w = (pwm - p[i]) / (p[i + 1] - p[i])
        return values[i] + w * (values[i + 1] - values[i])

    def thrust_n(self, command: float) -> float:
        """The steady total force (N, + down) for ``command`` (NaN as 0)."""
        if not math.isfinite(command):
            return 0.0
        return self._at(self._force, self.pwm_us(command))

    def current_a(self, command: float) -> float:
        """The supply current of all ``count`` thrusters at ``command`` (A, from the table)."""
        return self.count * self._at(self._current, self.pwm_us(command)) if math.isfinite(command) else 0.0

    def command_for(self, thrust_n: float) -> float:
        """The command whose force is ``thrust_n``: 0 for 0, else the PWM on the forward (down) or
        reverse (up) branch that gives it first, past the zero band; beyond the maximum, the PWM of the
        maximum."""
        if not math.isfinite(thrust_n) or thrust_n == 0.0:
            return 0.0
        pwm, reach, force = self._fwd if thrust_n > 0.0 else self._rev
        target = abs(thrust_n)
        if target >= reach[-1]:  # the strongest point (not always full command: 12 V reverse peaks at 1104 us)
            return (pwm[bisect.bisect_left(reach, reach[-1])] - PWM_NEUTRAL_US) / PWM_SPAN_US
        # The first point whose running maximum reaches the target: there the curve itself rises from
        # below the target (force[j - 1] <= reach[j - 1] < target) to force[j] = reach[j] >= target,
        # its first crossing; interpolated on the curve, so thrust_n(command_for(F)) = F.
        j = bisect.bisect_left(reach, target)
        f0, f1 = force[j - 1], force[j]
        p = pwm[j - 1] + (target - f0) / (f1 - f0) * (pwm[j] - pwm[j - 1])
        # A PWM inside the ESC's deadband gives nothing: the smallest force there is, just past its
        # edge (with room for the wire's float32 rounding of the command).
        past = self.deadband_us + DEADBAND_MARGIN_US
        if abs(p - PWM_NEUTRAL_US) < past:
            p = PWM_NEUTRAL_US + math.copysign(past, thrust_n)
        return (p - PWM_NEUTRAL_US) / PWM_SPAN_US


class ScaledThrust:
    """Another map's force times ``gain_down`` where it pushes down and ``gain_up`` where it pushes
    up: a thruster stronger or weaker than its published curve (wear, a prop guard, another prop,
    a battery's actual voltage), and a forward/reverse asymmetry the curve does not have. What
    ``depthpilot-ground identify`` measures (docs/identification.md)."""

    def __init__(self, base: ThrustMap, gain_down: float, gain_up: float) -> None:
        if not (gain_down > 0.0 and gain_up > 0.0 and math.isfinite(gain_down) and math.isfinite(gain_up)):
            raise ValueError("thrust gains must be finite and > 0")
        self.base, self.gain_down, self.gain_up = base, gain_down, gain_up

    @property
    def max_down_n(self) -> float:
        return self.base.max_down_n * self.gain_down

    @property
    def max_up_n(self) -> float:
        return self.base.max_up_n * self.gain_up

    def thrust_n(self, command: float) -> float:
        f = self.base.thrust_n(command)
        return f * (self.gain_down if f > 0.0 else self.gain_up)

    def command_for(self, thrust_n: float) -> float:
        if not math.isfinite(thrust_n) or thrust_n == 0.0:
            return 0.0
        return self.base.command_for(thrust_n / (self.gain_down if thrust_n > 0.0 else self.gain_up))


def scaled(base: ThrustMap, gain_down: float = 1.0, gain_up: float = 1.0) -> ThrustMap:
    """``base`` with the gains (:class:`ScaledThrust`), or ``base`` itself when both are 1."""
    if gain_down == 1.0 and gain_up == 1.0:
        return base
    return ScaledThrust(base, gain_down, gain_up)
