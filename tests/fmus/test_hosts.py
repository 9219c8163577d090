"""The project's four FMUs in a plain C host, and the native shim's FMI call discipline.

* ``tests/c_host/fmi2_host.c`` (compiled here) loads each FMU built by
  ``puma_cosim.building.builder.build_all``, with an environment stripped of every Python hint,
  sets a few inputs and parameters given on its command line, steps it and prints
  the outputs with ``%.17g``; fmpy, running the same FMU the same way in this
  process, must print the identical text.
* ``tests/c_host/fmi2_calls.c`` makes wrong calls (doStep before initialization,
  after termination, with h <= 0, at the wrong time; an unknown FMUstate; calls
  after a fatal Python exception) and prints each status: wrong calls are answered
  with fmi2Error and a message, nothing after fmi2Fatal reaches pythonfmu, and
  nothing crashes.
"""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from c_host import clean_env, compile_c_host
from fmu_driver import close_slave

from puma_cosim.study.scenarios import start_angles

HERE = Path(__file__).parents[1]
H, N_STEPS = 1e-3, 40

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("gcc") is None,
                                reason="linux64 shim; needs gcc")

V3 = lambda name, values: {f"{name}[{k + 1}]": v for k, v in enumerate(values)}  # noqa: E731
Q0 = start_angles()
CONTROLLER_INPUTS = {**V3("pos_ref", (0.0107, 0.1495, 0.4208)), **V3("vel_ref", (0.02, -0.01, 0.0)),
                     **V3("pos", (0.0097, 0.15, 0.42)), **V3("vel", (0.0, 0.01, 0.0)), **V3("q", Q0)}
#: model -> the inputs and parameters the host sets in the initialization mode
SETTINGS = {
    "PumaPlant": {"v[1]": 2.0, "v[2]": 5.0, "tau_ext[3]": 0.3, "q_start[2]": 0.5,
                  "q_start[3]": -0.4, "substeps": 2},
    "FuzzyController": {**CONTROLLER_INPUTS, "rate": 40.0, **V3("threshold", (0.3, 0.3, 0.3))},
    "PDController": {**CONTROLLER_INPUTS, "Kp[1]": 300.0, "Kd[2]": 50.0, "a2": 0.42},
    "CircleTrajectory": {"radius": 0.25, "dist_amplitude": 0.005, "dist_start": 0.02,
                         "dist_duration": 0.01},
}
#: model -> {Real input: rate}: the host sets it to (its setting) + rate * t before each step
RAMPS = {
    "PumaPlant": {"v[1]": -40.0},
    "FuzzyController": {"pos[2]": 0.01},
    "PDController": {"pos[1]": 0.02, "vel[3]": -0.5},
    "CircleTrajectory": {},
}


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    return compile_c_host("fmi2_host", tmp_path_factory.mktemp("c_host") / "fmi2_host")


@pytest.fixture(scope="module")
def c_calls(tmp_path_factory) -> Path:
    return compile_c_host("fmi2_calls", tmp_path_factory.mktemp("c_calls") / "fmi2_calls")


def unzip(fmu: Path, dest: Path):
    """(folder, model description, {name: variable})."""
    from fmpy import read_model_description

    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    md = read_model_description(str(dest))
    return dest, md, {v.name: v for v in md.modelVariables}


def _fmt(value, kind: str) -> str:
    return "%d" % value if kind == "Integer" else "%.17g" % value


def fmpy_lines(fmu: Path, dest: Path, settings: dict, ramps: dict, outputs: list[str]) -> list[str]:
    """What fmi2_host prints for ``settings``, ``ramps`` and ``outputs``, computed through fmpy here."""
    from fmpy.fmi2 import FMU2Slave

    unzipped, md, var = unzip(fmu, dest)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="instance")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for name, value in settings.items():
            if var[name].type == "Integer":
                slave.setInteger([var[name].valueReference], [int(value)])
            else:
                slave.setReal([var[name].valueReference], [float(value)])
        slave.exitInitializationMode()
        lines = ["# t " + " ".join(outputs)]
        for k in range(N_STEPS):
            t = 0.0 + k * H
            for name, rate in ramps.items():
                slave.setReal([var[name].valueReference], [settings.get(name, 0.0) + rate * t])
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            row = ["%.17g" % ((k + 1) * H)]
            for name in outputs:
                vr, kind = var[name].valueReference, var[name].type
                value = (slave.getInteger if kind == "Integer" else slave.getReal)([vr])[0]
                row.append(_fmt(value, kind))
            lines.append(" ".join(row))
    finally:
        close_slave(slave)
    return lines


