"""Sample-exact step-exchange tests of the master, with real (pythonfmu) FMUs.

Tiny FMUs (tests/tiny_fmus): ``Counter`` outputs ``y = n**2`` after its n-th doStep and the
(t, h) it was called with; ``Affine`` outputs ``y = k*u + c`` of the input held during the
step (start values 0, defaults k = c = 1); ``Faulty`` passes ``u`` through and discards,
fails or emits NaN on request. Expected sequences are derived by hand in each test.
"""
import math

import numpy as np
import pytest

from cosim.master import RunStatus, Simulation, SimulationError, default_order
from cosim.master.recorders import Recorder, read_results
from cosim.master.ssp import Connection, System, write_ssp

QUIET = dict(log=lambda *args: None)


class Samples:
    """In-memory observer: every communication point's time and values of ``names``."""

    def __init__(self, names=None):
        self.names, self.read, self.t, self.rows = names, None, [], []

    def __call__(self, sim, n, t):
        if self.read is None:
            self.names = self.names or sim.output_names
            self.read = sim.reader(self.names)
        assert n == len(self.t)
        self.t.append(t)
        self.rows.append(self.read())

    def __getitem__(self, name):
        return np.array([row[self.names.index(name)] for row in self.rows])


def chain(tiny_fmus, hops=3):
    """src -> a1 -> ... -> a<hops>, every a_k adding 1."""
    names = ["src"] + [f"a{k}" for k in range(1, hops + 1)]
    comps = {n: tiny_fmus["Counter" if n == "src" else "Affine"] for n in names}
    conns = [Connection(a, "y", b, "u") for a, b in zip(names, names[1:])]
    return System(comps, tuple(conns))


def loop(tiny_fmus):
    """A: y = u + 1 and B: y = 2 u, each feeding the other."""
    return System({"A": tiny_fmus["Affine"], "B": tiny_fmus["Affine"]},
                  (Connection("A", "y", "B", "u"), Connection("B", "y", "A", "u")),
                  {"B": {"k": 2.0, "c": 0.0}})


def simulate(system, step=0.1, stop=1.0, **kwargs):
    samples = Samples()
    result = Simulation(system, step, stop, observers=[samples], **QUIET, **kwargs).run()
    return result, samples


def test_chain_jacobi_value_reaches_hop_k_after_k_steps(tiny_fmus):
    result, s = simulate(chain(tiny_fmus), stop=2.0)
    assert result.ok and result.steps == 20
    n = np.arange(21)
    assert np.array_equal(s["src.y"], n**2)
    for k in (1, 2, 3):
        # a_k(t_{n+1}) = a_{k-1}(t_n) + 1, all starting at 0  =>  (n-k)^2 + k once n >= k
        expected = np.where(n >= k, (n - k) ** 2 + k, n)
        assert np.array_equal(s[f"a{k}.y"], expected), k


def test_chain_gauss_seidel_propagates_within_the_step(tiny_fmus):
    system = chain(tiny_fmus)
    assert default_order(system) == ["src", "a1", "a2", "a3"]
    result, s = simulate(system, stop=2.0, algorithm="gauss-seidel")
    n = np.arange(21)
    for k in (1, 2, 3):
        # a_k(t_{n+1}) = a_{k-1}(t_{n+1}) + 1  =>  n^2 + k for n >= 1
        assert np.array_equal(s[f"a{k}.y"], np.where(n >= 1, n**2 + k, 0)), k


def test_gauss_seidel_reverse_order_behaves_like_jacobi_for_a_chain(tiny_fmus):
    _, jac = simulate(chain(tiny_fmus))
    _, rev = simulate(chain(tiny_fmus), algorithm="gauss-seidel", order=["a3", "a2", "a1", "src"])
    for name in jac.names:
        assert np.array_equal(jac[name], rev[name]), name


def test_feedback_loop_jacobi(tiny_fmus):
    _, s = simulate(loop(tiny_fmus), stop=3.0)
    a, b = [0.0], [0.0]
    for _ in range(30):  # a' = b + 1, b' = 2 a, both from t_n
        a, b = a + [b[-1] + 1], b + [2 * a[-1]]
    assert list(s["A.y"][:7]) == [0, 1, 1, 3, 3, 7, 7]
    assert list(s["B.y"][:7]) == [0, 0, 2, 2, 6, 6, 14]
    assert np.array_equal(s["A.y"], a) and np.array_equal(s["B.y"], b)


