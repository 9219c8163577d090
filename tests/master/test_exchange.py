"""Sample-exact step exchange against in-memory fake FMUs (tests/master/fake_fmu.py).

``Counter`` outputs ``y = n**2`` after its n-th doStep and the (t, h) it was called with;
``Affine`` outputs ``y = k*u + c`` of the input held during the step (k = c = 1);
``Holder`` passes an Integer and a Real; ``Faulty`` fails or emits NaN on request;
``Ender`` asks to end the simulation (fmi2Terminated) on request.
Expected sequences are derived by hand in each test; every test runs the compiled
stepping loop and the Python one, which must agree bit for bit.
"""
import math
import os
import signal

import numpy as np
import pytest

from puma_cosim.master import (Connection, Manipulator, Observer, RunStatus, Simulation,
                               SimulationError, StepObserver, System, default_order)
from puma_cosim.master import stepping
from fake_fmu import MODELS, Counter, FakeBackend

RUNNERS = {"native": stepping.run_native, "python": stepping.run_python}


@pytest.fixture(params=sorted(RUNNERS))
def runner(request):
    return RUNNERS[request.param]


class Samples(Observer):
    """Every communication point's time and values of ``names`` (every step)."""

    def __init__(self, names=None, interval=1):
        self.names, self.interval, self.read, self.t, self.rows = names, interval, None, [], []

    def observe(self, sim, n, t):
        if self.read is None:
            self.names = self.names or sim.output_names
            self.read = sim.reader(self.names)
        assert t == sim.start + n * sim.step
        self.t.append(t)
        self.rows.append(self.read())

    def __getitem__(self, name):
        return np.array([row[self.names.index(name)] for row in self.rows])


def chain(hops=3):
    """src -> a1 -> ... -> a<hops>, every a_k adding 1."""
    names = ["src"] + [f"a{k}" for k in range(1, hops + 1)]
    return System({n: "Counter" if n == "src" else "Affine" for n in names},
                  tuple(Connection(a, "y", b, "u") for a, b in zip(names, names[1:])))


def loop():
    """A: y = u + 1 and B: y = 2 u, each feeding the other."""
    return System({"A": "Affine", "B": "Affine"},
                  (Connection("A", "y", "B", "u"), Connection("B", "y", "A", "u")),
                  {"B": {"k": 2.0, "c": 0.0}})


def simulate(system, runner=stepping.run_python, step=0.1, stop=1.0, backend=None,
             observers=(), **kwargs):
    """Run ``system`` on fake FMUs; (result, samples of every step)."""
    samples = Samples()
    result = Simulation(system, step, stop, observers=[samples, *observers], runner=runner,
                        backend=backend or FakeBackend(), log=lambda *a: None, **kwargs).run()
    return result, samples


def test_chain_jacobi_value_reaches_hop_k_after_k_steps(runner):
    result, s = simulate(chain(), runner, stop=2.0)
    assert result.ok and result.steps == 20
    n = np.arange(21)
    assert np.array_equal(s["src.y"], n ** 2)
    for k in (1, 2, 3):
        # a_k(t_{n+1}) = a_{k-1}(t_n) + 1, all starting at 0  =>  (n-k)^2 + k once n >= k
        assert np.array_equal(s[f"a{k}.y"], np.where(n >= k, (n - k) ** 2 + k, n)), k


def test_chain_gauss_seidel_propagates_within_the_step(runner):
    assert default_order(chain()) == ["src", "a1", "a2", "a3"]
    _, s = simulate(chain(), runner, stop=2.0, algorithm="gauss-seidel")
    n = np.arange(21)
    for k in (1, 2, 3):
        # a_k(t_{n+1}) = a_{k-1}(t_{n+1}) + 1  =>  n^2 + k for n >= 1
        assert np.array_equal(s[f"a{k}.y"], np.where(n >= 1, n ** 2 + k, 0)), k


def test_gauss_seidel_reverse_order_behaves_like_jacobi_for_a_chain(runner):
    _, jac = simulate(chain(), runner)
    _, rev = simulate(chain(), runner, algorithm="gauss-seidel", order=["a3", "a2", "a1", "src"])
    for name in jac.names:
        assert np.array_equal(jac[name], rev[name]), name


