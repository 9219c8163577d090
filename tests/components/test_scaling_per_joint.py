"""The scaling mechanism's bound per joint (``scale_max`` as three values) and its
scalar form (one bound for all joints)."""

import pytest

from puma_cosim.components.controllers import FuzzyControllerParams
from puma_cosim.components.scaling import (ScalingParams, bounds, initial_scale, scale_next,
                                           scale_used)

# Binary-exact numbers: A0 = 8, rho = 0.5 1/s, h = 0.25 s -> increment 1 per step.
H = 0.25


def grown(p: ScalingParams, steps: int):
    """The scales used at each of ``steps`` samples with every error zero."""
    s, used = initial_scale(p), []
    for _ in range(steps):
        used.append(scale_used(s, (0.0, 0.0, 0.0), p))
        s = scale_next(s, (0.0, 0.0, 0.0), H, p)
    return used


def test_each_joint_is_clipped_at_its_own_bound():
    p = ScalingParams(A0=8.0, threshold=(1, 1, 1), rate=0.5, scale_max=(9.0, 12.5, 10.0))
    used = grown(p, 7)
    assert [u[0] for u in used] == [8, 9, 9, 9, 9, 9, 9]
    assert [u[1] for u in used] == [8, 9, 10, 11, 12, 12.5, 12.5]
    assert [u[2] for u in used] == [8, 9, 10, 10, 10, 10, 10]


def test_one_value_is_the_same_bound_for_every_joint():
    one = ScalingParams(A0=8.0, threshold=(1, 1, 1), rate=0.5, scale_max=10.5)
    three = ScalingParams(A0=8.0, threshold=(1, 1, 1), rate=0.5, scale_max=(10.5,) * 3)
    assert bounds(one) == bounds(three) == (10.5, 10.5, 10.5)
    assert grown(one, 5) == grown(three, 5)


def test_a_reset_returns_to_A0_whatever_the_bound():
    p = ScalingParams(A0=8.0, threshold=(0.5, 0.5, 0.5), rate=0.5, scale_max=(9.0, 20.0, 9.0))
    s = initial_scale(p)
    for _ in range(4):
        s = scale_next(s, (0.0, 0.0, 0.0), H, p)
    assert s == (9.0, 12.0, 9.0)
    assert scale_used(s, (0.6, 0.6, 0.0), p) == (8.0, 8.0, 9.0)
    assert scale_next(s, (0.6, 0.6, 0.0), H, p) == (8.0, 8.0, 9.0)


def test_the_controllers_parameters_pass_both_forms_on():
    assert bounds(FuzzyControllerParams().scaling()) == (30.0, 30.0, 30.0)
    per_joint = FuzzyControllerParams(scale_max=[104.0, 127.0, 62.0]).scaling()
    assert bounds(per_joint) == (104.0, 127.0, 62.0)


@pytest.mark.parametrize("top, words", [
    (5.0, r"scale_max \(5.0\) must be >= A0 \(10.0\)"),
    ((30.0, 9.0, 30.0), r"scale_max\[2\] \(9.0\) must be >= A0 \(10.0\)"),
    ((30.0, 30.0, float("nan")), r"scale_max\[3\] \(nan\) must be >= A0"),
    ((30.0, 30.0), r"scale_max needs one value or three, got \(30.0, 30.0\)"),
])
def test_a_bad_bound_is_named(top, words):
    with pytest.raises(ValueError, match=words):
        ScalingParams(A0=10.0, scale_max=top)
