"""FMI 3.0 in the master, sample-exact, against in-memory fake FMUs (tests/master/fake_fmu.py).

FMI 3.0 fakes (``Counter3``, ``Affine3``, ``Ender3``, ``Flagger3``, ``Vector3``,
``Typed3``) beside the FMI 2.0 ones (``Counter``, ``Affine``, ``Holder``, ``Inverter``),
mixed in one system. Every expected sequence is derived by hand in its test; every test
runs the compiled stepping loop and the Python one, which must agree bit for bit. The
FMI 3.0 fakes answer fmi3Error to a get after a set in Step Mode without a doStep
between (FMI 3.0.2 section 4.2.1), so every test also checks that the master keeps it.
"""
import numpy as np
import pytest

from puma_cosim.master import (Connection, Manipulator, RunStatus, Simulation, SimulationError,
                               System, stepping)
from puma_cosim.master.fmi_rules import State
from fake_fmu import FakeBackend
from test_exchange import RUNNERS, Samples

QUIET = dict(log=lambda *a: None)


@pytest.fixture(params=sorted(RUNNERS))
def runner(request):
    return RUNNERS[request.param]


def simulate(system, runner=stepping.run_python, step=0.1, stop=1.0, backend=None,
             observers=(), **kwargs):
    """Run ``system`` on fake FMUs; (result, samples of every step, backend)."""
    samples, backend = Samples(), backend or FakeBackend()
    result = Simulation(system, step, stop, observers=[samples, *observers], runner=runner,
                        backend=backend, **QUIET, **kwargs).run()
    rule_broken = [name for name, inst in backend.instances.items()
                   if ("get after set",) in inst.calls]
    assert not rule_broken, f"a get after a set in Step Mode: {rule_broken}"
    return result, samples, backend


def mixed_chain():
    """src (FMI 3.0 Counter3, y = n^2) -> a1 (FMI 2.0 Affine) -> a2 (FMI 3.0 Affine3) -> a3
    (FMI 2.0 Affine), each a_k adding 1 (k = c = 1)."""
    models = {"src": "Counter3", "a1": "Affine", "a2": "Affine3", "a3": "Affine"}
    names = list(models)
    return System(models, tuple(Connection(a, "y", b, "u") for a, b in zip(names, names[1:])))


def test_a_mixed_chain_under_jacobi_is_one_step_late_per_hop(runner):
    result, s, _ = simulate(mixed_chain(), runner, stop=2.0)
    assert result.ok and result.steps == 20
    n = np.arange(21)
    assert np.array_equal(s["src.y"], n ** 2) and np.array_equal(s["src.n"], n)
    for k in (1, 2, 3):
        # a_k(t_{n+1}) = a_{k-1}(t_n) + 1, all starting at 0  =>  (n-k)^2 + k once n >= k
        assert np.array_equal(s[f"a{k}.y"], np.where(n >= k, (n - k) ** 2 + k, n)), k


def test_a_mixed_chain_under_gauss_seidel_has_no_delay(runner):
    _, s, _ = simulate(mixed_chain(), runner, stop=2.0, algorithm="gauss-seidel")
    n = np.arange(21)
    for k in (1, 2, 3):
        # a_k(t_{n+1}) = a_{k-1}(t_{n+1}) + 1  =>  n^2 + k for n >= 1
        assert np.array_equal(s[f"a{k}.y"], np.where(n >= 1, n ** 2 + k, 0)), k


def test_the_step_calls_carry_fmi_3_signatures():
    """fmi3DoStep at t_n with h, then the gets of the step; the 3.0 FMU is instantiated,
    initialized with its start and stop time and ended as FMI 3.0 says."""
    backend = FakeBackend()
    sim = Simulation(mixed_chain(), 0.1, 0.3, backend=backend, runner=stepping.run_python, **QUIET)
    assert sim.run().ok
    calls = backend.instances["a2"].calls
    assert calls[0] == ("fmi3InstantiateCoSimulation",)
    assert ("fmi3EnterInitializationMode", 0.0, 0.3) in calls
    steps = [c for c in calls if c[0] == "fmi3DoStep"]
    assert [c[1] for c in steps] == [0.0, 0.1, 0.2] and all(c[2] == 0.1 for c in steps)
    assert [c[0] for c in calls[-2:]] == ["fmi3Terminate", "fmi3FreeInstance"]
    assert ("fmi3SetFloat64", 1) in calls and ("fmi3GetFloat64", 1) in calls   # nValues = 1


