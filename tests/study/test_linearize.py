"""puma_cosim.study.linearize: the linear plant about the circle against finite differences and by hand."""

import control
import numpy as np
import pytest

from puma_cosim.components import dynamics, kinematics, plant, trajectory
from puma_cosim.components.params import PlantParams
from puma_cosim.study import linearize
from puma_cosim.study.scenarios import start_angles

P = PlantParams()


@pytest.fixture(scope="module")
def op():
    return linearize.circle_point(0.5, P)


def test_operating_point_lies_on_the_circle_and_is_consistent(op):
    pos, vel = trajectory.reference(0.5, trajectory.CircleTrajectoryParams())
    q, dq = op.x[0:3], op.x[3:6]
    assert kinematics.wrist_position(q, P.arm.dh) == pytest.approx(pos, abs=1e-12)
    assert kinematics.wrist_velocity(q, dq, P.arm.dh) == pytest.approx(vel, abs=1e-8)
    # Along the circle only q1 moves, at the circle's rate.
    assert dq[0] == pytest.approx(-np.pi, rel=1e-6) or dq[0] == pytest.approx(np.pi, rel=1e-6)
    assert abs(dq[1]) < 1e-6 and abs(dq[2]) < 1e-6
    # The voltage holds the motion: the plant's own derivatives give ddq = 0, di = 0.
    f = plant.derivatives(0.0, list(op.x), list(op.v) + [0.0] * 3, P)
    assert np.allclose(f[3:6], 0.0, atol=1e-4)         # rad/s^2
    assert np.allclose(f[6:9], 0.0, atol=0.1)          # A/s: second differences of the IK
    # (that is La di/dt < 5e-4 V of the voltage)
    assert abs(op.v[0]) == pytest.approx(39.1, abs=0.1)     # the standing voltage of joint 1


def test_jacobians_match_an_independent_finite_difference_model(op):
    a, b = linearize.jacobians(op.x, op.v, P)
    nl = control.nlsys(lambda t, x, u, params: np.asarray(
        plant.derivatives(t, list(x), list(u) + [0.0] * 3, P)), None, inputs=3, states=9)
    lin = control.linearize(nl, np.asarray(op.x), np.asarray(op.v), eps=1e-7)
    scale = np.abs(a).max(axis=0) + 1e-9
    assert np.max(np.abs(lin.A - a) / scale) < 1e-4
    assert np.allclose(lin.B, b, rtol=1e-6, atol=1e-9)


def test_linear_entries_by_hand(op):
    a, b = linearize.jacobians(op.x, op.v, P)
    k = plant.constants(P)
    m = np.array(dynamics.mass_matrix(op.x[0:3], P.arm)) + np.diag(k.jr2)
    la, ra = P.motors.La[0], P.motors.Ra[0]
    np.testing.assert_allclose(a[6:9, 6:9], -np.eye(3) * ra / la, rtol=1e-8)
    np.testing.assert_allclose(a[6:9, 3:6], -np.diag(k.kbr) / la, rtol=1e-8)
    np.testing.assert_allclose(b[6:9, :], np.eye(3) / la, rtol=1e-8)
    np.testing.assert_allclose(a[3:6, 6:9], np.linalg.solve(m, np.diag(k.rkm)), rtol=1e-6)
    np.testing.assert_allclose(a[0:3, 3:6], np.eye(3), atol=1e-9)


def test_at_rest_the_rate_columns_are_the_friction():
    st = linearize.start_point(start_angles(), P)
    a, _ = linearize.jacobians(st.x, st.v, P)
    k = plant.constants(P)
    m = np.array(dynamics.mass_matrix(st.x[0:3], P.arm)) + np.diag(k.jr2)
    np.testing.assert_allclose(a[3:6, 3:6], -np.linalg.solve(m, np.diag(k.br2)), rtol=1e-5,
                               atol=1e-7)


def test_joints_couple_weakly_at_the_trajectory_rate(op):
    sys = linearize.linearize(op, P)
    c = linearize.coupling(sys, np.pi)
    assert c["max_offdiag_ratio"] < 0.05
    assert np.allclose(np.diag(c["rga"]), 1.0, atol=0.01)


def test_joint_model_denominator_by_hand(op):
    c = linearize.joint_constants(op, P)[0]
    g = linearize.joint_model(c)
    den = np.squeeze(g.den[0][0])
    expected = [c["J"] * c["La"], c["J"] * c["Ra"] + c["b"] * c["La"],
                c["b"] * c["Ra"] + c["kg"] * c["La"] + c["rkm"] * c["kbr"], c["kg"] * c["Ra"]]
    np.testing.assert_allclose(den, expected, rtol=1e-12, atol=1e-12)