def test_one_step_makes_the_calls_of_its_algorithm_in_order():
    """Jacobi: every set, every doStep, every get; Gauss-Seidel: set, doStep, get per FMU."""
    for algorithm, expected in (
            ("jacobi", ["a1:fmi2SetReal", "src:fmi2DoStep", "a1:fmi2DoStep", "src:fmi2GetReal",
                        "src:fmi2GetInteger", "a1:fmi2GetReal"]),
            ("gauss-seidel", ["src:fmi2DoStep", "src:fmi2GetReal", "src:fmi2GetInteger",
                              "a1:fmi2SetReal", "a1:fmi2DoStep", "a1:fmi2GetReal"])):
        backend = FakeBackend()
        sim = Simulation(chain(hops=1), 0.1, 1.0, algorithm=algorithm, backend=backend,
                         runner=stepping.run_python, log=lambda *a: None)
        assert sim.initialize().ok
        marks = {name: len(inst.calls) for name, inst in backend.instances.items()}
        assert sim.step_to(0.1).ok
        log = [(name, call[0]) for name, inst in backend.instances.items()
               for call in inst.calls[marks[name]:]]
        # per instance in the order made; across instances the plan's order
        got = [f"{n}:{f}" for n, f in sorted(log, key=lambda x: expected.index(f"{x[0]}:{x[1]}"))]
        assert got == expected, algorithm
        sim.close()


def test_feedback_loop_jacobi(runner):
    _, s = simulate(loop(), runner, stop=3.0)
    a, b = [0.0], [0.0]
    for _ in range(30):  # a' = b + 1, b' = 2 a, both from t_n
        a, b = a + [b[-1] + 1], b + [2 * a[-1]]
    assert list(s["A.y"][:7]) == [0, 1, 1, 3, 3, 7, 7]
    assert np.array_equal(s["A.y"], a) and np.array_equal(s["B.y"], b)


@pytest.mark.parametrize("order", [None, ["A", "B"], ["B", "A"]])
def test_feedback_loop_gauss_seidel(runner, order):
    _, s = simulate(loop(), runner, stop=3.0, algorithm="gauss-seidel", order=order)
    a, b = [0.0], [0.0]
    for _ in range(30):
        if order == ["B", "A"]:  # b' = 2 a(t_n), then a' = b' + 1
            b.append(2 * a[-1])
            a.append(b[-1] + 1)
        else:  # the default order breaks the cycle at A, the first component
            a.append(b[-1] + 1)
            b.append(2 * a[-1])
    assert np.array_equal(s["A.y"], a) and np.array_equal(s["B.y"], b)


def test_every_kind_of_connection(runner):
    """Counter -> Holder: n (Integer) to i; y as 0.5 y - 1 to u (a linear transformation)."""
    system = System({"src": "Counter", "h": "Holder"},
                    (Connection("src", "n", "h", "i"),
                     Connection("src", "y", "h", "u", factor=0.5, offset=-1.0)))
    for algorithm, lag in (("jacobi", 1), ("gauss-seidel", 0)):
        _, s = simulate(system, runner, algorithm=algorithm)
        n = np.arange(11)
        held = np.maximum(n - lag, 0)
        assert list(s["h.j"]) == list(held)
        expected = np.where(n - lag >= 0, 0.5 * held ** 2 - 1.0, 0.0)
        expected[0] = 0.0                     # y before any step
        assert list(s["h.y"]) == list(expected)


def test_native_and_python_loops_agree_bit_for_bit():
    system = System({"src": "Counter", "h": "Holder", "a": "Affine"},
                    (Connection("src", "n", "h", "i"),
                     Connection("src", "y", "h", "u", factor=1 / 3, offset=math.pi),
                     Connection("h", "y", "a", "u")), {"a": {"k": 0.7, "c": 1e-3}})
    for algorithm in ("jacobi", "gauss-seidel"):
        (_, native), (_, python) = (simulate(system, r, stop=3.0, algorithm=algorithm)
                                    for r in RUNNERS.values())
        assert np.array(native.rows).tobytes() == np.array(python.rows).tobytes()


