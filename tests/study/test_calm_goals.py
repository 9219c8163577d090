"""The built-in sets are calm and the extended controller meets its goals.

Whole 2 s runs of scenarios A and B in process (``puma_cosim.study.reference.simulate``: the
samples of the FMU co-simulation bit for bit, tests/study/test_equivalence.py),
every step measured by ``puma_cosim.study.metrics``, at h = 0.1 ms and 1 ms under both algorithms.
"""
import pytest

from puma_cosim.study import metrics, reference

CORNERS = [(1e-4, "jacobi"), (1e-4, "gauss-seidel"), (1e-3, "jacobi"), (1e-3, "gauss-seidel")]
PULSE_END = 1.3


def run(scenario, variant, step, algorithm):
    lp = reference.loop(scenario, "fuzzy", variant=variant, step=step, algorithm=algorithm)
    data = reference.simulate(lp, step=step, algorithm=algorithm, interval=1)
    return metrics.tracking_metrics(data)


@pytest.mark.parametrize("step,algorithm", CORNERS)
@pytest.mark.parametrize("scenario", ["paper-a", "paper-b"])
def test_default_set_is_calm(scenario, step, algorithm):
    """The set derived for the run's step and algorithm: calm everywhere, and at the
    paper's 0.1 ms at most 1.5 mm in A and 3 mm in B (the issue's targets)."""
    m = run(scenario, "calm", step, algorithm)
    assert m["voltage_verdict"] == "calm"
    assert max(m["voltage_step_rms_V"]) <= 0.05
    assert m["peak_voltage_V"] <= 60.0
    if step == 1e-4:
        assert m["steady_state_max_error_m"] <= (1.5e-3 if scenario == "paper-a" else 3e-3)


@pytest.mark.parametrize("scenario", ["paper-a", "paper-b"])
def test_the_former_single_set_stays_calm_and_larger(scenario):
    """calm-1ms (one bound for all joints, derived for 1 ms): calm at 0.1 ms, but its
    error is what the per-step set improves on."""
    former, derived = run(scenario, "calm-1ms", 1e-4, "jacobi"), run(scenario, "calm", 1e-4,
                                                                      "jacobi")
    assert former["voltage_verdict"] == "calm"
    assert former["steady_state_max_error_m"] > 2 * derived["steady_state_max_error_m"]


@pytest.mark.parametrize("step,algorithm", CORNERS)
def test_extended_meets_its_goals_in_a(step, algorithm):
    m = run("paper-a", "extended", step, algorithm)
    assert m["steady_state_max_error_m"] <= 0.02e-3           # the stretch goal
    assert max(m["voltage_step_rms_V"]) <= 0.05 and m["voltage_verdict"] == "calm"
    assert m["peak_voltage_V"] <= 60.0


@pytest.mark.parametrize("step,algorithm", CORNERS)
def test_extended_meets_its_goals_in_b(step, algorithm):
    m = run("paper-b", "extended", step, algorithm)
    assert m["steady_state_max_error_m"] <= 1.0e-3
    assert m["last_error_above_1mm_s"] - PULSE_END <= 0.3     # back under 1 mm in 0.3 s
    assert max(m["voltage_step_rms_V"]) <= 0.05 and m["voltage_verdict"] == "calm"
    assert m["peak_voltage_V"] <= 60.0


def test_the_former_default_is_a_limit_cycle():
    """The check can fail: the tuned set chatters (and is labelled so)."""
    from puma_cosim.study.scenarios import VARIANTS

    m = run("paper-a", "tuned", 1e-4, "jacobi")
    assert m["voltage_verdict"] == "limit cycle" and min(m["voltage_step_rms_V"]) > 1.0
    assert VARIANTS["tuned"].chatters and "chattering" in VARIANTS["tuned"].label
