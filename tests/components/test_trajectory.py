"""Reference circle and disturbance pulse."""

import math

import pytest

from puma_cosim.components.trajectory import (SCENARIO_A, SCENARIO_B, CircleTrajectoryParams,
                                              disturbance, pulse_active, reference)


def test_reference_values():
    pos, vel = reference(0.0)
    assert pos == (0.0, 0.203, 0.4013)
    assert vel == pytest.approx((0.203 * math.pi, 0.0, 0.0))
    pos, vel = reference(0.5)
    assert pos == pytest.approx((0.203, 0.0, 0.4013), abs=1e-15)
    assert vel == pytest.approx((0.0, -0.203 * math.pi, 0.0), abs=1e-15)
    pos, _ = reference(1.0)
    assert pos == pytest.approx((0.0, -0.203, 0.4013), abs=1e-15)
    pos, _ = reference(2.0)
    assert pos == pytest.approx(reference(0.0)[0], abs=1e-15)


def test_parameters():
    p = CircleTrajectoryParams(radius=0.1, centre=(0.3, -0.2, 0.5), rate=2.0)
    pos, vel = reference(0.25, p)
    assert pos == pytest.approx((0.3 + 0.1 * math.sin(0.5), -0.2 + 0.1 * math.cos(0.5), 0.5))
    assert vel == pytest.approx((0.2 * math.cos(0.5), -0.2 * math.sin(0.5), 0.0))


@pytest.mark.parametrize("t", [0.0, 0.3, 0.77, 1.5, 1.99])
def test_velocity_is_derivative(t):
    e = 1e-6
    (p1, _), (p0, _) = reference(t + e), reference(t - e)
    _, vel = reference(t)
    for k in range(3):
        assert (p1[k] - p0[k]) / (2 * e) == pytest.approx(vel[k], abs=1e-8)


def test_pulse_values():
    assert disturbance(1.25, SCENARIO_A) == (0.0, 0.0, 0.0)
    assert disturbance(1.25, SCENARIO_B) == (0.005, 0.0, 0.0)
    assert disturbance(1.1999, SCENARIO_B) == (0.0, 0.0, 0.0)
    assert disturbance(1.2, SCENARIO_B) == (0.005, 0.0, 0.0)
    assert disturbance(1.2999, SCENARIO_B) == (0.005, 0.0, 0.0)
    assert disturbance(1.3, SCENARIO_B) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("h", [1e-3, 1e-4, 5e-4, 0.01, 0.1])
def test_pulse_covers_grid_points_of_half_open_interval(h):
    n_start, n_end = round(1.2 / h), round(1.3 / h)
    on = [n for n in range(round(2.0 / h) + 1) if pulse_active(n * h, SCENARIO_B)]
    assert on == list(range(n_start, n_end))