def run_c_host(host: Path, fmu: Path, dest: Path, settings: dict, outputs: list[str],
               ramps: dict | None = None):
    unzipped, md, var = unzip(fmu, dest)
    args = [str(host)]
    for name, value in settings.items():
        kind = ":i" if var[name].type == "Integer" else ""
        args += ["--set", f"{var[name].valueReference}{kind}={value!r}"]
    for name, rate in (ramps or {}).items():
        args += ["--ramp", f"{var[name].valueReference}={rate!r}"]
    args += [str(unzipped), md.coSimulation.modelIdentifier, md.guid, repr(H), str(N_STEPS)]
    args += [f"{n}={var[n].valueReference}" + (":i" if var[n].type == "Integer" else "")
             for n in outputs]
    return subprocess.run(args, capture_output=True, text=True, env=clean_env(), cwd=dest,
                          timeout=120)


@pytest.mark.parametrize("model", list(SETTINGS))
def test_c_host_prints_what_fmpy_computes_to_the_last_digit(project_fmus, c_host, tmp_path, model):
    import fmpy

    md = fmpy.read_model_description(str(project_fmus[model]))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    proc = run_c_host(c_host, project_fmus[model], tmp_path / "c", SETTINGS[model], outputs,
                      RAMPS[model])
    assert proc.returncode == 0, proc.stderr
    assert "[Error]" not in proc.stderr and "[Warning]" not in proc.stderr, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == N_STEPS + 1
    assert lines == fmpy_lines(project_fmus[model], tmp_path / "py", SETTINGS[model], RAMPS[model],
                               outputs)
    # non-trivial: outputs are not all zero and some change from step to step
    rows = [[float(x) for x in ln.split()[1:]] for ln in lines[1:]]
    assert any(v != 0.0 for row in rows for v in row)
    changing = [j for j in range(len(outputs)) if len({row[j] for row in rows}) > 1]
    assert len(changing) >= 3, changing


def test_c_host_sets_the_values_it_is_given(project_fmus, c_host, tmp_path):
    """q_start[2] = 0.5 and v[2] = 5 V reach the plant: q[2] starts at 0.5 and rises."""
    proc = run_c_host(c_host, project_fmus["PumaPlant"], tmp_path, SETTINGS["PumaPlant"],
                      ["q[2]", "i[2]", "substeps"])
    assert proc.returncode == 0, proc.stderr
    rows = [ln.split() for ln in proc.stdout.splitlines()[1:]]
    q2 = [float(r[1]) for r in rows]
    assert math.isclose(q2[0], 0.5, abs_tol=1e-3) and q2[-1] != q2[0]
    assert float(rows[-1][2]) > 0.0                  # current driven by v[2] = 5 V
    assert {r[3] for r in rows} == {"2"}             # the Integer parameter


# ------------------------------------------------------------------ call discipline

def run_calls(exe: Path, unzipped: Path, md, calls: list[str], guid: str | None = None):
    """(process, [(call, status, the logger messages during the call)], every message)."""
    proc = subprocess.run([str(exe), str(unzipped), md.coSimulation.modelIdentifier,
                           guid or md.guid, *calls],
                          capture_output=True, text=True, env=clean_env(), cwd=unzipped, timeout=120)
    results, pending = [], []
    for line in proc.stdout.splitlines():     # a call's messages come before its status line
        if line.startswith("log "):
            pending.append(line)
        elif " -> " in line:
            call, _, status = line.partition(" -> ")
            results.append((call, status, pending))
            pending = []
    return proc, results, [ln for ln in proc.stdout.splitlines() if ln.startswith("log ")]


