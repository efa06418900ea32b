"""What an identification found: each parameter with its uncertainty, and whether it is trusted."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

Z95 = 1.959963984540054
"""The two-sided 95 % normal quantile."""


class NotIdentifiableError(ValueError):
    """The log cannot identify the vehicle; the message is the one-line reason."""


@dataclass(frozen=True, slots=True)
class Estimate:
    """One parameter: value, standard error and its 95 % interval (value +- 1.96 se)."""

    value: float
    se: float

    @property
    def low(self) -> float:
        return self.value - Z95 * self.se

    @property
    def high(self) -> float:
        return self.value + Z95 * self.se

    def covers(self, truth: float) -> bool:
        return self.low <= truth <= self.high

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "se": self.se, "low": self.low, "high": self.high}


@dataclass(frozen=True)
class Identification:
    """The result of one method on a set of logs."""

    method: str
    estimates: dict[str, Estimate]
    """Global parameters (:data:`identify.model.PARAMS`) and ``noise_m``."""
    covariance: list[list[float]]
    """Of the global parameters, in :data:`identify.model.PARAMS` order."""
    uncertainty: str
    """How the standard errors were obtained."""
    samples: int
    segments: int
    duration_s: float
    residual_rms_m: float
    outliers: int
    """Samples dropped as spikes."""
    sources: tuple[str, ...]
    seconds: float
    """Wall time the method took (s)."""
    anchor: str
    initial: dict[str, list[float]] = field(default_factory=dict)
    """Per segment source: (z0, w0)."""
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "estimates": {k: v.as_dict() for k, v in self.estimates.items()},
            "uncertainty": self.uncertainty,
            "samples": self.samples,
            "segments": self.segments,
            "duration_s": self.duration_s,
            "residual_rms_m": self.residual_rms_m,
            "outliers": self.outliers,
            "sources": list(self.sources),
            "seconds": self.seconds,
            "anchor": self.anchor,
            "notes": list(self.notes),
        }


def relative_se(e: Estimate) -> float:
    return e.se / abs(e.value) if e.value != 0 else math.inf
