"""Where a run's step and stop time come from: the arguments, the system's default
experiment, else the FMUs' own DefaultExperiment (said in the log); a clear error where
none gives one. FMI 2.0.5 section 2.2.5 (DefaultExperiment), SSP 1.0 section 5.3.1."""
import pytest

from puma_cosim.master import Connection, Simulation, SimulationError, System
from fake_fmu import MODELS, Affine, Counter, FakeBackend


class SlowCounter(Counter):
    EXPERIMENT = {"stepSize": "0.2", "stopTime": "2.0"}


class FastAffine(Affine):
    EXPERIMENT = {"stepSize": "0.05", "stopTime": "2.0"}


BACKEND_MODELS = {**MODELS, "SlowCounter": SlowCounter, "FastAffine": FastAffine}


def simulation(components, **kwargs):
    logged = []
    system = System(components, tuple(Connection("src", "y", b, "u") for b in components
                                      if b != "src"))
    sim = Simulation(system, backend=FakeBackend(BACKEND_MODELS),
                     log=lambda *m: logged.append(m), **kwargs)
    return sim, logged


def test_the_smallest_fmu_step_and_their_common_stop_are_taken_and_said():
    sim, logged = simulation({"src": "SlowCounter", "a": "FastAffine"})
    assert (sim.step, sim.stop, sim.n_steps) == (0.05, 2.0, 40)
    said = [m[3] for m in logged if m[2] == "experiment"]
    assert said == ["communication step 0.05 s: the smallest DefaultExperiment stepSize "
                    "of the FMUs (src: 0.2, a: 0.05)",
                    "stop time 2.0 s: the FMUs' DefaultExperiment stopTime"]
    assert sim.run().ok
    sim.close()


def test_given_values_win_over_the_fmus():
    sim, logged = simulation({"src": "SlowCounter", "a": "FastAffine"}, step=0.1, stop=1.0)
    assert (sim.step, sim.stop) == (0.1, 1.0) and not logged
    sim.close()


def test_no_step_anywhere_is_a_clear_error():
    with pytest.raises(SimulationError, match=r"no communication step: none given, .*"
                       r"\(src: 0.2, a: none\)"):
        simulation({"src": "SlowCounter", "a": "Affine"}, stop=1.0)


def test_no_stop_anywhere_is_a_clear_error():
    with pytest.raises(SimulationError, match="no stop time: none given"):
        simulation({"src": "Counter", "a": "Affine"}, step=0.1)