def test_time_grid_is_exact_over_1e5_steps():
    t0, h, steps = 0.1, 1e-3, 100_000
    samples = Samples(["src.t_seen", "src.h_seen", "src.n"], interval=1)
    sim = Simulation(System({"src": "Counter"}), h, t0 + steps * h, start=t0,
                     observers=[samples], backend=FakeBackend(), log=lambda *a: None)
    result = sim.run()
    assert result.ok and result.steps == steps and result.time == t0 + steps * h
    grid = t0 + np.arange(steps + 1) * h
    assert np.array_equal(samples.t, grid)
    assert np.array_equal(samples["src.t_seen"][1:], grid[:-1])  # doStep(t_n, h) for every n
    assert np.all(samples["src.h_seen"][1:] == h)
    assert not np.array_equal(t0 + np.cumsum(np.full(steps, h)), grid[1:])  # accumulation drifts


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_step_to_t1_then_t2_equals_one_run(runner, algorithm):
    _, whole = simulate(loop(), runner, stop=2.0, algorithm=algorithm)
    parts = Samples()
    with Simulation(loop(), 0.1, 2.0, algorithm=algorithm, observers=[parts], runner=runner,
                    backend=FakeBackend(), log=lambda *a: None) as sim:
        assert sim.initialize().ok
        assert sim.step_to(0.7).time == 0.7000000000000001  # 7 * 0.1
        assert sim.step_to(2.0).steps == 20
    assert parts.t == whole.t
    assert np.array_equal(np.array(parts.rows), np.array(whole.rows))


class Calls(Observer, Manipulator):
    """A hook noting the n it is called at."""

    def __init__(self, interval=1):
        self.interval, self.n = interval, []

    def observe(self, sim, n, t):
        assert t == sim.start + n * sim.step
        self.n.append(n)

    manipulate = observe


@pytest.mark.parametrize("pieces", [[13], [7, 13], [1, 2, 3, 10, 13]])
def test_hooks_are_called_on_the_multiples_of_their_interval(runner, pieces):
    every, third, fourth, fifth = Calls(), Calls(3), Calls(4), Calls(5)
    sim = Simulation(chain(1), 0.1, 1.3, observers=[every, third, fourth], manipulators=[fifth],
                     runner=runner, backend=FakeBackend(), log=lambda *a: None)
    assert sim.initialize().ok
    for n in pieces:
        assert sim.step_to(n * 0.1).ok and sim.n == n
    sim.close()
    assert every.n == list(range(14))
    assert third.n == [0, 3, 6, 9, 12] and fourth.n == [0, 4, 8, 12]
    assert fifth.n == [0, 5, 10]     # manipulators: before the step from t_n


def test_plain_functions_are_hooks_too():
    seen, bumped = [], []
    simulate(chain(1), observers=[lambda sim, n, t: seen.append(n)],
             manipulators=[lambda sim, n, t: bumped.append(n)])
    assert seen == list(range(11)) and bumped == list(range(10))


def test_start_values_overrides_and_manipulators(runner):
    class Bump(Manipulator):
        def manipulate(self, sim, n, t):
            if n == 3:
                sim.set("a1.c", 100.0)  # tunable parameter, effective from the step at t_3

    system = chain(hops=1).replace(parameters={"a1": {"k": 3.0, "c": 5.0}})
    _, s = simulate(system, runner, stop=0.6, overrides={"a1.c": 0.5}, manipulators=[Bump()])
    # a1(t_{n+1}) = 3 src(t_n) + c, c = 0.5 (override beats binding) until the step from t_3
    assert list(s["a1.y"]) == [0.0, 0.5, 3.5, 12.5, 127.0, 148.0, 175.0]


def test_manipulator_cannot_write_a_connected_input():
    with pytest.raises(SimulationError, match="a1.u.*driven by a connection"):
        simulate(chain(hops=1), manipulators=[lambda sim, n, t: sim.set("a1.u", 1.0)])


