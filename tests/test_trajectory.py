"""Depth trajectories: the paper's closed form, continuity, kinematic limits, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.trajectory import (
    Blend,
    DepthTrajectory,
    TrajectoryError,
    TrajectoryLimits,
    Waypoint,
    paper_reference,
    paper_trajectory,
    transition_time_s,
)
from depthpilot.config import ConfigError


def _sample(traj: DepthTrajectory, t: np.ndarray) -> np.ndarray:
    return np.array([[r.depth_m, r.rate_m_s, r.accel_m_s2] for r in map(traj.sample, t)])


def test_paper_waypoints_equal_the_closed_form() -> None:
    traj = paper_trajectory(60.0)
    t = np.linspace(0.0, 60.0, 6001)
    got = _sample(traj, t)
    want = np.array([[r.depth_m, r.rate_m_s, r.accel_m_s2] for r in map(paper_reference, t)])
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert traj.sample(0.0).accel_m_s2 == pytest.approx(0.5 * (0.1 * math.pi) ** 2)


@pytest.mark.parametrize("blend", list(Blend))
def test_limits_respected_and_signals_continuous(blend: Blend) -> None:
    limits = TrajectoryLimits(max_descent_rate_m_s=0.3, max_ascent_rate_m_s=0.2, max_accel_m_s2=0.1,
                              blend=blend)
    traj = DepthTrajectory(1.0, [Waypoint(depth_m=5.0, hold_s=3.0), Waypoint(depth_m=2.0, hold_s=2.0),
                                 Waypoint(depth_m=2.4)], limits)
    dt = 1e-3
    t = np.arange(-1.0, traj.end_s + 1.0, dt)
    x = _sample(traj, t)
    assert x[0, 0] == 1.0 and x[-1, 0] == 2.4
    assert x[:, 1].max() <= 0.3 + 1e-9 and x[:, 1].min() >= -0.2 - 1e-9
    assert np.abs(x[:, 2]).max() <= 0.1 + 1e-9
    # Depth and rate continuous: steps bounded by their derivative's bound times dt.
    assert np.abs(np.diff(x[:, 0])).max() <= 0.3 * dt + 1e-9
    assert np.abs(np.diff(x[:, 1])).max() <= 0.1 * dt + 1e-9
    # Rate really is the derivative of depth (central differences).
    np.testing.assert_allclose(np.gradient(x[:, 0], dt)[1:-1], x[1:-1, 1], atol=2e-4)
    jumps = np.abs(np.diff(x[:, 2])).max()
    if blend is Blend.MINIMUM_JERK:
        assert jumps < 1e-3  # acceleration continuous too
    else:
        assert jumps > 0.05  # cosine blends start and end with an acceleration step
    assert traj.reached_s(0) == pytest.approx(transition_time_s(4.0, limits))


def test_shortest_transition_is_limited_by_rate_or_acceleration() -> None:
    limits = TrajectoryLimits(max_descent_rate_m_s=0.5, max_accel_m_s2=0.2)
    # long move: rate-limited, peak rate pi dz / 2T = v_max
    assert transition_time_s(10.0, limits) == pytest.approx(math.pi * 10.0 / (2 * 0.5))
    # short move: acceleration-limited, peak accel pi^2 dz / 2T^2 = a_max
    assert transition_time_s(0.1, limits) == pytest.approx(math.pi * math.sqrt(0.1 / (2 * 0.2)))


def test_infeasible_or_invalid_waypoints_are_refused() -> None:
    with pytest.raises(TrajectoryError, match="waypoint 0"):
        DepthTrajectory(0.0, [Waypoint(depth_m=10.0, transition_s=1.0)])
    with pytest.raises(ConfigError):
        Waypoint(depth_m=math.nan)
    with pytest.raises(ConfigError):
        Waypoint(depth_m=1.0, hold_s=-1.0)