@pytest.mark.parametrize("order", [None, ["A", "B"], ["B", "A"]])
def test_feedback_loop_gauss_seidel(tiny_fmus, order):
    _, s = simulate(loop(tiny_fmus), stop=3.0, algorithm="gauss-seidel", order=order)
    a, b = [0.0], [0.0]
    for _ in range(30):
        if order == ["B", "A"]:  # b' = 2 a(t_n), then a' = b' + 1
            b.append(2 * a[-1])
            a.append(b[-1] + 1)
        else:  # default order breaks the cycle at A, the first component: a' = b + 1, b' = 2 a'
            a.append(b[-1] + 1)
            b.append(2 * a[-1])
    assert np.array_equal(s["A.y"], a) and np.array_equal(s["B.y"], b)
    if order is None:
        assert list(s["A.y"][:4]) == [0, 1, 3, 7]


def test_time_grid_is_exact_over_1e5_steps(tiny_fmus):
    t0, h, steps = 0.1, 1e-3, 100_000
    samples = Samples(["src.t_seen", "src.h_seen", "src.n"])
    sim = Simulation(System({"src": tiny_fmus["Counter"]}), h, t0 + steps * h, start=t0,
                     observers=[samples], **QUIET)
    result = sim.run()
    assert result.ok and result.steps == steps and result.time == t0 + steps * h
    grid = t0 + np.arange(steps + 1) * h
    assert np.array_equal(samples.t, grid)
    assert np.array_equal(samples["src.t_seen"][1:], grid[:-1])  # doStep(t_n, h) for every n
    assert np.all(samples["src.h_seen"][1:] == h)
    assert np.array_equal(samples["src.n"], np.arange(steps + 1))
    assert not np.array_equal(t0 + np.cumsum(np.full(steps, h)), grid[1:])  # accumulation drifts


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_step_to_t1_then_t2_equals_one_run(tiny_fmus, algorithm):
    _, whole = simulate(loop(tiny_fmus), stop=2.0, algorithm=algorithm)
    parts = Samples()
    with Simulation(loop(tiny_fmus), 0.1, 2.0, algorithm=algorithm, observers=[parts], **QUIET) as sim:
        assert sim.initialize().ok
        assert sim.step_to(0.7).time == 0.7000000000000001  # 7 * 0.1
        assert sim.step_to(2.0).steps == 20
    assert parts.t == whole.t
    assert np.array_equal(np.array(parts.rows), np.array(whole.rows))


def test_libcosim_samples_equal_our_jacobi(tiny_fmus, tmp_path):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    system = chain(tiny_fmus).replace(parameters={"a2": {"c": 2.0}, "a3": {"k": 0.5}})
    path = write_ssp(system, tmp_path / "chain.ssp")
    steps, h_ns = 12, 100_000_000
    _, ours = simulate(system, step=0.1, stop=1.2)

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(path), step_size=h_ns)
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer)
    y_ref = {}
    for name in system.components:
        index = execution.slave_index_from_instance_name(name)
        ref = next(v.reference for v in execution.slave_variables(index) if v.name == b"y")
        y_ref[name] = (index, ref)
        observer.start_time_series(index, ref, CosimVariableType.REAL)
    assert execution.step(steps)
    for name, (index, ref) in y_ref.items():
        # one sample per call: libcosimpy 0.0.6 trims as many samples as it finds step
        # number 0, which drops one genuine sample from any batch that starts at step 0
        samples = [observer.time_series_real_samples(index, ref, i, 2) for i in range(steps + 1)]
        times, step_numbers, values = ([s[j][0] for s in samples] for j in range(3))
        # libcosim sample i: step number i at t = i*h, the value after i steps = our row n = i
        assert step_numbers == list(range(steps + 1))
        assert times == [i * h_ns for i in range(steps + 1)]
        assert values == list(ours[f"{name}.y"]), name


