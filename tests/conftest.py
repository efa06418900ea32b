"""Shared test helpers."""

from __future__ import annotations

import math

import pytest

from sitl.config import SitlConfig
from sitl.disturbance import DisturbanceParams
from sitl.plant import PlantParams
from sitl.sensor import SensorParams


@pytest.fixture
def still_water() -> PlantParams:
    """Nominal plant without parameter variation or buoyancy."""
    return PlantParams(mass_variation=0.0, drag_variation=0.0)


def quiet_sitl(**overrides: object) -> SitlConfig:
    """SITL config with no disturbance and no sensor noise unless overridden."""
    base = {
        "disturbance": DisturbanceParams(amplitude_n=0.0),
        "sensor": SensorParams(noise_depth_m=0.0),
    }
    base.update(overrides)
    return SitlConfig(**base)  # type: ignore[arg-type]


def always_on_disturbance(seed: int) -> DisturbanceParams:
    return DisturbanceParams(start_s=0.0, stop_s=math.inf, seed=seed)
