"""Recorders: CSV rows every ``interval`` steps, exact round trip, flushed while running;
the every-step envelope."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puma_cosim.master import Connection, Manipulator, Observer, Simulation, System
from puma_cosim.master.recorders import Recorder, StepEnvelope, interval_for, read_results
from fake_fmu import FakeBackend

QUIET = dict(log=lambda *args: None)


def chain():
    return System({"src": "Counter", "a1": "Affine", "a2": "Affine"},
                  (Connection("src", "y", "a1", "u"), Connection("a1", "y", "a2", "u")),
                  {"a1": {"k": 1 / 3, "c": math.pi}})


class Every(Observer):
    def __init__(self):
        self.t, self.rows = [], []

    def observe(self, sim, n, t):
        self.t.append(t)
        self.rows.append(sim.reader(sim.output_names)())


def test_recorder_interval_header_units_and_exact_round_trip(tmp_path):
    rec = Recorder(tmp_path / "out" / "results.csv", interval=3)
    every = Every()
    Simulation(chain(), 0.1, 1.0, observers=[rec, every], backend=FakeBackend(), **QUIET).run()
    data = read_results(rec.path)
    assert data.dtype.names == ("time", "src.y", "src.n", "src.t_seen", "src.h_seen", "a1.y",
                                "a2.y")
    assert list(data["time"]) == [every.t[n] for n in (0, 3, 6, 9)]
    rows = np.array(every.rows)[::3]
    for k, name in enumerate(data.dtype.names[1:]):
        assert np.array_equal(data[name], rows[:, k]), name      # bit-exact
    assert rec.units_path.read_text().count('"time": "s"') == 1


def test_recorder_flushes_while_running_and_after_a_crash(tmp_path):
    path = tmp_path / "results.csv"
    seen = []

    class Peek(Observer):
        def observe(self, sim, n, t):
            if n == 10:
                seen.append(len(read_results(path)))

    class Crash(Manipulator):
        def manipulate(self, sim, n, t):
            if n == 50:
                raise KeyboardInterrupt

    rec = Recorder(path, flush_rows=1)
    with pytest.raises(KeyboardInterrupt):
        Simulation(chain(), 0.01, 1.0, observers=[rec, Peek()], manipulators=[Crash()],
                   backend=FakeBackend(), **QUIET).run()
    assert seen == [11]  # rows n = 0..10 on disk while running
    assert list(read_results(path)["src.y"]) == [float(n * n) for n in range(51)]


def test_envelope_holds_the_extremes_of_every_step_between_rows():
    env = StepEnvelope(["src.y", "nope.y"], interval=4)
    Simulation(chain(), 0.1, 2.0, observers=[env], backend=FakeBackend(), **QUIET).run()
    t, ranges = env.table()
    assert list(ranges) == ["src.y"]                     # not an exchanged output: skipped
    low, high = ranges["src.y"]
    assert np.allclose(t, 0.4 * np.arange(6)) and len(low) == 6
    # row b: the steps since row b - 1, (4b - 3 .. 4b); y = n^2 grows, so (4b-3)^2 .. (4b)^2
    b = np.arange(1, 6)
    assert list(low[1:]) == list((4 * b - 3.0) ** 2) and list(high[1:]) == list((4 * b) ** 2.0)
    assert (low[0], high[0]) == (0.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(interval=st.integers(1, 7), blocks=st.lists(st.integers(1, 40), min_size=1, max_size=8),
       seed=st.integers(0, 2**32 - 1))
def test_the_envelope_of_blocks_cut_anywhere_is_each_rows_minimum_and_maximum(interval, blocks,
                                                                             seed):
    """Blocks of any length, starting anywhere between rows: row b holds the extremes of the
    steps (b - 1) k + 1 .. b k, row 0 the initial values (NaN propagates, as min/max do)."""
    class Sim:
        output_names, start, step = ["u", "w"], 0.0, 0.5
        n_steps = sum(blocks) - 1

    values = np.random.default_rng(seed).normal(size=(sum(blocks), 2))
    values[values > 2.5] = np.nan
    env = StepEnvelope(["u", "w"], interval)
    env.step_variables(Sim)
    first = 0
    for size in blocks:
        env.on_steps(Sim, first, values[first:first + size])
        first += size
    t, ranges = env.table()
    rows = -(-np.arange(len(values)) // interval)          # the row of each step n
    assert len(t) == rows[-1] + 1
    for k, name in enumerate(["u", "w"]):
        low, high = ranges[name]
        for b in range(len(t)):
            mine = values[rows == b, k]
            assert np.array_equal([low[b], high[b]], [mine.min(), mine.max()], equal_nan=True)


def test_the_default_record_period_is_one_millisecond():
    assert [interval_for(h) for h in (1e-4, 1e-3, 5e-3)] == [10, 1, 1]


REALS = ["src.y", "src.t_seen", "src.h_seen", "a1.y", "a2.y"]   # not src.n, an Integer


def recorded(system, tmp_path, name, variables, interval=3, step=0.1, stop=2.0, **kwargs):
    rec = Recorder(tmp_path / f"{name}.csv", variables, interval=interval, flush_rows=4)
    result = Simulation(system, step, stop, observers=[rec], backend=FakeBackend(), **QUIET,
                        **kwargs).run()
    return rec, result, read_results(rec.path)


@pytest.mark.parametrize("runner", ["native", "python"])
def test_rows_taken_from_the_steps_are_the_rows_an_observer_reads(tmp_path, runner):
    """Reals only: a step observer, the loop never stopping for it; with the Integer
    src.n: an observer called at its rows. The same rows, to the bit."""
    from puma_cosim.master import stepping

    run = {"native": stepping.run_native, "python": stepping.run_python}[runner]
    tapped, _, taken = recorded(chain(), tmp_path, "tapped", REALS, runner=run)
    observed, _, read = recorded(chain(), tmp_path, "observed", REALS + ["src.n"], runner=run)
    assert tapped.interval > 1 << 60 and observed.interval == 3           # the two roles
    assert list(taken["time"]) == list(read["time"]) == [0.1 * n for n in range(0, 21, 3)]
    for name in ("time", *REALS):
        assert taken[name].tobytes() == read[name].tobytes(), name


@pytest.mark.parametrize("fraction, last", [(1.0, 7), (0.5, 6)])
def test_both_roles_record_the_last_point_of_a_run_an_fmu_ended(tmp_path, fraction, last):
    """Ender ends the run in its step from t = 0.6 (n = 6), at its end or inside it: the
    last point (n = 7 or 6) is recorded whatever the interval (3)."""
    system = System({"src": "Counter", "e": "Ender"}, (Connection("src", "y", "e", "u"),),
                    {"e": {"end_at": 0.55, "end_fraction": fraction}})
    tapped, result, taken = recorded(system, tmp_path, "tapped", ["src.y", "e.y"])
    observed, _, read = recorded(system, tmp_path, "observed", ["src.y", "e.y", "src.n"])
    assert tapped.interval > 1 << 60 and result.steps == last
    rows = [0, 3, 6] + ([last] if last % 3 else [])
    assert list(taken["time"]) == list(read["time"]) == [0.1 * n for n in rows]
    for name in ("src.y", "e.y"):
        assert taken[name].tobytes() == read[name].tobytes(), name


class StopAt(Manipulator):
    def __init__(self, n, every):
        self.n, self.every = n, every

    def manipulate(self, sim, n, t):
        if n == self.n:
            sim.request_stop("asked", every=self.every)


@pytest.mark.parametrize("asked, every, stopped", [(4, 3, 6), (6, 3, 9), (4, 1, 5), (5, 7, 7)])
def test_a_stop_asked_for_every_k_steps_comes_at_the_next_multiple(tmp_path, asked, every,
                                                                    stopped):
    rec = Recorder(tmp_path / "r.csv", REALS, interval=every)
    result = Simulation(chain(), 0.1, 2.0, observers=[rec], manipulators=[StopAt(asked, every)],
                        backend=FakeBackend(), **QUIET).run()
    assert result.status.name == "STOPPED" and result.steps == stopped
    assert read_results(rec.path)["time"][-1] == 0.1 * stopped       # its last row: the stop


@pytest.mark.parametrize("variables", [REALS, REALS + ["src.n"]], ids=["tapped", "observed"])
def test_nothing_is_written_while_initializing_however_long_it_takes(tmp_path, monkeypatch,
                                                                     variables):
    """The CLI clears a previous run's results after the start values were accepted: the
    first row (n = 0) waits for the next, however slow the initialization was."""
    from puma_cosim.master import recorders

    clock = iter(range(0, 10 ** 6, 10))                # 10 s later at every look
    monkeypatch.setattr(recorders._time, "monotonic", lambda: float(next(clock)))
    rec = Recorder(tmp_path / "r.csv", variables, flush_seconds=0.5)
    sim = Simulation(chain(), 0.1, 1.0, observers=[rec], backend=FakeBackend(), **QUIET)
    assert sim.initialize().ok and not rec.path.exists()
    assert sim.step_to(0.2).ok and len(read_results(rec.path)) >= 2
    sim.close()
