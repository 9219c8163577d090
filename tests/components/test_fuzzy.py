"""TS fuzzy inference: rule centres, set boundaries, continuity, symmetry,
saturation, JSON round trip, stability conditions."""

import time

import pytest
from hypothesis import given, strategies as st

from puma_cosim.components.fuzzy import (DEFAULT_RULES_FILE, Rule, RuleBase, TSFuzzySystem,
                                         check_stability_conditions, default_rules, load_rules,
                                         memberships, paper_table2, save_rules, stability_report)

CENTRE = {"N": -1.0, "Z": 0.0, "P": 1.0}
# Table 2 (rows z1, columns z2) as printed; None = centre rule 9 z1 + z2.
TABLE2 = {("P", "P"): 12, ("P", "Z"): 9, ("P", "N"): 6,
          ("Z", "P"): 3, ("Z", "Z"): None, ("Z", "N"): -3,
          ("N", "P"): -6, ("N", "Z"): -9, ("N", "N"): -12}


@pytest.fixture(scope="module")
def fs():
    return TSFuzzySystem(default_rules(), 1.0)


finite = st.floats(-5.0, 5.0, allow_nan=False)


def test_default_file_is_table2():
    assert default_rules() == paper_table2()
    assert DEFAULT_RULES_FILE.exists()


@pytest.mark.parametrize("width", [1.0, 0.5, 2.0])
def test_output_at_rule_centres(width):
    fs = TSFuzzySystem(paper_table2(), width)
    for (s1, s2), a0 in TABLE2.items():
        z1, z2 = CENTRE[s1] * width, CENTRE[s2] * width
        expected = 9 * z1 + z2 if a0 is None else a0
        assert fs(z1, z2) == pytest.approx(expected, abs=1e-12), (s1, s2)


def test_memberships_partition_and_crossings():
    assert memberships(0.5) == (0.0, 0.5, 0.5)
    assert memberships(-0.5) == (0.5, 0.5, 0.0)
    assert memberships(0.0) == (0.0, 1.0, 0.0)
    assert memberships(1.0) == (0.0, 0.0, 1.0)
    assert memberships(7.0) == (0.0, 0.0, 1.0)
    assert memberships(-7.0) == (1.0, 0.0, 0.0)
    assert memberships(0.25, width=0.5) == (0.0, 0.5, 0.5)


@given(finite, finite)
def test_weights_sum_to_one(z1, z2):
    m1, m2 = memberships(z1), memberships(z2)
    assert sum(a * b for a in m1 for b in m2) == pytest.approx(1.0, abs=1e-14)


def test_boundaries_between_sets(fs):
    # z1 = 0.5 (N/Z and Z/P cross), z2 = 0: average of the centre rule
    # (9*0.5 + 0 = 4.5) and the (P, Z) rule (9) with weights 0.5 each.
    assert fs(0.5, 0.0) == pytest.approx(0.5 * 4.5 + 0.5 * 9)
    # z1 = 0, z2 = -0.5: 0.5 * (-0.5) + 0.5 * (-3).
    assert fs(0.0, -0.5) == pytest.approx(0.5 * -0.5 + 0.5 * -3)
    # Both at 0.5: four rules, weight 1/4 each.
    assert fs(0.5, 0.5) == pytest.approx(0.25 * (9 * 0.5 + 0.5) + 0.25 * (9 + 3 + 12))
    # Cell edges (one input at a set centre) from both sides agree.
    for z in (-1.0, 0.0, 1.0):
        for other in (-0.7, 0.3, 0.9):
            for a, b in ((z, other), (other, z)):
                e = 1e-12
                lo = fs(a - e if a == z else a, b - e if b == z else b)
                hi = fs(a + e if a == z else a, b + e if b == z else b)
                assert lo == pytest.approx(hi, abs=1e-9)


@given(finite, finite, st.floats(-1e-7, 1e-7), st.floats(-1e-7, 1e-7))
def test_continuity(fs, z1, z2, d1, d2):
    # f is piecewise polynomial with slopes bounded by about 40 on [-5, 5]^2.
    assert abs(fs(z1 + d1, z2 + d2) - fs(z1, z2)) <= 100 * (abs(d1) + abs(d2)) + 1e-12