def test_start_values_overrides_and_manipulators(tiny_fmus):
    def bump(sim, n, t):
        if n == 3:
            sim.set("a1.c", 100.0)  # tunable parameter, effective from the step at t_3

    system = chain(tiny_fmus, hops=1).replace(parameters={"a1": {"k": 3.0, "c": 5.0}})
    _, s = simulate(system, stop=0.6, overrides={"a1.c": 0.5}, manipulators=[bump])
    # a1(t_{n+1}) = 3 src(t_n) + c, c = 0.5 (override beats binding) until the step from t_3
    assert list(s["a1.y"]) == [0.0, 0.5, 3.5, 12.5, 127.0, 148.0, 175.0]


def test_manipulator_cannot_write_a_connected_input(tiny_fmus):
    def meddle(sim, n, t):
        sim.set("a1.u", 1.0)

    with pytest.raises(SimulationError, match="a1.u.*driven by a connection"):
        simulate(chain(tiny_fmus, hops=1), manipulators=[meddle])


def test_step_must_divide_the_interval(tiny_fmus):
    with pytest.raises(SimulationError, match="not a whole number"):
        Simulation(chain(tiny_fmus), 0.3, 1.0)
    with pytest.raises(SimulationError, match="a1.kk.*did you mean 'k'"):
        Simulation(chain(tiny_fmus), 0.1, 1.0, overrides={"a1.kk": 1.0})


def faulty_system(tiny_fmus, tmp_path, **params):
    """src -> f (Faulty) -> a1; ``f`` notes every FMI call in ``calls.txt``."""
    log = tmp_path / "calls.txt"
    return System({"src": tiny_fmus["Counter"], "f": tiny_fmus["Faulty"], "a1": tiny_fmus["Affine"]},
                  (Connection("src", "y", "f", "u"), Connection("f", "y", "a1", "u")),
                  {"f": {"call_log": str(log), **params}}), log


def test_discard_stops_at_last_good_time_and_keeps_results(tiny_fmus, tmp_path):
    system, calls = faulty_system(tiny_fmus, tmp_path, discard_at=0.5)
    logged = []
    rec = Recorder(tmp_path / "results.csv")
    result = Simulation(system, 0.1, 1.0, observers=[rec],
                        log=lambda *m: logged.append(m)).run()
    assert result.status is RunStatus.DISCARD
    assert (result.time, result.steps) == (0.5, 5)
    assert "'f'" in result.message and "fmi2DoStep" in result.message
    assert "cannot step from t=0.5" in result.message  # the FMU's own log message
    assert ("f", "DISCARD", "logStatusDiscard", "cannot step from t=0.5") in logged
    assert list(read_results(rec.path)["time"]) == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4, 0.5]
    assert calls.read_text().splitlines()[-1] == "terminate"  # Discard: still terminated


def test_fatal_makes_no_further_calls(tiny_fmus, tmp_path):
    system, calls = faulty_system(tiny_fmus, tmp_path, error_at=0.30000000000000004)
    result = simulate(system)[0]
    # a Python exception in a pythonfmu slave becomes fmi2Fatal
    assert result.status is RunStatus.FATAL and (result.time, result.steps) == (0.30000000000000004, 3)
    assert "exploded at t=0.30000000000000004" in result.message
    assert calls.read_text().splitlines()[-1] == "do_step 0.30000000000000004"


def test_nan_output_stops_naming_instance_variable_and_time(tiny_fmus, tmp_path):
    system, _ = faulty_system(tiny_fmus, tmp_path, nan_at=0.2)
    result, s = simulate(system, algorithm="gauss-seidel")
    assert result.status is RunStatus.NONFINITE
    assert (result.time, result.steps) == (0.2, 2)
    assert "f.y = nan" in result.message and "t=0.30000000000000004" in result.message
    assert len(s.t) == 3  # rows at t_0..t_2, none with the NaN


# ----------------------------------------------------------------------------- recorder

