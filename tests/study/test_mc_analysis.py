"""What a drawn plant is (puma_cosim.study.mc_analysis): its standing voltage on the
circle against the motor equation, and the linear loop's verdict."""
import math

import pytest

from puma_cosim.study import mc_analysis

GAINS = {c: mc_analysis.loop_gains(*spec, 1e-3, "jacobi") for c, spec in {
    "calm": ("fuzzy", "calm"), "pd": ("pd", "calm"), "tuned": ("fuzzy", "tuned")}.items()}


def joint1_standing_voltage(kb, r, ra=1.6, bm=1.48e-3, km=0.2611, rate=math.pi):
    """Joint 1 turns at the circle's rate with q2, q3 standing: no inertia or Coriolis
    torque, no gravity about z0; the motor holds Bm r^2 rate with i = Bm r rate / Km and
    v = Ra i + Kb r rate."""
    return (kb * r + ra * bm * r / km) * rate


def test_the_nominal_plant_follows_the_circle_with_stable_calm_and_pd_loops():
    facts = mc_analysis.plant_facts({}, GAINS, 1e-3, "jacobi")
    assert facts["standing_V"] == pytest.approx(joint1_standing_voltage(0.19, 62.55), rel=1e-3)
    assert facts["feasible"]
    assert facts["stable"] == {"calm": True, "pd": True, "tuned": False}


def test_a_stronger_back_emf_and_gear_ask_more_than_60_V():
    drawn = {"plant.Kb[1]": 1.5 * 0.19, "plant.gear[1]": 1.5 * 62.55}
    facts = mc_analysis.plant_facts(drawn, GAINS, 1e-3, "jacobi")
    expected = joint1_standing_voltage(1.5 * 0.19, 1.5 * 62.55)
    assert expected > 80.0
    assert facts["standing_V"] == pytest.approx(expected, rel=1e-3)
    assert not facts["feasible"]


def test_a_plant_with_more_loop_gain_loses_the_calm_sets_stability():
    """Km up, Ra and the joint-3 inertia down: joint 3's loop gain (r Km / (Ra J)) at the
    calm set's bound rises past its 7.7 dB gain margin; the PD, with 14 dB, holds."""
    drawn = {"plant.Km[3]": 1.5 * 0.2611, "plant.Ra[3]": 0.5 * 1.6, "plant.Jm[3]": 1e-4}
    facts = mc_analysis.plant_facts(drawn, GAINS, 1e-3, "jacobi")
    assert facts["feasible"] and not facts["stable"]["calm"] and facts["stable"]["pd"]
