"""Kinematics of the wrist centre: Jacobian, inverse kinematics branches, reference poses.

Reference values: tests/data/puma560_arm_terms.json (an independent
implementation); tolerances follow from the quantity (rounding of the
reference, finite-difference truncation).
"""

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from puma_cosim.components import kinematics as kin
from puma_cosim.components.params import DHParams

DH = DHParams()
_REFERENCE_FILES = [Path(__file__).parents[1] / "data" / "puma560_arm_terms.json"]
REFERENCE = json.loads(next(f for f in _REFERENCE_FILES if f.exists()).read_text())["poses"]
angle = st.floats(-math.pi, math.pi, allow_nan=False)
joints = st.tuples(angle, angle, angle)
BRANCHES = [(s, e) for s in kin.SHOULDERS for e in kin.ELBOWS]


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_reference_positions(name):
    pose = REFERENCE[name]
    pos = kin.wrist_position(pose["q"], DH)
    # The reference prints 12 decimals.
    assert max(abs(a - b) for a, b in zip(pos, pose["pos"])) < 1e-11


@settings(max_examples=60, deadline=None)
@given(joints, st.tuples(*[st.floats(-2.0, 2.0)] * 3))
def test_jacobian_matches_central_differences(q, dq):
    jac = kin.jacobian(q, DH)
    eps = 1e-6
    for j in range(3):
        qp = list(q); qm = list(q)
        qp[j] += eps; qm[j] -= eps
        fd = [(a - b) / (2 * eps) for a, b in zip(kin.wrist_position(qp, DH),
                                                 kin.wrist_position(qm, DH))]
        # Truncation ~ eps^2 * |p'''| ~ 1e-12 m/rad; round-off ~ 1e-16 / eps.
        assert max(abs(jac[i][j] - fd[i]) for i in range(3)) < 1e-8
    vel = kin.wrist_velocity(q, dq, DH)
    assert max(abs(vel[i] - sum(jac[i][j] * dq[j] for j in range(3))) for i in range(3)) < 1e-14


def elbow_above(q, dh):
    """Signed height of the elbow over the shoulder-to-wrist line, wrist ahead."""
    r = kin.shoulder_radius(q, dh)
    z = dh.a2 * math.sin(q[1]) + dh.a3 * math.sin(q[1] + q[2]) + dh.d4 * math.cos(q[1] + q[2])
    re, ze = dh.a2 * math.cos(q[1]), dh.a2 * math.sin(q[1])
    return math.copysign(1.0, r) * (r * ze - z * re)


@settings(max_examples=60, deadline=None)
@given(joints)
def test_ik_round_trip_on_every_branch(q):
    pos = kin.wrist_position(q, DH)
    r = kin.shoulder_radius(q, DH)
    if abs(r) < 1e-3 or abs(elbow_above(q, DH)) < 1e-4:
        return                    # too close to the shoulder or elbow singularity
    hits = 0
    for shoulder, elbow in BRANCHES:
        qs = kin.inverse_kinematics(pos, DH, shoulder, elbow)
        back = kin.wrist_position(qs, DH)
        assert max(abs(a - b) for a, b in zip(back, pos)) < 1e-12
        # Branch semantics as documented in inverse_kinematics.
        assert (kin.shoulder_radius(qs, DH) > 0) == (shoulder == "right")
        assert (elbow_above(qs, DH) > 0) == (elbow == "up")
        if max(abs(wrap(a - b)) for a, b in zip(qs, q)) < 1e-9:
            hits += 1
    assert hits == 1              # q itself is on exactly one branch


def test_paper_start_point_branch():
    start = (0.0097, 0.15, 0.42)
    q = kin.inverse_kinematics(start, DH, shoulder="left", elbow="up")
    ref = REFERENCE["paper_start_branch"]["q"]
    # The reference q is printed to 8 decimals; near the shoulder singularity
    # (r = -8.9 mm) that rounding moves q1 by ~1e-7 rad.
    assert max(abs(a - b) for a, b in zip(q, ref)) < 1e-6
    assert max(abs(a - b) for a, b in zip(kin.wrist_position(q, DH), start)) < 1e-12
    # Shoulder singularity: the start lies d3 + 0.26 mm from the z0 axis.
    assert abs(math.hypot(start[0], start[1]) - DH.d3) < 3e-4
    assert abs(kin.shoulder_radius(q, DH)) < 0.01


def test_unreachable_points_raise():
    with pytest.raises(kin.WorkspaceError):
        kin.inverse_kinematics((0.0, 0.1, 0.3), DH)        # inside the d3 cylinder
    with pytest.raises(kin.WorkspaceError):
        kin.inverse_kinematics((2.0, 0.0, 0.0), DH)        # beyond reach
    with pytest.raises(ValueError):
        kin.inverse_kinematics((0.3, 0.2, 0.1), DH, shoulder="up")
