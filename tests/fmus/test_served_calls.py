"""The project's FMI layer against pythonfmu's own binary, on one slave.

Two builds of one slave (tests/native_fmus/served.py, on slave_support): with the
project's native layer (``install_shim``), and as pythonfmu builds it (its C++ binary,
loaded here in a Python host). The same FMI call sequence (sets, steps, a parameter set
after initialization, FMU state save/restore, a discarded step, debug-logging switches,
reset, an exception) must give the same statuses, the same values bit for bit and the
same log messages, while the layer answers most fmi2GetReal calls from the slave's
lists without entering its ``get_real`` (the fast path).
"""
from __future__ import annotations

import math
from ctypes import byref, c_char_p, c_double, c_uint, c_void_p
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from puma_cosim.building.builder import FMI_RULES, FMU_SOURCES, build_isolated_fmu
from puma_cosim.master import fmi_callbacks
from puma_cosim.building.shim import install_shim
from fmu_driver import fmpy_callbacks

HERE = Path(__file__).parents[1]
H = 0.01
VALUES = ["x", "y[1]", "y[2]", "u[1]", "u[2]", "gain"]


@pytest.fixture(scope="module")
def twins(tmp_path_factory) -> dict[str, Path]:
    """``ours`` (the native layer) and ``pythonfmu`` (its own binary) builds of one slave."""
    fmus = {}
    for variant in ("ours", "pythonfmu"):
        dest = tmp_path_factory.mktemp(variant)
        fmu = build_isolated_fmu(HERE / "native_fmus" / "served.py",
                                 [FMU_SOURCES / "slave_support.py", FMI_RULES], "Served",
                                 dest / "Served.fmu", canGetAndSetFMUstate=True,
                                 canSerializeFMUstate=True)
        if variant == "ours":
            install_shim(fmu, cc="gcc")
        fmus[variant] = fmu
    return fmus


class Raw:
    """One instance driven by raw FMI calls; every status and log message is kept."""

    def __init__(self, fmu: Path, dest: Path, logging_on: bool = True):
        md = read_model_description(str(fmu), validate=False)  # no UnitDefinitions
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log: list[tuple[str, str, str]] = []
        self.callbacks = fmpy_callbacks(fmi_callbacks(lambda inst, status, cat, text:
                                                      self.log.append((status, cat, text))))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(dest)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="s")
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        self.dll, self.c = self.fmu.dll, self.fmu.component

    def call(self, name: str, *args) -> int:
        return getattr(self.dll, name)(self.c, *args)

    def start(self, values: dict[str, float] | None = None) -> list[int]:
        return [self.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0),
                self.call("fmi2EnterInitializationMode"), self.set(values or {}),
                self.call("fmi2ExitInitializationMode")]

    def set(self, values: dict[str, float]) -> int:
        n = len(values)
        return self.call("fmi2SetReal", (c_uint * n)(*(self.vr[k] for k in values)), n,
                         (c_double * n)(*values.values()))

    def get(self, names: list[str]) -> tuple[int, list[float]]:
        n = len(names)
        out = (c_double * n)()
        status = self.call("fmi2GetReal", (c_uint * n)(*(self.vr[k] for k in names)), n, out)
        return status, list(out)

    def step(self, t: float) -> int:
        return self.call("fmi2DoStep", c_double(t), c_double(H), 1)

    def debug_logging(self, on: bool, categories: list[str]) -> int:
        n = len(categories)
        return self.call("fmi2SetDebugLogging", int(on), n,
                         (c_char_p * max(n, 1))(*(c.encode() for c in categories)))

    def python_gets(self) -> float:
        return self.get(["python_gets"])[1][0]


def exercise(fmu: Path, dest: Path, after_fatal: bool = True) -> tuple[list, Raw]:
    """The call sequence of this module; returns its trace and the instance.

    ``after_fatal``: also call doStep after the slave raised (pythonfmu's binary would
    crash the process then: it releases its Python objects)."""
    s = Raw(fmu, dest)
    trace: list = [("start", s.start({"chatty": 1.0}))]
    t, saved = 0.0, c_void_p()
    for k in range(40):
        u = {"u[1]": math.sin(0.3 * k), "u[2]": math.cos(0.7 * k)}
        if k in (15, 25):
            u["u[1]"] = math.nan
        trace.append(("set u", k, s.set(u)))
        if k == 5:   # a parameter with a hook, after initialization: y[1] derived again
            trace.append(("set gain", s.set({"gain": 3.5}), s.get(VALUES)))
        if k == 8:
            trace.append(("save", s.call("fmi2GetFMUstate", byref(saved)), t))
            t_saved = t
        if k == 12:
            trace.append(("restore", s.call("fmi2SetFMUstate", saved)))
            t = t_saved
        if k == 20:
            trace.append(("log errors only", s.debug_logging(True, ["logStatusError"])))
        if k == 30:
            trace.append(("log off", s.debug_logging(False, [])))
        status = s.step(t)
        if status == 0:
            t += H
        trace.append(("step", k, status, t, s.get(VALUES)))
    trace.append(("log on", s.debug_logging(True, [])))
    trace.append(("reset", s.call("fmi2Reset"), s.start({"raise_at": 3 * H})))
    t = 0.0
    for k in range(5 if after_fatal else 4):
        s.set({"u[1]": 1.0, "u[2]": 0.5})
        status = s.step(t)
        trace.append(("after reset", k, status, s.get(VALUES) if status < 3 else None))
        t += H
    return trace, s


