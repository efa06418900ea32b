"""DEBUG_FLOAT_ARRAY layouts: the 'ctrl' telemetry and the simulator's 'sim_truth', by field name.

A :class:`ArrayLayout` is a name, an array id and a tuple of field names; :meth:`~ArrayLayout.encode`
and :meth:`~ArrayLayout.decode` are generated from the tuple, so no code builds an array by
position. Values travel as float32 (beyond its range as +-inf, never an error); unused
trailing slots are 0. A layout is identified by
(name, array_id): a changed layout gets a new id, and readers keep decoding the old ones.

The 'ctrl' layout has a ``controller`` field (the controller kind's code, see
:mod:`depthpilot.kinds`) and ``INTERNAL_SLOTS`` slots ``internal_0``..: the controller's own
internals, whose names and units depend on its kind (docs/protocol.md lists them per kind).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from depthpilot.dialect import MAX_PAYLOAD_FLOATS
from depthpilot.wire import packable


@dataclass(frozen=True)
class ArrayLayout:
    """One DEBUG_FLOAT_ARRAY layout: ``data[i]`` is field ``fields[i]``."""

    name: str
    array_id: int
    fields: tuple[str, ...]
    description: str = ""

    def __post_init__(self) -> None:
        if len(self.fields) > MAX_PAYLOAD_FLOATS or len(set(self.fields)) != len(self.fields):
            raise ValueError(f"layout {self.name}: at most {MAX_PAYLOAD_FLOATS} distinct fields")
        if not 0 < len(self.name.encode()) <= 10:
            raise ValueError(f"layout name {self.name!r}: DEBUG_FLOAT_ARRAY.name is char[10]")

    @property
    def wire_name(self) -> bytes:
        """DEBUG_FLOAT_ARRAY.name."""
        return self.name.encode()

    def index(self, field: str) -> int:
        """Position of ``field`` in ``data``."""
        return self.fields.index(field)

    def encode(self, values: Mapping[str, float]) -> list[float]:
        """``data`` (58 floats) from a mapping of every field name to its value."""
        missing = set(self.fields) - set(values)
        extra = set(values) - set(self.fields)
        if missing or extra:
            raise ValueError(f"layout {self.name}: missing {sorted(missing)}, unknown {sorted(extra)}")
        padding = [0.0] * (MAX_PAYLOAD_FLOATS - len(self.fields))
        return [packable(float(values[f])) for f in self.fields] + padding

    def encode_row(self, row: Sequence[float]) -> list[float]:
        """``data`` from values already in field order (the hot path)."""
        if len(row) != len(self.fields):
            raise ValueError(f"layout {self.name}: {len(row)} values for {len(self.fields)} fields")
        return [*map(packable, row), *([0.0] * (MAX_PAYLOAD_FLOATS - len(row)))]

    def decode(self, data: Sequence[float]) -> dict[str, float]:
        """Field name -> value of a received ``data`` (missing trailing values as NaN)."""
        return {f: float(data[i]) if i < len(data) else math.nan for i, f in enumerate(self.fields)}

    def columns(self, data: Any) -> dict[str, Any]:
        """Field name -> column of a 2-D array of ``data`` rows (numpy, one row per message)."""
        return {f: data[:, i] for i, f in enumerate(self.fields)}


INTERNAL_SLOTS = 8
"""Slots of the 'ctrl' layout for a controller's internals (named per kind, docs/protocol.md)."""

CTRL = ArrayLayout(
    "ctrl", 3,
    ("thrust_n", "thrust_demand_n", "depth_est_m", "rate_est_m_s", "accel_est_m_s2", "depth_ref_m",
     "rate_ref_m_s", "accel_ref_m_s2", "mode", "failsafe", "var_depth_m2", "var_rate_m2_s2",
     "var_accel_m2_s4", "controller", "estimator", *(f"internal_{i}" for i in range(INTERNAL_SLOTS))),
    "autopilot -> ground: thrust (commanded and before saturation, N), estimate, the mission "
    "reference (not the governor's plan), mode and failsafe numbers, the estimator covariance "
    "diagonal, controller and estimator codes, the controller's internals. NaN where not flying.")

CTRL_V1 = ArrayLayout(
    "ctrl", 2,
    ("thrust_n", "s", "s_dot", "k1", "k2", "theta1", "theta2", "depth_est_m", "rate_est_m_s",
     "accel_est_m_s2", "depth_ref_m", "rate_ref_m_s", "accel_ref_m_s2", "mode", "failsafe",
     "var_depth_m2", "var_rate_m2_s2", "var_accel_m2_s4"),
    "the layout of depthpilot 0.1 logs (read, never written): ASMC-shaped internals for every kind")

SIM_TRUTH = ArrayLayout(
    "sim_truth", 1,
    ("depth_m", "heave_rate_m_s", "heave_accel_m_s2", "thrust_applied_n", "disturbance_n"),
    "SITL -> autopilot -> ground: float32 ground truth, for logs only (never used for control)")

CTRL_V1_INTERNALS = ("s", "s_dot", "k1", "k2", "theta1", "theta2")
"""What the ``internal_*`` columns of a :data:`CTRL_V1` row hold (its ``controller`` is unknown)."""


def ctrl_from_v1(v1: Mapping[str, Any], nan_column: Any) -> dict[str, Any]:
    """:data:`CTRL` columns from :data:`CTRL_V1` columns (``nan_column``: a NaN column of the
    right length); the fields v1 lacks are NaN, its internals go to ``internal_0..5``."""
    out: dict[str, Any] = {}
    for name in CTRL.fields:
        if name in v1:
            out[name] = v1[name]
        elif name.startswith("internal_") and int(name.split("_")[1]) < len(CTRL_V1_INTERNALS):
            out[name] = v1[CTRL_V1_INTERNALS[int(name.split("_")[1])]]
        else:
            out[name] = nan_column
    return out

