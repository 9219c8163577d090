"""puma_cosim.study.fuzzy_design: the sampled loops against independent derivations, and the
scenario sets' values against the derivation."""
import math

import control
import numpy as np
import pytest

from puma_cosim.study import fuzzy_design as fd
from puma_cosim.study import linearize, pd_design, scenarios
from puma_cosim.components.fuzzy import TSFuzzySystem, default_rules

CONSTANTS = linearize.joint_constants(linearize.circle_point(0.5))


@pytest.mark.parametrize("h,delay", [(1e-4, False), (1e-3, True)])
@pytest.mark.parametrize("joint", [0, 2])
def test_loop_without_integral_has_the_poles_of_the_transfer_function_loop(joint, h, delay):
    """The state-space loop against pd_design's c2d of (Kp + Kd s) G(s) (times z^-1)."""
    c, A, T = CONSTANTS[joint], 20.0, 0.05
    c1, c2 = fd.slopes(1.0)
    kp, kd = fd.KU * A * c1, fd.KU * A * T * c2
    tf_loop = pd_design.sampled_loop(control.tf([kd, kp], [1.0]) * linearize.joint_model(c),
                                     h, delay)
    num, den = (np.atleast_1d(np.squeeze(x[0][0])) for x in (tf_loop.num, tf_loop.den))
    expected = np.sort_complex(np.roots(np.polyadd(den, num)))
    ss = fd.sampled_loop(c, A, T, h, delay)
    got = np.sort_complex(np.linalg.eigvals(np.asarray(ss.A) - np.asarray(ss.B @ ss.C)))
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_loop_with_integral_is_the_controllers_recurrence():
    """(A - B C)^n x0 equals stepping plant, integral and delay by hand (Jacobi)."""
    c, A, T, ki, h = CONSTANTS[1], 15.0, 0.033, 9000.0, 1e-3
    loop = fd.sampled_loop(c, A, T, h, True, ki)
    closed = np.asarray(loop.A) - np.asarray(loop.B) @ np.asarray(loop.C)
    plant = control.c2d(fd.joint_plant(c), h, "zoh")
    ad, bd = np.asarray(plant.A), np.asarray(plant.B)[:, 0]
    c1, c2 = fd.slopes(1.0)
    kp, kd = fd.KU * A * c1, fd.KU * A * T * c2
    x, integral, held = np.array([1e-3, 0.0, 0.0]), 0.0, 0.0
    state = np.array([*x, integral, held])
    for _ in range(50):
        # the command of t_n from the samples of t_n and the integral of t_n; Jacobi
        # applies the command of t_n-1 (v = -held); the integral then adds Ki h q(t_n)
        command = kp * x[0] + kd * x[1] + integral
        x, integral, held = ad @ x - bd * held, integral + ki * h * x[0], command
        state = closed @ state
        np.testing.assert_allclose(state, [*x, integral, held], rtol=1e-9, atol=1e-15)


def test_phase_margin_and_crossover_agree_with_python_control():
    for c in CONSTANTS:
        for delay in (False, True):
            loop = fd.sampled_loop(c, 25.0, 0.033, 1e-3, delay, 10000.0)
            _, pm, _, wc = control.margin(loop)
            got_pm, got_wc = fd.crossover_margin(loop)
            assert got_pm == pytest.approx(pm, abs=1e-5)
            assert got_wc == pytest.approx(wc, rel=1e-6)


def test_paper_scaling_is_unstable_at_1_ms_under_jacobi():
    """A1 = A2 (T = 1 s): joint 3 loses stability at A = 3.9, below the paper's A0 = 10;
    pd_design's transfer-function search finds the same limit."""
    c1, c2 = fd.slopes(1.0)
    limit = fd.stability_limit(CONSTANTS[2], 1.0)
    assert limit == pytest.approx(3.9, abs=0.05)
    loop = control.tf([fd.KU * c2, fd.KU * c1], [1.0]) * linearize.joint_model(CONSTANTS[2])
    stable = [pd_design._spectral_radius(loop, 1e-3, True, a) < 1.0
              for a in (0.999 * limit, 1.001 * limit)]
    assert stable == [True, False]


def test_standing_error_holds_the_voltage_on_the_surface():
    f = TSFuzzySystem(default_rules(), 1.0).evaluate
    e = fd.standing_error(-39.1, 10.0)
    assert fd.KU * f(10.0 * e, 0.0) == pytest.approx(39.1, rel=1e-9)
    # w = 1, z2 = 0: f = 18 z - 9 z^2 on [0, 1], so z = 1 - sqrt(1 - v / (9 Ku))
    assert 10.0 * e == pytest.approx(1 - math.sqrt(1 - 39.1 / 45.0), rel=1e-9)


def test_the_scenario_sets_carry_the_derived_values():
    design = fd.design()
    derived = design.rounded()
    assert derived["A2_ratio"] == scenarios.DESIGN_RATIO
    assert derived["scale_max"] == scenarios.DESIGN_SCALE_MAX
    assert derived["Ki"] == scenarios.DESIGN_KI
    assert derived["threshold"] == scenarios.DESIGN_THRESHOLD
    # every corner keeps the margins: 6 dB and 30 deg at 1 ms under Jacobi, more elsewhere
    rows = fd.check(design)
    for row in rows:
        assert row["gain_margin"] >= fd.GAIN_MARGIN * (1 - 1e-3), row
        assert row["phase_margin"] >= fd.PHASE_MARGIN - 0.1, row
    assert {r["A"] for r in rows} == {fd.A0, scenarios.DESIGN_SCALE_MAX}   # the sets' bound
    report = fd.report(design, rows)       # the values as the sets carry them
    assert f"| scale_max | {scenarios.DESIGN_SCALE_MAX:g} |" in report
    assert "| Ki [V/(rad s)] (extended) | " + " | ".join(
        f"{k:.0f}" for k in scenarios.DESIGN_KI) + " |" in report
