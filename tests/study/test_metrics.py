"""puma_cosim.study.metrics: every-step tracking and chattering metrics against hand-made signals."""
import math

import numpy as np
import pytest

from puma_cosim.study import metrics
from puma_cosim.master.recorders import structured

H = 1e-4


def table(t, v, pos1=None, i=None):
    """A results table with wrist centre, reference, voltages (3 joints) and currents."""
    names = (["time"] + [f"plant.pos[{k}]" for k in (1, 2, 3)]
             + [f"trajectory.pos_ref[{k}]" for k in (1, 2, 3)]
             + [f"controller.v[{k}]" for k in (1, 2, 3)] + [f"plant.i[{k}]" for k in (1, 2, 3)])
    zeros = np.zeros_like(t)
    cols = [t, zeros if pos1 is None else pos1, zeros, zeros, zeros, zeros, zeros,
            *[v[:, k] for k in range(3)], *[(zeros if i is None else i[:, k]) for k in range(3)]]
    return structured(names, np.column_stack(cols))


def grid(stop=2.0):
    return np.arange(round(stop / H) + 1) * H


@pytest.mark.parametrize("start,stop,expected", [(0.0, 2.0, 1.5), (0.0, 1.0, 0.5),
                                                 (0.0, 0.2, 0.1), (1.0, 1.6, 1.3)])
def test_steady_state_window_is_the_last_half_second_or_the_second_half(start, stop,
                                                                       expected):
    assert metrics.steady_state_start(start, stop) == pytest.approx(expected)


def test_constant_voltages_are_calm():
    t = grid()
    m = metrics.tracking_metrics(table(t, np.full((len(t), 3), 39.0)))
    assert m["voltage_step_rms_V"] == [0.0, 0.0, 0.0]
    assert m["voltage_verdict"] == "calm"
    assert m["steady_state_window_s"] == [1.5, 2.0]


def test_a_relay_square_wave_is_a_limit_cycle_and_its_step_rms_is_exact():
    t = grid()
    v = np.zeros((len(t), 3))
    v[:, 2] = np.where((np.arange(len(t)) // 5) % 2, 10.0, -10.0)   # period 10 steps
    m = metrics.tracking_metrics(table(t, v))
    # in the window (1.5, 2.0]: 5000 differences, one jump of 20 V every 5 steps
    assert m["voltage_step_rms_V"][2] == pytest.approx(math.sqrt(20.0 ** 2 / 5), rel=1e-3)
    assert m["voltage_step_rms_V"][:2] == [0.0, 0.0]
    assert m["voltage_step_reversals"][2] == 999          # 1000 jumps alternate
    assert m["voltage_verdict"] == "limit cycle"


def test_a_ramp_and_a_decaying_ring_are_settling_not_a_limit_cycle():
    t = grid()
    ramp = np.zeros((len(t), 3))
    ramp[:, 0] = 0.2 * np.arange(len(t))                 # 0.2 V per step, one direction
    assert metrics.tracking_metrics(table(t, ramp))["voltage_verdict"] == "settling"
    ring = np.zeros((len(t), 3))
    ring[:, 1] = 50.0 * np.exp(-(t - 1.5).clip(0) / 0.02) * np.sin(2 * np.pi * 500 * t)
    m = metrics.tracking_metrics(table(t, ring))
    assert m["voltage_step_rms_V"][1] > metrics.CALM_STEP_V
    assert m["voltage_verdict"] == "settling"


def test_errors_energy_and_recovery_against_hand_values():
    t = grid()
    pos1 = np.where((t > 1.2) & (t < 1.45), 2e-3, 1e-4)   # error 2 mm, then 0.1 mm
    v = np.full((len(t), 3), 2.0)
    i = np.full((len(t), 3), 0.5)
    m = metrics.tracking_metrics(table(t, v, pos1, i))
    assert m["max_error_m"] == pytest.approx(2e-3)
    assert m["steady_state_max_error_m"] == pytest.approx(1e-4)
    assert m["final_error_m"] == pytest.approx(1e-4)
    assert m["last_error_above_1mm_s"] == pytest.approx(1.4499, abs=H)
    assert m["electric_energy_J"] == pytest.approx(3 * 2.0 * 0.5 * 2.0, rel=1e-12)
    n_high = np.count_nonzero((t > 1.2) & (t < 1.45))
    assert m["rms_error_m"] == pytest.approx(math.sqrt(
        (n_high * 4e-6 + (len(t) - n_high) * 1e-8) / len(t)), rel=1e-12)


def test_blocks_of_any_size_give_the_one_shot_metrics():
    rng = np.random.default_rng(1)
    t = grid(0.3)
    v = np.cumsum(rng.normal(0, 0.1, (len(t), 3)), axis=0)
    i = rng.normal(0, 1, (len(t), 3))
    data = table(t, v, 1e-3 * rng.random(len(t)), i)
    whole = metrics.tracking_metrics(data)
    m = metrics.TrackingMetrics(window=tuple(whole["steady_state_window_s"]))
    names = m.select(data.dtype.names)
    values = np.column_stack([data[n] for n in names])
    cuts = [0, 1, 7, 256, 700, 1999, len(t)]
    for a, b in zip(cuts, cuts[1:]):
        m.update(t[a:b], values[a:b])
    split = m.result()
    assert split.keys() == whole.keys()
    for key, value in whole.items():
        if isinstance(value, (float, list)):
            assert split[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        else:
            assert split[key] == value, key


def test_no_wrist_centre_no_metrics():
    data = structured(["time", "x.y"], [[0.0, 1.0], [0.1, 2.0]])
    assert metrics.tracking_metrics(data) == {}


def test_flat_spreads_joint_lists_for_a_csv_row():
    assert metrics.flat({"a": 1.0, "voltage_step_rms_V": [1, 2, 3], "scaling": {"x": 1},
                         "steady_state_window_s": [1.5, 2.0]}) == {
        "a": 1.0, "voltage_step_rms_V[1]": 1, "voltage_step_rms_V[2]": 2,
        "voltage_step_rms_V[3]": 3}


@pytest.mark.parametrize("x, text", [(2.13456e-5, "0.0000213"), (4.6, "4.60"), (22.04, "22.0"),
                                     (123.4, "123"), (0.0, "0"), (-0.5, "-0.500")])
def test_numbers_are_shown_with_significant_digits(x, text):
    assert metrics.significant(x) == text


@pytest.mark.parametrize("x, text", [(4.5694, "4.569"), (0.084, "0.084"), (2.13e-5, "0.0000213"),
                                     (0.0, "0.000")])
def test_table_millimetres_keep_three_decimals_but_never_show_zero_for_a_small_error(x, text):
    assert metrics.millimetres(x) == text