def test_the_layer_computes_what_pythonfmus_binary_computes(twins, tmp_path):
    ours, s = exercise(twins["ours"], tmp_path / "a", after_fatal=False)
    theirs, f = exercise(twins["pythonfmu"], tmp_path / "b", after_fatal=False)
    assert repr(ours) == repr(theirs)      # repr: exact for floats, and nan == nan
    statuses = [entry[2] for entry in ours if entry[0] == "step"]
    assert statuses.count(2) == 2 and statuses.count(0) == 38     # the two NaN steps discard
    after = [entry[2] for entry in ours if entry[0] == "after reset"]
    assert after == [0, 0, 0, 4]                # raise_at = 3 h: Fatal
    # every message of pythonfmu's binary, in the same order, but the fatal one's wording
    assert [m for m in s.log if m[0] != "FATAL"] == [m for m in f.log if m[0] != "FATAL"]
    assert any("RuntimeError: asked to raise at t = 0.03" in m[2] for m in s.log
               if m[0] == "FATAL")
    s.fmu.freeInstance()


def test_after_the_slave_raised_every_call_is_refused_as_fatal(twins, tmp_path):
    trace, s = exercise(twins["ours"], tmp_path)
    assert [entry[2] for entry in trace if entry[0] == "after reset"] == [0, 0, 0, 4, 4]
    assert any("fatal state" in m[2] for m in s.log if m[0] == "FATAL")
    s.fmu.freeInstance()


def test_served_path_does_not_enter_get_real(twins, tmp_path):
    gets = {}
    for variant, fmu in twins.items():
        s = Raw(fmu, tmp_path / variant)
        s.start()
        before = s.python_gets()
        for k in range(100):
            s.set({"u[1]": 1.0, "u[2]": 2.0})
            assert s.step(k * H) == 0
            s.get(VALUES)
        gets[variant] = s.python_gets() - before
        s.call("fmi2Terminate")
        s.fmu.freeInstance()
    assert gets == {"ours": 0.0, "pythonfmu": 101.0}


def test_parameter_set_after_initialization_is_seen_by_the_next_get(twins, tmp_path):
    s = Raw(twins["ours"], tmp_path)
    s.start()
    s.set({"u[1]": 1.0, "u[2]": 0.0})
    assert s.step(0.0) == 0
    x = s.get(["x"])[1][0]
    assert s.get(["y[1]"])[1] == [2.0 * x]
    assert s.set({"gain": 5.0}) == 0        # through Python: the next gets are too
    assert s.get(["y[1]"])[1] == [5.0 * x]
    assert s.step(H) == 0
    x = s.get(["x"])[1][0]
    assert s.get(["y[1]"])[1] == [5.0 * x]
    s.fmu.freeInstance()


def test_log_messages_follow_the_debug_logging_switch(twins, tmp_path):
    for variant, fmu in twins.items():
        s = Raw(fmu, tmp_path / variant, logging_on=False)
        s.start({"chatty": 1.0})
        s.step(0.0)
        assert s.log == [], variant
        s.debug_logging(True, ["logAll"])
        s.step(H)
        assert s.log == [("OK", "logAll", "stepped to 0.02")], variant
        s.fmu.freeInstance()


def test_fatal_exception_frees_cleanly_in_a_child_process(twins, tmp_path):
    """After a Fatal from doStep the instance is freed (the slave's objects are intact);
    the child process must exit normally."""
    import subprocess
    import sys

    code = (
        "import sys; sys.path[:0] = [{root!r}, {tests!r}, {helpers!r}]\n"
        "from pathlib import Path\n"
        "from test_served_calls import Raw\n"
        "s = Raw(Path({fmu!r}), Path({dest!r}))\n"
        "s.start({{'raise_at': 0.0}})\n"
        "assert s.step(0.0) == 4\n"
        "s.fmu.freeInstance()\n"
        "print('freed')\n").format(root=str(HERE.parent), tests=str(HERE / "fmus"),
                                   helpers=str(HERE),
                                   fmu=str(twins["ours"]), dest=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "freed"