@given(finite, finite)
def test_fast_path_equals_equation_9(fs, z1, z2):
    assert fs(z1, z2) == pytest.approx(fs.evaluate_reference(z1, z2), abs=1e-12)


@given(finite, finite)
def test_odd_symmetry(fs, z1, z2):
    assert fs(-z1, -z2) == pytest.approx(-fs(z1, z2), abs=1e-12)


@given(st.floats(1.0, 1e6), st.floats(1.0, 1e6))
def test_saturation_beyond_universe(fs, a, b):
    for s1 in (-1, 1):
        for s2 in (-1, 1):
            assert fs(s1 * a, s2 * b) == fs(s1, s2)
    assert fs(a, 0.0) == 9.0 and fs(-a, 0.0) == -9.0
    assert fs(0.0, b) == 3.0 and fs(0.0, -b) == -3.0


def test_output_bounded(fs):
    grid = [k / 20 for k in range(-60, 61)]
    assert max(abs(fs(a, b)) for a in grid for b in grid) <= 12.0


def test_slope_at_origin(fs):
    e = 1e-7
    assert fs.slope_at_origin() == (18.0, 4.0)
    assert fs(e, 0.0) / e == pytest.approx(18.0, rel=1e-5)
    assert fs(0.0, e) / e == pytest.approx(4.0, rel=1e-5)
    assert TSFuzzySystem(paper_table2(), 2.0).slope_at_origin() == (13.5, 2.5)


def test_json_round_trip(tmp_path):
    rb = RuleBase(tuple(Rule(r.z1_set, r.z2_set, r.a1 + 0.1, r.a2 - 0.2, r.a0 * 1.5)
                        for r in paper_table2().rules), "modified")
    path = save_rules(rb, tmp_path / "rules.json")
    assert load_rules(path) == rb


def test_rule_base_validation():
    rules = paper_table2().rules
    with pytest.raises(ValueError):
        RuleBase(rules[:8])
    with pytest.raises(ValueError):
        RuleBase(rules[:8] + (rules[0],))
    with pytest.raises(ValueError):
        Rule("X", "Z")
    with pytest.raises(ValueError):
        TSFuzzySystem(paper_table2(), 0.0)


def test_stability_conditions_table2():
    findings = {(f.rule.z1_set, f.rule.z2_set): f
                for f in check_stability_conditions(paper_table2())}
    assert all(f.a1_ok for f in findings.values())
    failing = {k for k, f in findings.items() if not f.ok}
    # (N, P) = -6 active only for z2 > 0, (P, N) = +6 only for z2 < 0; the
    # z2 = Z rules with a0 = +-9 are active for z2 of both signs.
    assert failing == {("N", "P"), ("P", "N"), ("P", "Z"), ("N", "Z")}
    assert "both signs" in findings[("P", "Z")].reason
    assert "does not have" in findings[("N", "P")].reason
    assert findings[("Z", "Z")].ok
    assert "5 of 9" in stability_report(paper_table2())


def test_stability_conditions_transposed_reading():
    failing = {(f.rule.z1_set, f.rule.z2_set)
               for f in check_stability_conditions(paper_table2(transposed=True)) if not f.ok}
    assert failing == {("P", "Z"), ("N", "Z")}


def test_negative_a1_fails():
    rules = tuple(Rule(r.z1_set, r.z2_set, -1.0 if r.z1_set == "Z" == r.z2_set else r.a1,
                       r.a2, r.a0) for r in paper_table2().rules)
    f = [x for x in check_stability_conditions(RuleBase(rules)) if x.rule.z1_set == "Z"
         and x.rule.z2_set == "Z"][0]
    assert not f.a1_ok and f.a0_ok


def test_evaluation_speed(fs):
    n = 20000
    ev = fs.evaluate
    t0 = time.perf_counter()
    for k in range(n):
        ev(0.3, -0.2)
    per_call = (time.perf_counter() - t0) / n
    assert per_call < 20e-6          # measured about 0.5 us
