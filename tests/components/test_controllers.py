"""Controllers: hand-computed output, fixed mode, bad inputs, state round trip."""

import json
import math

import numpy as np
import pytest

from puma_cosim.components.controllers import (FuzzyController, FuzzyControllerParams, PDController,
                                               PDControllerParams, find_bad_input)
from puma_cosim.components.kinematics import inverse_kinematics, jacobian, wrist_position
from puma_cosim.components.params import DHParams

DH = DHParams()
Q = (0.3, 0.5, 0.2)
POS = wrist_position(Q, DH)
J = np.array(jacobian(Q, DH))
# Crafted joint errors: joint 1 inside the Z/Z cell, joint 2 beyond the
# universe, joint 3 below its threshold (7.9858e-4, 3.7101e-4, 9.3099e-4 rad).
DQ = np.array([0.02, -0.3, 5e-4])
DDQ = np.array([-0.01, 0.04, 0.02])
DIST = (1e-3, -2e-3, 5e-4)


def inputs(dq=DQ, ddq=DDQ, dist=DIST):
    """Inputs whose exact joint-space errors are dq, ddq."""
    pos_ref = tuple(np.array(POS) + J @ dq + np.array(dist))
    vel = (0.1, -0.2, 0.05)
    vel_ref = tuple(np.array(vel) + J @ ddq)
    return pos_ref, vel_ref, POS, vel, Q, dist


def f_hand(z1, z2):
    """Table 2 with w = 1, by hand for the cells used here."""
    mu = lambda z: (min(max(-z, 0), 1), max(0, 1 - abs(z)), min(max(z, 0), 1))  # noqa: E731
    table = {(2, 2): 12, (2, 1): 9, (2, 0): 6, (1, 2): 3, (1, 0): -3,
             (0, 2): -6, (0, 1): -9, (0, 0): -12}
    m1, m2 = mu(z1), mu(z2)
    num = sum(m1[i] * m2[j] * (9 * z1 + z2 if (i, j) == (1, 1) else table[i, j])
              for i in range(3) for j in range(3))
    return num / sum(a * b for a in m1 for b in m2)


def test_fuzzy_output_by_hand():
    c = FuzzyController()
    out = c.output(*inputs())
    np.testing.assert_allclose(out.dq_err, DQ, atol=1e-12)
    assert out.scale == (10.0, 10.0, 10.0)
    # Joint 1: z1 = 0.2, z2 = -0.1 -> weights Z*Z 0.72, P*Z 0.18, Z*N 0.08, P*N 0.02.
    f1 = 0.72 * (9 * 0.2 - 0.1) + 0.18 * 9 + 0.08 * -3 + 0.02 * 6
    assert f1 == pytest.approx(f_hand(0.2, -0.1))
    # Joint 2: z1 = -3 (N saturated), z2 = 0.4 -> N*Z 0.6, N*P 0.4.
    f2 = 0.6 * -9 + 0.4 * -6
    f3 = f_hand(5e-3, 0.2)
    assert out.v == pytest.approx((5 * f1, 5 * f2, 5 * f3), abs=1e-9)
    assert not out.damped and out.bad_input is None


def test_scale_grows_only_below_threshold_and_is_used_next_step():
    p = FuzzyControllerParams(rate=5.0, scale_max=80.0)
    c = FuzzyController(p)
    outs = [c.step(1e-3, *inputs()) for _ in range(3)]
    # Joint 3 (|dq| = 5e-4 < 9.3099e-4) grows by rho A0 h = 0.05 per step.
    assert [o.scale[2] for o in outs] == pytest.approx([10.0, 10.05, 10.10], rel=1e-14)
    assert all(o.scale[:2] == (10.0, 10.0) for o in outs)
    assert outs[1].v[2] == pytest.approx(5 * f_hand(10.05 * 5e-4, 10.05 * 0.02), abs=1e-9)
    # Error jumps above threshold: reset at once.
    big = c.step(1e-3, *inputs(dq=np.array([0.02, -0.3, 2e-3])))
    assert big.scale[2] == 10.0 and c.scale_state[2] == 10.0


def test_fixed_mode_never_changes_scale():
    c = FuzzyController(FuzzyControllerParams(adaptive=False))
    small = np.array([1e-5, 1e-5, 1e-5])
    for _ in range(50):
        out = c.step(1e-2, *inputs(dq=small))
        assert out.scale == (10.0, 10.0, 10.0)
    assert c.scale_state == (10.0, 10.0, 10.0)


