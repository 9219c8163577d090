"""The calm and extended sets derived for the run's step and algorithm, per joint
(puma_cosim.study.step_sets, the shipped table puma_cosim.study.set_table)."""
import json
import math
import subprocess
import sys

import pytest

from puma_cosim.study import fuzzy_design as fd, scenarios, set_table, step_sets


def test_the_shipped_table_is_the_derivation():
    """The table the runs use equals a fresh derivation (the 1 ms Jacobi entry, where the
    one-bound worst-case design of fuzzy_design meets it: its bound is the weakest
    joint's, its Ki the same rule's)."""
    shipped = set_table.lookup(1e-3, "jacobi").sets
    assert shipped == step_sets.derive(1e-3, "jacobi")
    assert shipped.A2_ratio == scenarios.DESIGN_RATIO
    assert min(shipped.calm_scale_max) == scenarios.DESIGN_SCALE_MAX
    assert shipped.Ki == scenarios.DESIGN_KI
    assert {(s.step_s, s.algorithm) for s in set_table.table()} == {
        (h, a) for h in set_table.TABLE_STEPS for a in set_table.ALGORITHMS}


@pytest.mark.parametrize("sets", set_table.table(), ids=lambda s: f"{s.step_s:g}-{s.algorithm}")
def test_every_joint_keeps_both_margins_at_its_bound(sets):
    """6 dB and 30 deg at each joint's own bound, calm (no integral) and extended (its
    integral), and a bound above A0; the smallest joint sits on the phase margin's edge
    (the bound is the end of its range, not a value inside it)."""
    for bounds, ki in ((sets.calm_scale_max, (0.0,) * 3),
                       (sets.extended_scale_max, sets.Ki)):
        margins = step_sets.margins_at(bounds, sets.A2_ratio, sets.step_s, sets.algorithm,
                                       ki=ki)
        for (gain, phase), bound in zip(margins, bounds):
            assert bound > fd.A0
            assert gain >= sets.gain_margin_dB - 0.01 and phase >= sets.phase_margin_deg - 0.05
        assert min(p for _, p in margins) < sets.phase_margin_deg + 1.0


def test_a_step_between_the_tables_takes_the_next_larger_and_keeps_the_margins():
    choice = set_table.lookup(1.5e-4, "jacobi")
    assert choice.sets.step_s == 2e-4 and choice.kept
    assert "the table's next larger step" in choice.describe()
    margins = step_sets.margins_at(choice.sets.calm_scale_max, choice.sets.A2_ratio, 1.5e-4)
    assert all(g >= 6.0 and p >= 30.0 for g, p in margins)
    exact = set_table.lookup(1e-4, "gauss-seidel")
    assert exact.describe() == "derived for h = 0.1 ms under gauss-seidel"
    beyond = set_table.lookup(3e-3, "jacobi")
    assert beyond.sets.step_s == 2e-3 and not beyond.kept
    assert "the margins are not kept at h = 3 ms" in beyond.describe()
    with pytest.raises(ValueError, match="unknown algorithm 'seidel'"):
        set_table.lookup(1e-4, "seidel")


def test_the_sets_grow_with_a_smaller_step_and_without_the_delay():
    small, large = set_table.lookup(1e-4).sets, set_table.lookup(1e-3).sets
    assert all(a > b for a, b in zip(small.calm_scale_max, large.calm_scale_max))
    gauss = set_table.lookup(1e-3, "gauss-seidel").sets
    assert all(a > b for a, b in zip(gauss.calm_scale_max, large.calm_scale_max))


def test_each_joint_reaches_its_bound_within_the_stated_part_of_the_circle():
    reach = step_sets.reach_time()
    assert reach == pytest.approx(0.2)           # a tenth of the 2 s circle
    for s in set_table.table():
        for bounds, rate in ((s.calm_scale_max, s.calm_rate),
                             (s.extended_scale_max, s.extended_rate)):
            times = [(b - fd.A0) / (rate * fd.A0) for b in bounds]
            assert max(times) <= reach and max(times) > 0.99 * reach


def test_no_set_exists_where_even_A0_loses_the_margins():
    with pytest.raises(ValueError, match="no set keeps 6 dB and 30 deg at h = 0.005 s"):
        step_sets.derive(5e-3, "jacobi")


def test_the_scenarios_take_the_set_of_the_runs_step_and_algorithm():
    spec = scenarios.scenario("paper-a", "fuzzy", "calm", 1e-3, "gauss-seidel")
    sets = set_table.lookup(1e-3, "gauss-seidel").sets
    c = spec.parameters["controller"]
    assert [c[f"scale_max[{k}]"] for k in (1, 2, 3)] == list(sets.calm_scale_max)
    assert c["rate"] == sets.calm_rate and c["A2_ratio"] == sets.A2_ratio
    assert spec.variant_basis == "derived for h = 1 ms under gauss-seidel"
    former = scenarios.scenario("paper-a", "fuzzy", "calm-1ms", 1e-4).parameters["controller"]
    assert former["scale_max[3]"] == scenarios.DESIGN_SCALE_MAX and "rate" not in former
    assert scenarios.scenario("paper-a", "pd", "calm").variant_basis is None


def test_looking_a_set_up_adds_well_under_0_2_s_to_a_run():
    """Cold, in a fresh process: read the table and pick the set."""
    code = ("import time; from puma_cosim.study import scenarios; t = time.perf_counter(); "
            "scenarios.scenario('paper-b', 'fuzzy', 'extended', 1e-4, 'jacobi'); "
            "print(time.perf_counter() - t)")
    took = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout)
    assert took < 0.2
