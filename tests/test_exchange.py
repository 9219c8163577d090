"""The compiled exchange loop (cosim/native/exchange.c) against the Python one, and hooks.

``exchange.run_native`` must give the samples, statuses and stopping points of
``exchange.run_python`` bit for bit: on the paper's scenarios (Jacobi and Gauss-Seidel),
on Integer and linearly transformed Real connections, on failures and NaN.
Hooks with an ``interval`` are called exactly on its multiples.
"""
import numpy as np
import pytest

from cosim.master import stepping as exchange
from cosim.study import scenarios
from cosim.master import RunStatus, Simulation
from cosim.master.recorders import MemoryRecorder
from cosim.master.ssp import Connection, System

QUIET = dict(log=lambda *args: None)
RUNNERS = (exchange.run_native, exchange.run_python)


def table(system, runner, step, stop, **kwargs):
    memory = MemoryRecorder(interval=1)
    result = Simulation(system, step, stop, observers=[memory], runner=runner, **QUIET,
                        **kwargs).run()
    return result, memory.table()


@pytest.mark.parametrize("name, algorithm, step, stop", [
    ("paper-a", "jacobi", 1e-4, 0.05),
    ("paper-b", "gauss-seidel", 1e-3, 1.4),     # through the disturbance pulse
])
def test_native_equals_python_on_the_paper_scenarios(project_fmus, name, algorithm, step, stop):
    system = scenarios.system(scenarios.scenario(name), project_fmus["PumaPlant"].parent)
    (r1, native), (r2, python) = (table(system, run, step, stop, algorithm=algorithm)
                                  for run in RUNNERS)
    assert r1.ok and r2.ok and len(native) == round(stop / step) + 1
    assert native.dtype.names == python.dtype.names
    assert native.tobytes() == python.tobytes()


def holder_system(tiny_fmus):
    """Counter -> Holder: n (Integer) to i; y = n**2, as 0.5 y - 1, to u; Holder.y -> Affine."""
    return System({"src": tiny_fmus["Counter"], "h": tiny_fmus["Holder"],
                   "a": tiny_fmus["Affine"]},
                  (Connection("src", "n", "h", "i"),
                   Connection("src", "y", "h", "u", factor=0.5, offset=-1.0),
                   Connection("h", "y", "a", "u")))


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_native_equals_python_on_every_kind_of_connection(tiny_fmus, algorithm):
    (r1, native), (r2, python) = (table(holder_system(tiny_fmus), run, 0.1, 1.0,
                                        algorithm=algorithm) for run in RUNNERS)
    assert r1.ok and r2.ok
    assert native.tobytes() == python.tobytes()
    n = np.arange(11)
    lag = 1 if algorithm == "jacobi" else 0     # Holder reads Counter's output at t_n or t_n+1
    held = np.maximum(n - lag, 0)
    assert list(native["h.j"]) == list(held)
    expected = np.where(n - lag >= 0, 0.5 * held ** 2 - 1.0, 0.0)   # u starts at 0
    expected[0] = 0.0                                                # y before any step
    assert list(native["h.y"]) == list(expected)


@pytest.mark.parametrize("params", [{"discard_at": 0.5}, {"error_at": 0.3}, {"nan_at": 0.2}])
def test_failures_stop_both_loops_alike(tiny_fmus, tmp_path, params):
    results = []
    for run in RUNNERS:
        system = System({"src": tiny_fmus["Counter"], "f": tiny_fmus["Faulty"]},
                        (Connection("src", "y", "f", "u"),),
                        {"f": {"call_log": str(tmp_path / f"{run.__name__}.txt"), **params}})
        results.append(table(system, run, 0.1, 1.0))
    (r1, t1), (r2, t2) = results
    assert (r1.status, r1.time, r1.steps, r1.message) == (r2.status, r2.time, r2.steps, r2.message)
    assert r1.status is not RunStatus.OK
    assert t1.tobytes() == t2.tobytes()


class Calls:
    """A hook noting the n it is called at; ``interval`` None means every step."""

    def __init__(self, interval=None):
        if interval is not None:
            self.interval = interval
        self.n = []

    def __call__(self, sim, n, t):
        assert t == sim.start + n * sim.step
        self.n.append(n)


@pytest.mark.parametrize("pieces", [[13], [7, 13], [1, 2, 3, 10, 13]])
def test_hooks_are_called_on_the_multiples_of_their_interval(tiny_fmus, pieces):
    every, third, fourth, fifth = Calls(), Calls(3), Calls(4), Calls(5)
    sim = Simulation(holder_system(tiny_fmus), 0.1, 1.3, observers=[every, third, fourth],
                     manipulators=[fifth], **QUIET)
    assert sim.initialize().ok
    for n in pieces:
        assert sim.step_to(n * 0.1).ok and sim.n == n
    sim.close()
    assert every.n == list(range(14))
    assert third.n == [0, 3, 6, 9, 12] and fourth.n == [0, 4, 8, 12]
    assert fifth.n == [0, 5, 10]     # manipulators: before the step from t_n


def test_without_a_compiler_the_master_steps_in_python(monkeypatch, tmp_path):
    monkeypatch.setattr(exchange, "_LIB", None)
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path))
    monkeypatch.setattr(exchange.shutil, "which", lambda name: None)
    with pytest.warns(UserWarning, match="no C compiler"):
        assert exchange.runner() is exchange.run_python


def test_the_library_is_compiled_once_into_the_cache(monkeypatch, tmp_path):
    monkeypatch.setattr(exchange, "_LIB", None)
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path))
    assert exchange.runner() is exchange.run_native
    built = list(tmp_path.glob("exchange-*.so"))
    assert len(built) == 1
    monkeypatch.setattr(exchange, "_LIB", None)
    monkeypatch.setattr(exchange.subprocess, "run", None)    # a second compile would fail
    assert exchange.runner() is exchange.run_native