def test_pd_by_hand():
    p = PDControllerParams(Kp=(100.0, 200.0, 300.0), Kd=(1.0, 2.0, 3.0))
    out = PDController(p).step(1e-3, *inputs())
    expected = [p.Kp[i] * DQ[i] + p.Kd[i] * DDQ[i] for i in range(3)]
    assert out.v == pytest.approx(expected, abs=1e-9) and out.scale is None


def test_pd_voltage_is_clipped_at_v_max():
    p = PDControllerParams(Kp=(100.0, 200.0, 300.0), Kd=(1.0, 2.0, 3.0))
    raw = [p.Kp[i] * DQ[i] + p.Kd[i] * DDQ[i] for i in range(3)]
    limit = 0.5 * max(abs(v) for v in raw)
    out = PDController(PDControllerParams(Kp=p.Kp, Kd=p.Kd, v_max=limit)).step(1e-3, *inputs())
    assert out.v == pytest.approx([min(limit, max(-limit, v)) for v in raw], abs=1e-12)
    assert max(abs(v) for v in out.v) == limit and PDControllerParams().v_max == 60.0


def test_fuzzy_small_signal_pd_gains_match_the_fuzzy_controller():
    # Kp = Ku A (9 + 9/w) = 900, Kd = Ku A (1 + 3/w) = 200 at A = 10, Ku = 5, w = 1
    tiny = np.array([1e-7, -2e-7, 3e-7])
    ins = inputs(dq=tiny, ddq=-tiny)
    vf = FuzzyController(FuzzyControllerParams(adaptive=False)).output(*ins).v
    vp = PDController(PDControllerParams(Kp=(900.0,) * 3, Kd=(200.0,) * 3)).output(*ins).v
    assert vf == pytest.approx(vp, rel=1e-5)


@pytest.mark.parametrize("ctrl", [FuzzyController, PDController])
@pytest.mark.parametrize("slot,k,value", [(2, 1, math.nan), (0, 0, math.inf),
                                          (4, 2, -math.inf), (5, 0, math.nan)])
def test_bad_input_detected_and_outputs_kept(ctrl, slot, k, value):
    c = ctrl()
    good = c.step(1e-3, *inputs())
    state = c.get_state()
    ins = [list(x) for x in inputs()]
    ins[slot][k] = value
    out = c.step(1e-3, *[tuple(x) for x in ins])
    names = ["pos_ref", "vel_ref", "pos", "vel", "q", "pos_dist"]
    assert out.bad_input == f"{names[slot]}[{k + 1}]"
    assert out.v == good.v and out.dq_err == good.dq_err
    assert all(math.isfinite(x) for x in out.v)
    assert c.get_state() == state


def test_find_bad_input():
    z = (0.0, 0.0, 0.0)
    assert find_bad_input(z, z, z, z, z) is None
    name, value = find_bad_input(z, z, (0.0, math.nan, 0.0), z, z)
    assert name == "pos[2]" and math.isnan(value)


@pytest.mark.parametrize("ctrl", [FuzzyController, PDController])
def test_state_round_trip(ctrl):
    rng = np.random.default_rng(5)
    seq = [inputs(dq=rng.normal(size=3) * 4e-4, ddq=rng.normal(size=3) * 1e-2)
           for _ in range(40)]
    a = ctrl()
    for ins in seq[:20]:
        a.step(1e-3, *ins)
    saved = json.loads(json.dumps(a.get_state()))
    last = a.last_output
    rest_a = [a.step(1e-3, *ins) for ins in seq[20:]]
    b = ctrl()
    b.set_state(saved)
    assert b.last_output == last
    rest_b = [b.step(1e-3, *ins) for ins in seq[20:]]
    assert rest_a == rest_b


def test_round_trip_restores_published_outputs():
    a = FuzzyController()
    out = a.step(1e-3, *inputs())
    b = FuzzyController()
    b.set_state(a.get_state())
    assert b.last_output == out
    with pytest.raises(ValueError):
        PDController().set_state(a.get_state())


def test_initialize_does_not_advance():
    c = FuzzyController()
    small = inputs(dq=np.array([1e-5, 1e-5, 1e-5]))
    out0 = c.initialize(*small)
    assert c.scale_state == (10.0, 10.0, 10.0) and c.last_output == out0
    out1 = c.step(1e-3, *small)
    assert out1.v == out0.v
    assert c.step(1e-3, *small).scale == pytest.approx((10.05,) * 3)