#: (call, expected status, words every logged message of the call contains)
DISCIPLINE = [
    ("step:0:0.001", "Error", "fmi2DoStep(t = 0, h = 0.001) called before the initialization mode"),
    ("reset", "OK", None),
    ("setup:0", "OK", None),
    ("enter", "OK", None),
    ("step:0:0.001", "Error", "before the initialization mode was left (state: initialization mode)"),
    ("reset", "OK", None),
    ("setup:0", "OK", None),
    ("enter", "OK", None),
    ("exit", "OK", None),
    ("getstate:0", "OK", None),
    ("step:0:0", "Error", "step size h = 0 must be positive and finite (t = 0)"),
    ("step:0:0.001", "Error", "not allowed in the error state"),
    ("setstate:0", "OK", None),
    ("step:0:-0.001", "Error", "step size h = -0.001 must be positive"),
    ("setstate:0", "OK", None),
    ("step:0:nan", "Error", "step size h = nan must be positive"),
    ("setstate:0", "OK", None),
    ("step:0.5:0.001", "Error", "communication point t = 0.5 differs from the FMU's own time 0"),
    ("setstate:0", "OK", None),
    ("step:0:0.001", "OK", None),
    ("step:0.001:0.001", "OK", None),
    ("getstate:1", "OK", None),
    ("step:0.002:0.001", "OK", None),
    ("getreal:{vr}", "OK", None),
    ("setstate:0", "OK", None),
    ("step:0.001:0.001", "Error", "t = 0.001 differs from the FMU's own time 0 "),
    ("setstate:1", "OK", None),                   # time 0.002 comes back with the state
    ("step:0.002:0.001", "OK", None),
    ("getreal:{vr}", "OK", None),
    ("roundtrip:1:2", "OK", None),
    ("setstate:2", "OK", None),                   # ... and with its serialized bytes
    ("step:0.002:0.001", "OK", None),
    ("getreal:{vr}", "OK", None),
    ("setstate-bogus", "Error", "fmi2SetFMUstate refused with fmi2Error for instance 'calls'"),
    ("setstate:2", "OK", None),
    ("terminate", "OK", None),
    ("step:0.003:0.001", "Error", "called after fmi2Terminate"),
    ("setreal:{vr_in}:1", "Error", "fmi2SetReal refused"),
    ("freestate:0", "OK", None),
    ("freestate:1", "OK", None),
    ("freestate:2", "OK", None),
    ("freestate:2", "OK", None),                  # now NULL: ignored
    ("null-step", "Error", None),
    ("free", "done", None),
]


@pytest.mark.parametrize("model", list(SETTINGS))
def test_c_host_wrong_calls_are_refused_with_fmi2error_and_a_message(project_fmus, c_calls,
                                                                     tmp_path, model):
    unzipped, md, var = unzip(project_fmus[model], tmp_path)
    out = next(v for v in md.modelVariables if v.causality == "output").valueReference
    settable = next(v for v in md.modelVariables if v.causality in ("input", "parameter")
                    and v.type == "Real").valueReference
    calls = [c.format(vr=out, vr_in=settable) for c, _, _ in DISCIPLINE]
    proc, results, _ = run_calls(c_calls, unzipped, md, calls)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    assert proc.stdout.rstrip().endswith("done")
    assert results[0][:2] == ("instantiate", "OK")
    got = results[1:]
    assert [(c, s.split()[0]) for c, s, _ in got] == [(c, s) for c, (_, s, _) in zip(calls, DISCIPLINE)]
    for (call, status, logs), (_, expected, words) in zip(got, DISCIPLINE):
        if expected == "Error" and call != "null-step":
            assert logs and all("[Error][logStatusError] calls:" in ln for ln in logs), (call, logs)
            assert any(words in ln for ln in logs), (call, words, logs)
            assert any(ln.split("refused")[0].split()[-1].startswith("fmi2") for ln in logs)
        elif expected == "OK":
            assert not logs, (call, logs)
    values = [s.split()[1] for c, s, _ in got if c.startswith("getreal")]
    assert len(values) == 3 and len(set(values)) == 1   # restored state, same step, same output
    assert "NULL component" in proc.stderr


def test_wrong_guid_is_refused(project_fmus, c_calls, tmp_path):
    unzipped, md, _ = unzip(project_fmus["CircleTrajectory"], tmp_path)
    proc, results, logs = run_calls(c_calls, unzipped, md, ["setup:0"], guid="{not-the-guid}")
    assert proc.returncode == 3
    assert results == [("instantiate", "NULL", logs)]
    assert any("GUID '{not-the-guid}' does not match" in ln and md.guid in ln for ln in logs), logs


# ----------------------------------------------------- fatal errors never crash the host