def vector_system():
    """src (Counter3) y -> v.u[1]; a (Affine, FMI 2.0: src.y + 1) -> v.u[2] and v.u[3];
    v (Vector3): y = 2 u + k, k = (0, 10, 20) given per element."""
    return System({"src": "Counter3", "a": "Affine", "v": "Vector3"},
                  (Connection("src", "y", "a", "u"), Connection("src", "y", "v", "u[1]"),
                   Connection("a", "y", "v", "u[2]"), Connection("a", "y", "v", "u[3]")),
                  {"v": {"k[2]": 10.0, "k[3]": 20.0}})


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_array_elements_exchange_as_scalars(runner, algorithm):
    _, s, backend = simulate(vector_system(), runner, algorithm=algorithm)
    n = np.arange(11)
    src = n ** 2
    if algorithm == "jacobi":          # v steps from the values of t_n: a.y = src + 1, late
        u1 = np.where(n >= 1, (n - 1) ** 2, 0)
        u23 = np.where(n >= 2, (n - 2) ** 2 + 1, 0)
    else:                              # default order src, a, v: the values of t_{n+1}
        u1, u23 = src, np.where(n >= 1, src + 1, 0)
    assert np.array_equal(s["v.y[1]"], np.where(n >= 1, 2 * u1, 0))
    assert np.array_equal(s["v.y[2]"], np.where(n >= 1, 2 * u23 + 10, 0))
    assert np.array_equal(s["v.y[3]"], np.where(n >= 1, 2 * u23 + 20, 0))
    calls = backend.instances["v"].calls
    assert ("fmi3SetFloat64", 3) in calls and ("fmi3GetFloat64", 3) in calls   # whole arrays


def test_a_whole_array_connection_pairs_the_elements(runner):
    """v1.y -> v2.u as one connection: v2.y = 2 * v1.y (held) + 0 under Jacobi."""
    system = System({"v1": "Vector3", "v2": "Vector3"}, (Connection("v1", "y", "v2", "u"),),
                    {"v1": {"u[1]": 1.0, "u[2]": 2.0, "u[3]": 3.0}})
    _, s, _ = simulate(system, runner)
    n = np.arange(11)
    for i in (1, 2, 3):
        assert np.array_equal(s[f"v1.y[{i}]"], np.where(n >= 1, 2.0 * i, 0))
        assert np.array_equal(s[f"v2.y[{i}]"], np.where(n >= 2, 4.0 * i, 0))


def test_setting_array_elements_between_steps_never_gets_after_a_set(runner):
    """A manipulator sets k[1], then k[3] before the step from t_3: the master knows the
    array's values, so it sets k twice without getting it after the first set."""
    class Bump(Manipulator):
        def manipulate(self, sim, n, t):
            if n == 3:
                sim.set("v.k[1]", 100.0)
                sim.set("v.k[3]", 300.0)

    system = System({"v": "Vector3"}, (), {"v": {"u[1]": 1.0, "u[2]": 2.0, "u[3]": 3.0,
                                                 "k[2]": 5.0}})
    _, s, backend = simulate(system, runner, stop=0.6, manipulators=[Bump()])
    n = np.arange(7)
    assert np.array_equal(s["v.y[1]"], np.where(n >= 4, 102.0, np.where(n >= 1, 2.0, 0)))
    assert np.array_equal(s["v.y[2]"], np.where(n >= 1, 9.0, 0))
    assert np.array_equal(s["v.y[3]"], np.where(n >= 4, 306.0, np.where(n >= 1, 6.0, 0)))
    calls = backend.instances["v"].calls
    assert calls.count(("fmi3SetFloat64", 6)) == 1       # the start values: u and k whole
    assert calls.count(("fmi3SetFloat64", 3)) == 2       # k[1], then k[3] before t_3


def test_reading_an_input_at_the_start_follows_the_step_mode_rule():
    """After initialization the master reads every output and sets only the FMI 2.0
    inputs: an FMI 3.0 instance's inputs are set just before its first doStep, so an
    observer may get one at n = 0 (it holds what initialization set)."""
    seen = []
    system = System({"src": "Counter3", "a": "Affine3"}, (Connection("src", "y", "a", "u"),))
    simulate(system, observers=[lambda sim, n, t: seen.append(sim.get("a.u"))], stop=0.3)
    assert seen == [0.0, 0.0, 1.0, 4.0]    # Jacobi: after the step from t_n, u = src.y(t_n)