def test_disturbance_shifts_measurement():
    c = FuzzyController()
    pos_ref, vel_ref, pos, vel, q, dist = inputs()
    # Same inputs without the disturbance entry: measured position differs by DIST.
    out_a = c.output(pos_ref, vel_ref, pos, vel, q, dist)
    out_b = c.output(pos_ref, vel_ref, tuple(np.array(pos) + dist), vel, q)
    assert out_a.dq_err == pytest.approx(out_b.dq_err, abs=1e-12)


def test_scenario_b_kinematics_used():
    dh_b = DHParams(a2=0.5 * 0.4318, a3=0.8 * 0.0203, d3=1.4 * 0.15005)
    c = PDController(PDControllerParams(Kp=(1, 1, 1), Kd=(0, 0, 0), dh=dh_b))
    pos_ref, vel_ref, pos, vel, q, dist = inputs()
    out = c.output(pos_ref, vel_ref, pos, vel, q, dist)
    dx = np.array(pos_ref) - np.array(pos) - np.array(dist)
    np.testing.assert_allclose(out.v, np.linalg.solve(np.array(jacobian(q, dh_b)), dx),
                               atol=1e-12)


def test_start_pose_finite():
    q0 = inverse_kinematics((0.0097, 0.15, 0.42), DH, "left", "up")
    out = FuzzyController().initialize((0.0, 0.203, 0.4013), (0.203 * math.pi, 0, 0),
                                       wrist_position(q0, DH), (0, 0, 0), q0)
    assert all(math.isfinite(x) and abs(x) <= 60.0 for x in out.v)


# ----------------------------------------------------------------------------- beyond the paper
def test_rate_input_scaled_by_A2_ratio():
    """z2 = A2_ratio A ddq: the law of the paper with A2 = A2_ratio A1."""
    out = FuzzyController(FuzzyControllerParams(A2_ratio=0.05)).output(*inputs())
    assert out.v[0] == pytest.approx(5 * f_hand(10 * DQ[0], 0.05 * 10 * DDQ[0]), abs=1e-9)
    assert out.v[2] == pytest.approx(5 * f_hand(10 * DQ[2], 0.05 * 10 * DDQ[2]), abs=1e-9)


def test_feed_forward_adds_the_standing_voltage_of_the_reference_rate():
    from puma_cosim.components.params import MotorParams

    motor = MotorParams()
    base = FuzzyController().output(*inputs())
    ff = FuzzyController(FuzzyControllerParams(feedforward=True, v_max=1e3))
    out = ff.output(*inputs())
    rate = np.linalg.solve(J, np.array(inputs()[1]))       # J^-1 vel_ref [rad/s]
    for k in range(3):
        gain = motor.Kb[k] * motor.gear[k] + motor.Ra[k] * motor.Bm[k] * motor.gear[k] / motor.Km[k]
        assert out.v[k] == pytest.approx(base.v[k] + gain * rate[k], abs=1e-9)


def test_integral_accumulates_ki_h_e_and_holds_at_the_voltage_limit():
    ki = (1000.0, 2000.0, 3000.0)
    c = FuzzyController(FuzzyControllerParams(integral=True, Ki=ki, adaptive=False))
    plain = FuzzyController(FuzzyControllerParams(adaptive=False))
    h = 1e-3
    for n in range(3):                        # the same inputs: the integral grows linearly
        out = c.step(h, *inputs())
        base = plain.step(h, *inputs())
        for k in range(3):
            expected = base.v[k] + n * ki[k] * h * DQ[k]
            assert out.v[k] == pytest.approx(expected, abs=1e-9), (n, k)
    assert c.integral_state[0] == pytest.approx(3 * ki[0] * h * DQ[0])
    # a state round trip carries the integral
    again = FuzzyController(c.params)
    again.set_state(json.loads(json.dumps(c.get_state())))
    assert again.step(h, *inputs()) == c.step(h, *inputs())


def test_voltage_limit_clips_and_freezes_the_integral_in_the_pushing_direction():
    p = FuzzyControllerParams(integral=True, Ki=(1e6, 1e6, 1e6), adaptive=False, v_max=20.0)
    c = FuzzyController(p)
    outs = [c.step(1e-3, *inputs()) for _ in range(5)]
    assert all(abs(v) <= 20.0 for o in outs for v in o.v)
    # joint 1 (error > 0) reaches +20 V after the first steps; from then on it stays put
    assert outs[-1].v[0] == 20.0
    held = c.integral_state[0]
    c.step(1e-3, *inputs())
    assert c.integral_state[0] == held