def test_step_must_divide_the_interval():
    with pytest.raises(SimulationError, match="not a whole number"):
        Simulation(chain(), 0.3, 1.0, backend=FakeBackend())
    with pytest.raises(SimulationError, match="a1.kk.*did you mean 'k'"):
        Simulation(chain(), 0.1, 1.0, overrides={"a1.kk": 1.0}, backend=FakeBackend())


def test_a_stop_request_ends_the_run_at_the_next_hook_call(runner):
    class StopAt(Observer):
        interval = 4

        def observe(self, sim, n, t):
            if n == 8:
                sim.request_stop("enough")

    backend = FakeBackend()
    result, s = simulate(chain(1), runner, observers=[StopAt()], backend=backend)
    assert (result.status, result.steps, result.message) == (RunStatus.STOPPED, 8, "enough")
    assert len(s.t) == 9                                   # rows n = 0..8: the last is the last step
    assert backend.instances["a1"].calls[-2:] == [("fmi2Terminate",), ("fmi2FreeInstance",)]


def test_a_stop_requested_inside_an_fmus_call_ends_the_run_at_the_end_of_the_block(runner):
    """As the CLI's second Ctrl-C: a signal handler that runs inside an FMU's doStep (a
    Python FMU runs in this interpreter) asks to stop; the call ends normally and the run
    stops where the master is back between two calls of the stepping loop (256 steps
    each), not at a hook call (there is none before the end)."""
    class Signalling(Counter):
        finished = False

        def step(self, t, h):
            status = super().step(t, h)
            if self.v["n"] == 300:
                os.kill(os.getpid(), signal.SIGINT)     # its handler runs in this call
                Signalling.finished = True
            return status

    backend = FakeBackend({**MODELS, "Counter": Signalling})
    sim = Simulation(chain(1), 1e-3, 10.0, runner=runner, backend=backend, log=lambda *a: None)
    previous = signal.signal(signal.SIGINT, lambda signum, frame: sim.request_stop("interrupted"))
    try:
        result = sim.run()
    finally:
        signal.signal(signal.SIGINT, previous)
    assert Signalling.finished
    assert (result.status, result.steps, result.message) == (RunStatus.STOPPED, 512, "interrupted")
    assert backend.instances["src"].calls[-2:] == [("fmi2Terminate",), ("fmi2FreeInstance",)]


# ----------------------------------------------------------------------------- failures
def faulty(**params):
    """src -> f (Faulty) -> a1."""
    return System({"src": "Counter", "f": "Faulty", "a1": "Affine"},
                  (Connection("src", "y", "f", "u"), Connection("f", "y", "a1", "u")),
                  {"f": params})


def test_discard_stops_at_the_last_good_time_and_every_instance_is_terminated(runner):
    backend = FakeBackend()
    result, s = simulate(faulty(discard_at=0.5), runner, backend=backend)
    assert result.status is RunStatus.DISCARD and (result.time, result.steps) == (0.5, 5)
    assert "'f'" in result.message and "fmi2DoStep" in result.message
    assert len(s.t) == 6
    for inst in backend.instances.values():     # Discard: still terminated and freed
        assert [c[0] for c in inst.calls[-2:]] == ["fmi2Terminate", "fmi2FreeInstance"]


def test_error_frees_the_failing_instance_and_terminates_the_others(runner):
    backend = FakeBackend()
    result, _ = simulate(faulty(error_at=0.3), runner, backend=backend)
    assert result.status is RunStatus.ERROR and result.steps == 3
    assert [c[0] for c in backend.instances["f"].calls[-2:]] == ["fmi2DoStep", "fmi2FreeInstance"]
    assert [c[0] for c in backend.instances["a1"].calls[-2:]] == ["fmi2Terminate",
                                                                  "fmi2FreeInstance"]


def test_fatal_makes_no_further_call_to_any_instance(runner):
    backend = FakeBackend()
    result, _ = simulate(faulty(fatal_at=0.3), runner, backend=backend)
    assert result.status is RunStatus.FATAL and result.steps == 3
    assert backend.instances["f"].calls[-1][0] == "fmi2DoStep"
    for name in ("src", "a1"):      # after the step's calls, nothing: not even a free
        assert backend.instances[name].calls[-1][0] != "fmi2FreeInstance"