def typed_loop():
    """t (Typed3, FMI 3.0), i and i2 (Inverter, FMI 2.0), h (Holder, FMI 2.0):
    t.Boolean_out -> i.b, i.nb -> t.Boolean_in (fmi3Boolean and fmi2Boolean); i.e_out ->
    t.Enumeration_in -> t.Enumeration_out -> i2.e (fmi2Integer to Int64 and back, the items
    1 and 2 fitting 32 bits), i.e bound to the item "two"; t.Int8_out -> h.i (to FMI 2.0
    Integer), t.Float32_out -> h.u (to FMI 2.0 Real), t.UInt16_out -> t.Int64_in."""
    return System({"t": "Typed3", "i": "Inverter", "h": "Holder", "i2": "Inverter"},
                  (Connection("t", "Boolean_out", "i", "b"),
                   Connection("i", "nb", "t", "Boolean_in"),
                   Connection("i", "e_out", "t", "Enumeration_in"),
                   Connection("t", "Enumeration_out", "i2", "e"),
                   Connection("t", "Int8_out", "h", "i"), Connection("t", "Float32_out", "h", "u"),
                   Connection("t", "UInt16_out", "t", "Int64_in")),
                  {"t": {"Int8_in": -100, "Float32_in": 0.1, "UInt16_in": 65535},
                   "i": {"e": "two"}, "i2": {"b": True}})


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_types_convert_across_versions_without_loss(runner, algorithm):
    order = ["t", "i", "h", "i2"] if algorithm == "gauss-seidel" else None
    _, s, _ = simulate(typed_loop(), runner, stop=1.2, algorithm=algorithm, order=order)
    assert s.names[:2] == ["t.Float32_out", "t.Int8_out"]
    f, g = [False], [False]        # t.Boolean_out, i.nb; both False before the first step
    for _ in range(12):
        if algorithm == "jacobi":  # f' = g (held), g' = not f (held)
            f, g = f + [g[-1]], g + [not f[-1]]
        else:                      # t before i: f' = g, then g' = not f'
            f.append(g[-1])
            g.append(not f[-1])
    assert list(s["t.Boolean_out"]) == [float(x) for x in f]
    assert list(s["i.nb"]) == [float(x) for x in g]
    n = np.arange(13)
    lag = 1 if algorithm == "jacobi" else 0        # h and i2 after t in the order
    # h holds t's outputs: Int8 -100 and float32(0.1) widened, both exact
    assert np.array_equal(s["h.j"], np.where(n >= 1 + lag, -100, 0))
    assert np.array_equal(s["h.y"], np.where(n >= 1 + lag, float(np.float32(0.1)), 0.0))
    assert np.array_equal(s["t.Float32_out"], np.where(n >= 1, float(np.float32(0.1)), 0.0))
    # UInt16 65535 out after one step, into Int64 (t's own loop, t_n) and out one later
    assert np.array_equal(s["t.Int64_out"], np.where(n >= 2, 65535, 0))
    # item 2: i.e_out from the first step; t (before i) holds it from the step after;
    # i2 one step later under Jacobi, in the same step under Gauss-Seidel (after t)
    assert np.array_equal(s["i.e_out"], np.where(n >= 1, 2, 1))
    assert np.array_equal(s["t.Enumeration_out"], np.where(n >= 2, 2, 1))
    assert np.array_equal(s["i2.e_out"], np.where(n >= 2 + lag, 2, 1))


def test_a_narrowing_connection_is_refused_naming_both_ends():
    system = System({"a": "Affine", "t": "Typed3", "c": "Counter3"},
                    (Connection("a", "y", "t", "Float32_in"), Connection("c", "n", "t", "Int8_in"),
                     Connection("c", "y", "t", "Boolean_in")))
    with pytest.raises(SimulationError) as info:
        Simulation(system, 0.1, 1.0, backend=FakeBackend(), **QUIET)
    text = str(info.value)
    assert ("connection a.y -> t.Float32_in: type mismatch, a.y is Real (FMI 2.0) but "
            "t.Float32_in is Float32 (FMI 3.0): not every Real fits Float32") in text
    assert ("connection c.n -> t.Int8_in: type mismatch, c.n is Int32 but t.Int8_in is Int8: "
            "not every Int32 fits Int8") in text
    assert "connection c.y -> t.Boolean_in: type mismatch, c.y is Float64 but" in text


