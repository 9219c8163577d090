"""The compiled stepping loop (cosim/master/native/exchange.c) on the paper's FMUs, and its
compilation.

``stepping.run_native`` must give the samples of ``stepping.run_python`` bit for bit;
tests/master/test_exchange.py checks both on fake FMUs (every kind of connection,
failures, NaN, hooks), this file on the paper's scenarios through the real FMUs.
"""
import pytest

from puma_cosim.master import stepping
from puma_cosim.study import scenarios
from puma_cosim.master import Simulation
from puma_cosim.master.recorders import MemoryRecorder

QUIET = dict(log=lambda *args: None)
RUNNERS = (stepping.run_native, stepping.run_python)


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


def test_without_a_compiler_the_master_steps_in_python(monkeypatch, tmp_path, caplog):
    monkeypatch.setattr(stepping, "_LIB", None)
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path))
    monkeypatch.setattr(stepping.shutil, "which", lambda name: None)
    with caplog.at_level("WARNING", logger="puma_cosim"):
        assert stepping.runner() is stepping.run_python
    [record] = caplog.records
    assert record.name == "puma_cosim.master.stepping" and record.levelname == "WARNING"
    assert record.getMessage().startswith("no C compiler (cc) to build ")


def test_the_library_is_compiled_once_into_the_cache(monkeypatch, tmp_path):
    monkeypatch.setattr(stepping, "_LIB", None)
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path))
    assert stepping.runner() is stepping.run_native
    built = list(tmp_path.glob("exchange-*.so"))
    assert len(built) == 1
    monkeypatch.setattr(stepping, "_LIB", None)
    monkeypatch.setattr(stepping.subprocess, "run", None)    # a second compile would fail
    assert stepping.runner() is stepping.run_native