def test_nan_output_stops_naming_instance_variable_and_time(runner):
    result, s = simulate(faulty(nan_at=0.2), runner, algorithm="gauss-seidel")
    assert result.status is RunStatus.NONFINITE and (result.time, result.steps) == (0.2, 2)
    assert "f.y = nan" in result.message and "t=0.30000000000000004" in result.message
    assert len(s.t) == 3  # rows at t_0..t_2, none with the NaN


# ----------------------------------------------------------------------------- FMU-requested end
def ending(algorithm_order=None, **params):
    """src (Counter) -> e (Ender) -> a1 (Affine)."""
    return System({"src": "Counter", "e": "Ender", "a1": "Affine"},
                  (Connection("src", "y", "e", "u"), Connection("e", "y", "a1", "u")),
                  {"e": params})


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_an_fmu_ending_at_the_step_end_ends_the_run_there_normally(runner, algorithm):
    """Ender answers Discard + fmi2Terminated in the step from 0.5 with
    LastSuccessfulTime = 0.6: the step counts, every FMU steps, t = 0.6 is the last row.
    Jacobi: e.y(t_n+1) = n^2 + 1, a1.y(t_n+1) = e.y(t_n) + 1 = (n-1)^2 + 2;
    Gauss-Seidel (src, e, a1): e.y(t_n+1) = (n+1)^2 + 1, a1.y(t_n+1) = (n+1)^2 + 2."""
    backend = FakeBackend()
    result, s = simulate(ending(end_at=0.5), runner, backend=backend, algorithm=algorithm)
    assert result.status is RunStatus.ENDED and result.ok
    assert (result.time, result.steps, result.ended_by) == (6 * 0.1, 6, "e")
    assert f"instance 'e' ended the simulation at t={6 * 0.1!r}" in result.message
    n = np.arange(7)
    assert np.allclose(s.t, n * 0.1) and np.array_equal(s["src.y"], n ** 2)
    if algorithm == "jacobi":
        assert np.array_equal(s["e.y"], np.where(n >= 1, (n - 1) ** 2 + 1, 0))
        assert np.array_equal(s["a1.y"], np.where(n >= 2, (n - 2) ** 2 + 2, n))
    else:
        assert np.array_equal(s["e.y"], np.where(n >= 1, n ** 2 + 1, 0))
        assert np.array_equal(s["a1.y"], np.where(n >= 1, n ** 2 + 2, 0))
    for inst in backend.instances.values():     # every FMU stepped to 0.6, then terminated
        steps = [c for c in inst.calls if c[0] == "fmi2DoStep"]
        assert len(steps) == 6 and steps[-1][1] == pytest.approx(0.5)
        assert [c[0] for c in inst.calls[-2:]] == ["fmi2Terminate", "fmi2FreeInstance"]
    assert ("fmi2GetBooleanStatus", 3) in backend.instances["e"].calls


def test_an_fmu_ending_inside_a_step_ends_the_results_at_the_step_start(runner):
    result, s = simulate(ending(end_at=0.5, end_fraction=0.5), runner)
    assert result.status is RunStatus.ENDED and (result.time, result.steps) == (0.5, 5)
    assert "ended the simulation at t=0.55 inside the step from t=0.5" in result.message
    assert "results end at t=0.5" in result.message
    assert len(s.t) == 6 and s.t[-1] == 0.5


@pytest.mark.parametrize("fraction, interval, rows", [
    (1.0, 4, [0, 4, 6]), (1.0, 3, [0, 3, 6]), (0.5, 4, [0, 4, 5]), (0.5, 5, [0, 5])])
def test_the_last_point_of_an_ended_run_is_observed_once_whatever_the_interval(
        runner, fraction, interval, rows):
    sparse = Samples(["src.y"], interval=interval)
    result, _ = simulate(ending(end_at=0.5, end_fraction=fraction), runner,
                         observers=[sparse])
    assert result.status is RunStatus.ENDED
    assert list(sparse["src.y"]) == [n ** 2 for n in rows]


