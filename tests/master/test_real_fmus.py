"""The master with real FMUs (pythonfmu, tests/tiny_fmus): the same samples as the fake
FMUs, the same as libcosim, and the FMUs' own messages in the result."""
import numpy as np
import pytest

from puma_cosim.master import Connection, Observer, RunStatus, Simulation, System
from puma_cosim.master.ssp import write_ssp
from fake_fmu import FakeBackend

QUIET = dict(log=lambda *args: None)


class Samples(Observer):
    def __init__(self):
        self.rows, self.names = [], None

    def observe(self, sim, n, t):
        if self.names is None:
            self.names, self.read = sim.output_names, sim.reader(sim.output_names)
        self.rows.append(self.read())

    def __getitem__(self, name):
        return np.array([row[self.names.index(name)] for row in self.rows])


def chain(models, hops=3):
    names = ["src"] + [f"a{k}" for k in range(1, hops + 1)]
    return System({n: models["Counter" if n == "src" else "Affine"] for n in names},
                  tuple(Connection(a, "y", b, "u") for a, b in zip(names, names[1:])))


def loop(models):
    return System({"A": models["Affine"], "B": models["Affine"]},
                  (Connection("A", "y", "B", "u"), Connection("B", "y", "A", "u")),
                  {"B": {"k": 2.0, "c": 0.0}})


def run(system, backend=None, **kwargs):
    samples = Samples()
    result = Simulation(system, 0.1, 2.0, observers=[samples], backend=backend, **QUIET,
                        **kwargs).run()
    return result, samples


@pytest.mark.parametrize("make", [chain, loop])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_real_fmus_give_the_samples_of_the_fake_ones(tiny_fmus, make, algorithm):
    fakes = {name: name for name in ("Counter", "Affine")}
    real, fake = run(make(tiny_fmus), algorithm=algorithm), run(
        make(fakes), FakeBackend(), algorithm=algorithm)
    assert real[0].ok and fake[0].ok
    common = [n for n in fake[1].names if n in real[1].names]
    for name in common:
        assert np.array_equal(real[1][name], fake[1][name]), name


def test_libcosim_samples_equal_our_jacobi(tiny_fmus, tmp_path):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    system = chain(tiny_fmus).replace(parameters={"a2": {"c": 2.0}, "a3": {"k": 0.5}})
    path = write_ssp(system, tmp_path / "chain.ssp")
    steps, h_ns = 12, 100_000_000
    samples = Samples()
    Simulation(system, 0.1, 1.2, observers=[samples], **QUIET).run()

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
        got = [observer.time_series_real_samples(index, ref, i, 2) for i in range(steps + 1)]
        times, step_numbers, values = ([s[j][0] for s in got] for j in range(3))
        # libcosim sample i: step number i at t = i*h, the value after i steps = our row n = i
        assert step_numbers == list(range(steps + 1))
        assert times == [i * h_ns for i in range(steps + 1)]
        assert values == list(samples[f"{name}.y"]), name


def faulty_system(tiny_fmus, tmp_path, **params):
    """src -> f (Faulty) -> a1; ``f`` notes every FMI call in ``calls.txt``."""
    log = tmp_path / "calls.txt"
    return System({"src": tiny_fmus["Counter"], "f": tiny_fmus["Faulty"], "a1": tiny_fmus["Affine"]},
                  (Connection("src", "y", "f", "u"), Connection("f", "y", "a1", "u")),
                  {"f": {"call_log": str(log), **params}}), log


def test_a_pythonfmu_discard_ends_the_run_with_the_fmus_message(tiny_fmus, tmp_path):
    """pythonfmu's binary answers a do_step that returned False with fmi2Discard and
    fmi2Terminated = true at fmi2LastSuccessfulTime = t: the FMU ends the simulation at
    the step's start (FMI 2.0.5 section 4.2.3), as fmpy's simulate_fmu ends it too."""
    system, calls = faulty_system(tiny_fmus, tmp_path, discard_at=0.5)
    logged = []
    result = Simulation(system, 0.1, 1.0, log=lambda *m: logged.append(m)).run()
    assert result.status is RunStatus.ENDED and (result.time, result.steps) == (0.5, 5)
    assert "instance 'f' ended the simulation at t=0.5" in result.message
    assert "cannot step from t=0.5" in result.message  # the FMU's own log message
    assert ("f", "DISCARD", "logStatusDiscard", "cannot step from t=0.5") in logged
    assert calls.read_text().splitlines()[-1] == "terminate"  # Discard: still terminated


def test_a_python_exception_is_fatal_and_ends_every_call(tiny_fmus, tmp_path):
    system, calls = faulty_system(tiny_fmus, tmp_path, error_at=0.30000000000000004)
    result = Simulation(system, 0.1, 1.0, **QUIET).run()
    # a Python exception in a pythonfmu slave becomes fmi2Fatal
    assert result.status is RunStatus.FATAL and (result.time, result.steps) == (0.30000000000000004, 3)
    assert "exploded at t=0.30000000000000004" in result.message
    assert calls.read_text().splitlines()[-1] == "do_step 0.30000000000000004"
