"""puma_cosim.study.pd_design: the per-joint PD design, its margins by hand, the sampled-loop limits."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from puma_cosim.components.controllers import PDControllerParams
from puma_cosim.study import pd_design


@pytest.fixture(scope="module")
def designs():
    return pd_design.design(steps=(1e-4, 5e-4, 1e-3))


def test_closed_loop_poles_are_the_target(designs):
    for d in designs:
        cl = np.polyadd(np.squeeze(d.plant().den[0][0]),
                        np.polymul([d.Kd, d.Kp], np.squeeze(d.plant().num[0][0])))
        poles = np.roots(cl)
        pair = [z for z in poles if abs(z.imag) > 1e-6][0]
        assert abs(pair) == pytest.approx(d.wn, rel=1e-6)
        assert -pair.real / abs(pair) == pytest.approx(0.7, rel=1e-6)
        real = [z.real for z in poles if abs(z.imag) <= 1e-6][0]
        assert real == pytest.approx(-d.p, rel=1e-6)
        c = d.constants
        assert sum(poles).real == pytest.approx(-(c["Ra"] / c["La"] + c["b"] / c["J"]),
                                                rel=1e-9)


def test_joint1_phase_margin_by_hand(designs):
    d = designs[0]
    c = d.constants

    def loop(w):
        s = 1j * w
        g = c["rkm"] / ((c["J"] * s * s + c["b"] * s + c["kg"]) * (c["La"] * s + c["Ra"])
                        + c["rkm"] * c["kbr"] * s)
        return (d.Kp + d.Kd * s) * g

    wc = brentq(lambda w: abs(loop(w)) - 1.0, 1.0, 1e4)
    pm = 180.0 + math.degrees(np.angle(loop(wc)))
    assert d.continuous["w_pm"] == pytest.approx(wc, rel=1e-3)
    assert d.continuous["pm_deg"] == pytest.approx(pm, abs=0.05)
    # Sampled: the hold costs wc h/2 and Jacobi's delay another wc h of phase.
    h = pd_design.DESIGN_STEP
    assert d.sampled["gauss-seidel"]["pm_deg"] == pytest.approx(
        pm - math.degrees(wc * h / 2), abs=0.1)
    assert d.sampled["jacobi"]["pm_deg"] == pytest.approx(
        pm - math.degrees(1.5 * wc * h), abs=0.1)


def test_largest_stable_gain_decreases_with_the_step(designs):
    for d in designs:
        for alg in ("gauss-seidel", "jacobi"):
            ks = [k for _, k in d.kmax[alg]]
            assert all(a > b for a, b in zip(ks, ks[1:])) and ks[-1] > 1.0
        # The delay roughly triples the phase lag of the hold: a lower limit.
        for (_, g), (_, j) in zip(d.kmax["gauss-seidel"], d.kmax["jacobi"]):
            assert j < g / 2


def test_pd_defaults_are_the_design(designs):
    kp, kd = pd_design.rounded_gains(designs)
    p = PDControllerParams()
    assert p.Kp == kp and p.Kd == kd


def test_fuzzy_equivalent_gains():
    g = pd_design.fuzzy_equivalent(A=10, Ku=5, w=1)
    assert (g["Kp"], g["Kd"], g["Kp_centre_rule"], g["Kd_centre_rule"]) == (900, 200, 450, 50)


def test_the_figures_give_each_joint_its_panel_at_both_steps(designs, tmp_path):
    """Joints 2 and 3 are nearly alike: one column each, never drawn over one another;
    the Bode plot and the step responses show the same sampled steps."""
    import matplotlib.pyplot as plt

    paths = pd_design.write_figures(designs, tmp_path)
    assert [p.name for p in paths] == ["pd_bode.png", "pd_step.png", "pd_gain_limit.png"]
    assert all(plt.imread(p).shape[1] >= 1100 for p in paths[:2])