def test_two_fmus_ending_in_the_same_step_are_both_named(runner):
    system = System({"e1": "Ender", "e2": "Ender"}, (Connection("e1", "y", "e2", "u"),),
                    {"e1": {"end_at": 0.3}, "e2": {"end_at": 0.3}})
    result, s = simulate(system, runner)
    assert result.status is RunStatus.ENDED and result.time == pytest.approx(0.4)
    assert "instance 'e1' and 'e2' ended the simulation" in result.message


def test_an_ended_run_stays_ended(runner):
    sim = Simulation(ending(end_at=0.2), 0.1, 1.0, runner=runner, backend=FakeBackend(),
                     log=lambda *a: None)
    assert sim.initialize().ok
    first = sim.step_to(1.0)
    assert first.status is RunStatus.ENDED and sim.step_to(1.0) is first
    sim.close()


def test_a_discard_without_fmi2terminated_is_still_a_failure(runner):
    result, _ = simulate(faulty(discard_at=0.5), runner)
    assert result.status is RunStatus.DISCARD and not result.ok


# ----------------------------------------------------------------------------- step observers
class EveryStep(StepObserver):
    """A step observer keeping the blocks it is handed."""

    def __init__(self, names):
        self.names, self.blocks = names, []

    def step_variables(self, sim):
        return self.names

    def on_steps(self, sim, n_first, values):
        self.blocks.append((n_first, values.copy()))


def test_step_observers_see_every_step_whatever_the_hook_intervals(runner):
    names = ["a2.y", "src.y"]
    every, sparse = EveryStep(names), Samples(names, interval=7)
    result = Simulation(chain(), 0.1, 300.0, observers=[sparse, every], runner=runner,
                        backend=FakeBackend(), log=lambda *a: None).run()
    assert result.ok and result.steps == 3000
    firsts = [n for n, _ in every.blocks]
    sizes = [len(v) for _, v in every.blocks]
    assert firsts[0] == 0 and sizes[0] == 1        # the initial values
    assert firsts == list(np.cumsum([0] + sizes[:-1]))   # contiguous, no step twice
    assert sum(sizes) == 3001 and max(sizes) <= 2048 and len(sizes) > 2
    rows = np.vstack([v for _, v in every.blocks])
    n = np.arange(3001)
    assert np.array_equal(rows[:, 1], n ** 2)                          # src.y = n^2
    assert np.array_equal(rows[:, 0], np.where(n >= 2, (n - 2) ** 2 + 2, n))   # Jacobi
    assert np.array_equal(rows[::7], np.array(sparse.rows))   # the sparse hook's rows


def test_a_hook_that_is_none_is_refused_before_any_fmu_is_loaded():
    """Named as what it is, not as an FMU that could not be loaded."""
    backend = FakeBackend()
    sim = Simulation(chain(), 0.1, 1.0, observers=[object()], backend=backend,
                     log=lambda *a: None)
    with pytest.raises(TypeError, match="not an observer: <object object"):
        sim.initialize()
    assert not sim.instances
    sim.close()


def test_a_step_observer_of_a_non_output_is_refused():
    sim = Simulation(chain(), 0.1, 1.0, observers=[EveryStep(["src.nope"])],
                     backend=FakeBackend(), log=lambda *a: None)
    with pytest.raises(SimulationError, match="src.nope is not an exchanged Real output"):
        sim.initialize()
    sim.close()


@pytest.mark.parametrize("fault", [{"discard_at": 0.5}, {"nan_at": 0.5}, {"error_at": 0.5}])
def test_step_observers_get_every_step_up_to_a_failure(runner, fault):
    every = EveryStep(["src.y", "f.y"])
    result = Simulation(faulty(**fault), 0.1, 1.0, observers=[every], runner=runner,
                        backend=FakeBackend(), log=lambda *a: None).run()
    assert not result.ok and result.steps == 5
    rows = np.vstack([v for _, v in every.blocks])
    assert np.array_equal(rows[:, 0], np.arange(6) ** 2)        # t_0 .. t_5, none after
