"""Inverse-Jacobian map: exact solve at regular poses, bounded near singularities."""

import math

import numpy as np
import pytest

from puma_cosim.components.kinematics import jacobian, shoulder_radius
from puma_cosim.components.params import DHParams
from puma_cosim.components.task_space import (SingularityParams, inverse_map, joint_errors,
                                              sigma_min_estimate)

DH = DHParams()
DH_B = DHParams(a2=0.5 * 0.4318, a3=0.8 * 0.0203, d3=1.4 * 0.15005)


def regular_poses(n, seed=1):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = tuple(rng.uniform(-math.pi, math.pi, 3))
        if np.linalg.svd(np.array(jacobian(q, DH)), compute_uv=False)[-1] > 0.02:
            out.append(q)
    return out


@pytest.mark.parametrize("dh", [DH, DH_B])
def test_against_numpy_solve(dh):
    rng = np.random.default_rng(2)
    checked = 0
    for q in regular_poses(50):
        j = np.array(jacobian(q, dh))
        if np.linalg.svd(j, compute_uv=False)[-1] < 0.02:
            continue
        dx, dxd = rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.1
        dq, ddq, damped = joint_errors(q, tuple(dx), tuple(dxd), dh)
        assert not damped
        np.testing.assert_allclose(dq, np.linalg.solve(j, dx), rtol=0, atol=1e-10)
        np.testing.assert_allclose(ddq, np.linalg.solve(j, dxd), rtol=0, atol=1e-10)
        checked += 1
    assert checked > 30


def test_sigma_estimate_brackets_true_value():
    for q in regular_poses(30, seed=3):
        j = jacobian(q, DH)
        s = np.linalg.svd(np.array(j), compute_uv=False)[-1]
        est = sigma_min_estimate(j)
        assert s / math.sqrt(3) * (1 - 1e-12) <= est <= s * (1 + 1e-12)


def shoulder_singular_pose(q1=0.4, q3=0.3):
    # r(q2) = a2 c2 + a3 c23 - d4 s23 = 0: solve for q2 by bisection.
    f = lambda q2: shoulder_radius((q1, q2, q3), DH)  # noqa: E731
    lo, hi = 0.0, 1.5
    assert f(lo) * f(hi) < 0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
    return (q1, 0.5 * (lo + hi), q3)


def elbow_singular_pose():
    # Arm stretched: the forearm (a3, d4) points along the upper arm a2 when
    # q3 = -atan2(d4, a3); then dr/dq3, dz/dq3 are parallel to dr/dq2, dz/dq2.
    return (0.2, 0.3, -math.atan2(DH.d4, DH.a3))


@pytest.mark.parametrize("pose", ["shoulder", "elbow"])
def test_singular_case_bounded(pose):
    q = shoulder_singular_pose() if pose == "shoulder" else elbow_singular_pose()
    j = np.array(jacobian(q, DH))
    assert np.linalg.svd(j, compute_uv=False)[-1] < 1e-9
    sing = SingularityParams()
    rng = np.random.default_rng(4)
    for _ in range(20):
        dx = tuple(rng.normal(size=3) * 0.05)
        dq, ddq, damped = joint_errors(q, dx, dx, DH, sing)
        assert damped
        assert all(math.isfinite(x) for x in dq + ddq)
        assert np.linalg.norm(dq) <= np.linalg.norm(dx) / (2 * sing.lambda_max) * (1 + 1e-9)


def test_damping_continuous_at_onset_and_exact_zero_jacobian():
    sing = SingularityParams(sigma_onset=1e-3, lambda_max=1e-3)
    base = shoulder_singular_pose()
    # Walk q2 away from the singularity across the damping onset.
    prev = None
    for k in range(400):
        q = (base[0], base[1] + k * 2e-5, base[2])
        m, damped, lam = inverse_map(jacobian(q, DH), sing)
        assert all(math.isfinite(x) for row in m for x in row)
        s = sigma_min_estimate(jacobian(q, DH))
        assert damped == (s < sing.sigma_onset)
        if prev is not None and prev[1] != damped:
            # First undamped map after the onset is close to the last damped one.
            assert np.linalg.norm(np.array(m) - prev[0]) <= 0.05 * np.linalg.norm(m)
        prev = (np.array(m), damped)
    m, damped, lam = inverse_map(((0.0,) * 3,) * 3, sing)
    assert damped and lam == sing.lambda_max and m == ((0.0,) * 3,) * 3


def test_start_pose_not_damped():
    from puma_cosim.components.kinematics import inverse_kinematics
    q = inverse_kinematics((0.0097, 0.15, 0.42), DH, "left", "up")
    _, damped, _ = inverse_map(jacobian(q, DH))
    assert not damped