@pytest.fixture(scope="module")
def shimmed_faulty(tmp_path_factory) -> Path:
    """tests/tiny_fmus/faulty.py (raises in doStep on request) with the native shim."""
    from pythonfmu.builder import FmuBuilder

    from puma_cosim.building.shim import install_shim

    fmu = FmuBuilder.build_FMU(HERE / "tiny_fmus" / "faulty.py",
                               dest=tmp_path_factory.mktemp("faulty"))
    install_shim(fmu, cc="gcc")
    return Path(fmu)


def test_after_a_fatal_error_nothing_reaches_the_slave(shimmed_faulty, c_calls, tmp_path):
    unzipped, md, var = unzip(shimmed_faulty, tmp_path / "u")
    call_log = tmp_path / "calls.txt"
    vr = {name: var[name].valueReference for name in ("error_at", "y", "call_log")}
    calls = ["setup:0", "enter", f"setreal:{vr['error_at']}:0.05", f"setstring:{vr['call_log']}:{call_log}",
             "exit", "step:0:0.1", "step:0.1:0.1",                     # the second one raises
             "terminate", f"getreal:{vr['y']}", "getstate:0", "reset", "step:0.2:0.1", "free"]
    proc, results, logs = run_calls(c_calls, unzipped, md, calls)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)          # no crash, no abort at exit
    statuses = [s.split()[0] for _, s, _ in results[1:]]
    assert statuses == ["OK"] * 6 + ["Fatal"] * 6 + ["done"]
    fatal_logs = results[7][2]
    assert any("[Fatal]" in ln and "RuntimeError: exploded at t=0.1 (raised by the Python "
               "slave in fmi2DoStep" in ln and "fmi2Fatal for instance 'calls'" in ln
               for ln in fatal_logs), fatal_logs
    for call, _, logs_of_call in results[8:12]:
        assert any("fatal state" in ln and "only fmi2FreeInstance" in ln for ln in logs_of_call), call
    assert not results[-1][2]             # freed cleanly: the slave's objects were intact
    reached = call_log.read_text().split("\n")
    assert "terminate" not in reached and reached.count("do_step 0.1") == 1


def test_fmpy_teardown_after_a_fatal_error_does_not_crash(shimmed_faulty, tmp_path):
    """The crash seen in a test teardown: fmi2Terminate/fmi2FreeInstance after a Python exception."""
    code = textwrap.dedent(f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description({str(shimmed_faulty)!r})
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract({str(shimmed_faulty)!r}),
                      modelIdentifier="Faulty", instanceName="f")
        s.instantiate(loggingOn=True)
        s.setupExperiment(startTime=0.0); s.enterInitializationMode()
        s.setReal([vr["error_at"]], [0.0]); s.exitInitializationMode()
        for call in (lambda: s.doStep(0.0, 0.1), s.terminate, lambda: s.getReal([vr["y"]]), s.reset):
            try:
                call()
                print("no exception")
            except FMICallException as e:
                print("status", str(e).split("status ")[1][0])
        s.freeInstance()                 # also unloads the library (once)
        print("status survived")
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    statuses = [ln.split()[1] for ln in proc.stdout.splitlines() if ln.startswith("status ")]
    assert statuses == ["4", "4", "4", "4", "survived"], proc.stdout
    assert "exploded at t=0.0" in proc.stdout            # pythonfmu's message, logging on


# ------------------------------------------------------------------ model descriptions

@pytest.mark.parametrize("model", list(SETTINGS))
def test_model_description_ranges(project_fmus, model):
    """Every Integer has a real ``min``; the ranges of puma_cosim.building.builder.RANGES are declared and
    every start value lies in its range (fmpy validate, checked in test_fmus.py, is silent)."""
    import fmpy

    from puma_cosim.building.builder import RANGES

    md = fmpy.read_model_description(str(project_fmus[model]))
    for v in md.modelVariables:
        if v.type == "Integer":
            assert v.min is not None, v.name
        low, high = RANGES.get(model, {}).get(v.name, (None, None))
        if low is not None:
            assert float(v.min) == low, v.name
        if high is not None:
            assert float(v.max) == high, v.name
        if v.start is not None and v.type in ("Real", "Integer"):
            assert v.min is None or float(v.start) >= float(v.min), v.name
            assert v.max is None or float(v.start) <= float(v.max), v.name
    if model == "PumaPlant":
        assert {v.name: v.min for v in md.modelVariables}["substeps"] == "1"
