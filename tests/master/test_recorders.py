"""Recorders: CSV rows every ``interval`` steps, exact round trip, flushed while running;
the every-step envelope."""
import math

import numpy as np
import pytest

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


def test_the_default_record_period_is_one_millisecond():
    assert [interval_for(h) for h in (1e-4, 1e-3, 5e-3)] == [10, 1, 1]