# ----------------------------------------------------------------------------- ends and failures
def ending(**params):
    """src (Counter, FMI 2.0) -> e (Ender3, FMI 3.0) -> a1 (Affine, FMI 2.0)."""
    return System({"src": "Counter", "e": "Ender3", "a1": "Affine"},
                  (Connection("src", "y", "e", "u"), Connection("e", "y", "a1", "u")),
                  {"e": params})


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_terminate_simulation_ends_the_run_normally_after_the_step(runner, algorithm):
    """Ender3 sets terminateSimulation in the step from 0.5 (and answers fmi3OK): the
    step counts, every FMU makes it, t = 0.6 is the last row, status ended. Jacobi:
    e.y(t_n+1) = src(t_n) + 1 = n^2 + 1, a1.y(t_n+1) = e.y(t_n) + 1; Gauss-Seidel (src,
    e, a1): e.y(t_n+1) = (n+1)^2 + 1, a1.y(t_n+1) = (n+1)^2 + 2."""
    result, s, backend = simulate(ending(end_at=0.5), runner, algorithm=algorithm)
    assert result.status is RunStatus.ENDED and result.ok and result.ended_by == "e"
    assert (result.time, result.steps) == (6 * 0.1, 6)
    assert result.message == ("instance 'e' ended the simulation at t=0.6000000000000001 "
                              "(terminateSimulation after the step from t=0.5)")
    n = np.arange(7)
    assert np.array_equal(s["src.y"], n ** 2)
    if algorithm == "jacobi":
        assert np.array_equal(s["e.y"], np.where(n >= 1, (n - 1) ** 2 + 1, 0))
        assert np.array_equal(s["a1.y"], np.where(n >= 2, (n - 2) ** 2 + 2, n))
    else:
        assert np.array_equal(s["e.y"], np.where(n >= 1, n ** 2 + 1, 0))
        assert np.array_equal(s["a1.y"], np.where(n >= 1, n ** 2 + 2, 0))
    for name, inst in backend.instances.items():
        steps = [c for c in inst.calls if c[0] in ("fmi2DoStep", "fmi3DoStep")]
        assert len(steps) == 6 and steps[-1][1] == pytest.approx(0.5), name
        assert inst.calls[-2][0] in ("fmi2Terminate", "fmi3Terminate"), name


def test_fmi3_discard_stops_the_run_and_every_instance_is_terminated(runner):
    """fmi3Discard: the FMU kept its state (FMI 3.0.2 section 2.2.4); no request to end
    the simulation exists for it (its outputs are undefined): status discard at t_n."""
    system = System({"src": "Counter", "f": "Flagger3"}, (Connection("src", "y", "f", "u"),),
                    {"f": {"discard_at": 0.5}})
    result, s, backend = simulate(system, runner)
    assert result.status is RunStatus.DISCARD and (result.time, result.steps) == (0.5, 5)
    assert "instance 'f': fmi3DoStep returned fmi3Discard in the step from t=0.5" in result.message
    assert len(s.t) == 6
    for inst in backend.instances.values():
        assert inst.calls[-2][0] in ("fmi2Terminate", "fmi3Terminate")


def test_fmi3_error_leads_to_terminated_so_the_instance_is_only_freed(runner):
    system = System({"src": "Counter", "f": "Flagger3"}, (Connection("src", "y", "f", "u"),),
                    {"f": {"error_at": 0.3}})
    backend = FakeBackend()
    sim = Simulation(system, 0.1, 1.0, runner=runner, backend=backend, **QUIET)
    result = sim.run()
    assert result.status is RunStatus.ERROR and result.steps == 3
    assert "fmi3DoStep returned fmi3Error" in result.message
    assert [c[0] for c in backend.instances["f"].calls[-2:]] == ["fmi3DoStep", "fmi3FreeInstance"]
    assert [c[0] for c in backend.instances["src"].calls[-2:]] == ["fmi2Terminate",
                                                                   "fmi2FreeInstance"]


@pytest.mark.parametrize("flag, words", [
    (1, "fmi3DoStep returned eventHandlingNeeded = true, but the master instantiated it with "
        "eventModeUsed = false"),
    (2, "fmi3DoStep returned earlyReturn = true (at t=0.5), but the master instantiated it "
        "with earlyReturnAllowed = false")])
def test_an_event_or_early_return_the_fmu_was_told_not_to_signal_is_an_error(runner, flag, words):
    system = System({"src": "Counter", "f": "Flagger3"}, (Connection("src", "y", "f", "u"),),
                    {"f": {"flag_at": 0.4, "flag": flag}})
    result, s, backend = simulate(system, runner)
    assert result.status is RunStatus.ERROR and (result.time, result.steps) == (0.4, 4)
    assert f"instance 'f': {words}" in result.message
    assert "in the step from t=0.4" in result.message
    assert len(s.t) == 5
    assert [c[0] for c in backend.instances["f"].calls[-2:]] == ["fmi3Terminate",
                                                                 "fmi3FreeInstance"]
    assert backend.instances["f"].state is None


def test_an_fmi3_error_state_is_terminated_per_the_rules():
    from puma_cosim.master.fmi_rules import after
    assert after(State.INITIALIZED, "fmi3DoStep", 3) is State.TERMINATED
    assert after(State.INITIALIZED, "fmi2DoStep", 3) is State.ERROR


def test_native_and_python_loops_agree_bit_for_bit_on_mixed_systems():
    for system in (mixed_chain(), vector_system(), typed_loop()):
        for algorithm in ("jacobi", "gauss-seidel"):
            (_, native, _), (_, python, _) = (simulate(system, r, stop=2.0, algorithm=algorithm)
                                              for r in RUNNERS.values())
            assert np.array(native.rows).tobytes() == np.array(python.rows).tobytes()
