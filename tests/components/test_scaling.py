"""Scaling-factor mechanism: exact sequences for crafted error sequences."""

import pytest

from puma_cosim.components.scaling import ScalingParams, initial_scale, scale_next, scale_used

# Binary-exact numbers: A0 = 8, rho = 0.5 1/s, h = 0.25 s -> increment 1 per step.
P = ScalingParams(A0=8.0, threshold=(0.5, 0.25, 1.0), rate=0.5, scale_max=11.0)
H = 0.25


def run(errors, p=P, h=H):
    """Scales used at each sample for a sequence of error triples."""
    s = initial_scale(p)
    used = []
    for e in errors:
        used.append(scale_used(s, e, p))
        s = scale_next(s, e, h, p)
    return used, s


def test_linear_growth_to_the_sample():
    used, s = run([(0.0, 0.0, 0.0)] * 3)
    assert used == [(8.0,) * 3, (9.0,) * 3, (10.0,) * 3]
    assert s == (11.0, 11.0, 11.0)


def test_bound_is_a_clip():
    used, s = run([(0.0, 0.0, 0.0)] * 6)
    assert [u[0] for u in used] == [8.0, 9.0, 10.0, 11.0, 11.0, 11.0]
    p = ScalingParams(A0=8.0, threshold=(1, 1, 1), rate=0.5, scale_max=10.5)
    used, s = run([(0.0, 0.0, 0.0)] * 4, p)
    assert [u[0] for u in used] == [8.0, 9.0, 10.0, 10.5]


def test_reset_takes_effect_at_the_crossing_sample():
    # Joint 1 threshold 0.5: below, below, at (= reaches), below, below.
    errs = [(0.1, 0, 0), (-0.49, 0, 0), (0.5, 0, 0), (0.0, 0, 0), (0.0, 0, 0)]
    used, s = run(errs)
    assert [u[0] for u in used] == [8.0, 9.0, 8.0, 8.0, 9.0]
    assert s[0] == 10.0
    # The other joints were below their thresholds throughout.
    assert [u[1] for u in used] == [8.0, 9.0, 10.0, 11.0, 11.0]


def test_joints_independent_and_sign_irrelevant():
    errs = [(0.0, -0.3, 0.0), (0.0, 0.3, -0.999), (0.0, 0.0, -1.0)]
    used, _ = run(errs)
    assert used == [(8.0, 8.0, 8.0), (9.0, 8.0, 9.0), (10.0, 8.0, 8.0)]


def test_reset_from_bound_and_regrowth():
    errs = [(0.0, 0, 0)] * 5 + [(2.0, 0, 0)] + [(0.0, 0, 0)] * 2
    used, _ = run(errs)
    assert [u[0] for u in used] == [8, 9, 10, 11, 11, 8, 8, 9]


def test_fixed_mode_never_changes():
    p = ScalingParams(A0=8.0, rate=0.5, scale_max=11.0, adaptive=False)
    used, s = run([(0.0, 0.0, 0.0)] * 4 + [(9.0, 9.0, 9.0)], p)
    assert all(u == (8.0, 8.0, 8.0) for u in used) and s == (8.0, 8.0, 8.0)


def test_default_growth_rate():
    p = ScalingParams()              # A0 = 10, rho = 5 1/s: +50 per second
    s = initial_scale(p)
    for _ in range(10):
        s = scale_next(s, (0.0, 0.0, 0.0), 1e-3, p)
    assert s[0] == pytest.approx(10.5, rel=1e-13)


def test_step_zero_and_validation():
    assert scale_next((9.0, 9.0, 9.0), (0, 0, 0), 0.0, P) == (9.0, 9.0, 9.0)
    with pytest.raises(ValueError):
        ScalingParams(A0=10.0, scale_max=5.0)
    with pytest.raises(ValueError):
        ScalingParams(rate=-1.0)
