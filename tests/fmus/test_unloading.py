"""Each FMU library is unloaded once: fmpy's ``FMU2Slave.freeInstance`` already unloads
it, and a second ``dlclose`` on a freed link map can corrupt the heap silently (the
cause of an abort at pytest's exit). The tests close fmpy slaves through one helper,
:func:`fmu_driver.close_slave` (:func:`fmu_driver.unload_library` where the instance was
freed by the raw function), and no test calls ``freeLibrary`` itself."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import fmpy.fmi1
from fmu_driver import Instance, close_slave

TESTS = Path(__file__).parents[1]


def test_no_test_unloads_a_library_itself():
    calls = [f"{path.relative_to(TESTS)}:{n}" for path in TESTS.rglob("*.py")
             for n, line in enumerate(path.read_text().splitlines(), 1)
             if re.search(r"\.freeLibrary\(", line)
             and path.name not in (Path(__file__).name, "fmu_driver.py")]
    assert calls == []


def test_closing_a_slave_unloads_its_library_once(project_fmus, monkeypatch):
    unloads = []
    real = fmpy.fmi1.freeLibrary
    monkeypatch.setattr(fmpy.fmi1, "freeLibrary", lambda handle: (unloads.append(handle), real(handle)))
    fmu = Instance(project_fmus["CircleTrajectory"]).start()
    fmu.slave.doStep(0.0, 1e-3)
    handle = fmu.slave.dll._handle
    fmu.close()
    assert unloads == [handle]
    unloads.clear()
    other = Instance(project_fmus["CircleTrajectory"])
    close_slave(other.slave, terminate=False)
    shutil.rmtree(other.unzipdir, ignore_errors=True)
    assert len(unloads) == 1