def test_recorder_interval_header_units_and_exact_round_trip(tiny_fmus, tmp_path):
    system = chain(tiny_fmus, hops=2).replace(parameters={"a1": {"k": 1 / 3, "c": math.pi}})
    rec = Recorder(tmp_path / "out" / "results.csv", interval=3)
    exact = Samples()
    Simulation(system, 0.1, 1.0, observers=[rec, exact], **QUIET).run()
    data = read_results(rec.path)
    assert data.dtype.names == ("time", "src.y", "src.n", "src.t_seen", "src.h_seen", "a1.y", "a2.y")
    assert list(data["time"]) == [exact.t[n] for n in (0, 3, 6, 9)]
    for name in exact.names:
        assert np.array_equal(data[name], exact[name][::3]), name  # bit-exact
    assert rec.units_path.read_text().count('"time": "s"') == 1


def test_recorder_flushes_while_running_and_after_a_crash(tiny_fmus, tmp_path):
    path = tmp_path / "results.csv"
    seen = []

    def peek(sim, n, t):
        if n == 10:
            seen.append(len(read_results(path)))

    def crash(sim, n, t):
        if n == 50:
            raise KeyboardInterrupt

    rec = Recorder(path, flush_rows=1)
    with pytest.raises(KeyboardInterrupt):
        Simulation(chain(tiny_fmus), 0.01, 1.0, observers=[rec, peek], manipulators=[crash], **QUIET).run()
    assert seen == [11]  # rows n = 0..10 on disk while running
    assert list(read_results(path)["src.y"]) == [float(n * n) for n in range(51)]


# ----------------------------------------------------------------------------- step observers
class EveryStep:
    """A step observer keeping the blocks it is handed."""

    def __init__(self, names):
        self.names, self.blocks = names, []

    def step_variables(self, sim):
        return self.names

    def on_steps(self, sim, n_first, values):
        self.blocks.append((n_first, values.copy()))


@pytest.mark.parametrize("runner", ["native", "python"])
def test_step_observers_see_every_step_whatever_the_hook_intervals(tiny_fmus, runner):
    from cosim.master import stepping as exchange

    class Sparse:
        interval = 7                     # the master runs the steps in between natively
        rows = []

        def __call__(self, sim, n, t):
            self.rows.append([sim.get(name) for name in names])

    names = ["a2.y", "src.y"]
    every, sparse = EveryStep(names), Sparse()
    run = {"native": exchange.run_native, "python": exchange.run_python}[runner]
    result = Simulation(chain(tiny_fmus), 0.1, 60.0, observers=[sparse, every], runner=run,
                        **QUIET).run()
    assert result.ok and result.steps == 600
    firsts = [n for n, _ in every.blocks]
    sizes = [len(v) for _, v in every.blocks]
    assert firsts[0] == 0 and sizes[0] == 1        # the initial values
    assert firsts == list(np.cumsum([0] + sizes[:-1]))   # contiguous, no step twice
    assert sum(sizes) == 601 and max(sizes) <= 2048
    rows = np.vstack([v for _, v in every.blocks])
    n = np.arange(601)
    assert np.array_equal(rows[:, 1], n ** 2)                          # src.y = n^2
    assert np.array_equal(rows[:, 0], np.where(n >= 2, (n - 2) ** 2 + 2, n))   # Jacobi
    assert np.array_equal(rows[::7], np.array(sparse.rows))   # the sparse hook's rows


def test_a_step_observer_of_a_non_output_is_refused(tiny_fmus):
    sim = Simulation(chain(tiny_fmus), 0.1, 1.0, observers=[EveryStep(["src.nope"])],
                     **QUIET)
    with pytest.raises(SimulationError, match="src.nope is not an exchanged Real output"):
        sim.initialize()
    sim.close()


@pytest.mark.parametrize("fault", [{"discard_at": 0.5}, {"nan_at": 0.5}])
def test_step_observers_get_every_step_up_to_a_failure(tiny_fmus, tmp_path, fault):
    system, _ = faulty_system(tiny_fmus, tmp_path, **fault)
    every = EveryStep(["src.y", "f.y"])
    result = Simulation(system, 0.1, 1.0, observers=[every], **QUIET).run()
    assert not result.ok and result.steps == 5
    rows = np.vstack([v for _, v in every.blocks])
    assert np.array_equal(rows[:, 0], np.arange(6) ** 2)        # t_0 .. t_5, none after
