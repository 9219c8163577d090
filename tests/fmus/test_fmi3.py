"""The project's FMUs as FMI 3.0 Co-Simulation FMUs (``install_shim(fmi_version=3)``,
``puma-cosim build --fmi-version 3``): valid by fmpy's schema checks, the same variables
as the FMI 2.0 FMUs, the same samples bit for bit in fmpy and in a plain C host on the
FMI 3.0 headers with every Python hidden, and the FMI 3.0 calling rules (FMI 3.0.2
sections 2.3 and 4.2): what a Co-Simulation FMU without event mode does not do is
refused with fmi3Error and a message, never an abort."""
from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import sys
import zipfile
from xml.etree import ElementTree
from ctypes import byref, c_bool, c_double, c_int32, c_size_t, c_uint32, c_void_p

import fmpy
import numpy as np
import pytest
from c_host import can_hide_python, clean_env, compile_c_host, without_python
from fmu_driver import unload_library
from samples import COLUMNS, fmi_samples
from test_hosts import RAMPS, SETTINGS, fmpy_lines, unzip

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("gcc") is None,
                                reason="linux FMUs; needs gcc")


def variables(fmu):
    return {v.name: v for v in fmpy.read_model_description(str(fmu)).modelVariables}


def test_every_fmi3_fmu_is_valid(project_fmus3):
    from fmpy.validation import validate_fmu

    for model, fmu in project_fmus3.items():
        assert validate_fmu(str(fmu)) == [], model
        names = zipfile.ZipFile(fmu).namelist()
        assert f"binaries/x86_64-linux/{model}.so" in names
        assert not [n for n in names if n.startswith(("binaries/linux64/", "binaries/win64/"))]


def test_the_model_description_carries_the_fmi2_variables(project_fmus, project_fmus3):
    kinds = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
    for model in project_fmus:
        md2 = fmpy.read_model_description(str(project_fmus[model]))
        md3 = fmpy.read_model_description(str(project_fmus3[model]))
        assert (md3.fmiVersion, md3.instantiationToken) == ("3.0", md2.guid)
        v3 = {v.name: v for v in md3.modelVariables}
        time = v3.pop("time")
        assert (time.causality, time.variability, time.type) == ("independent", "continuous", "Float64")
        assert time.valueReference not in {v.valueReference for v in md2.modelVariables}
        assert list(v3) == [v.name for v in md2.modelVariables]
        for v in md2.modelVariables:
            w = v3[v.name]
            assert (w.type, w.valueReference, w.causality, w.variability, w.initial, w.description) == (
                kinds[v.type], v.valueReference, v.causality, v.variability, v.initial, v.description)
            assert (w.unit, w.min, w.max, w.start) == (v.unit, v.min, v.max, v.start), v.name
        assert [u.variable.name for u in md3.outputs] == [u.variable.name for u in md2.outputs]
        cs = ElementTree.fromstring(zipfile.ZipFile(project_fmus3[model]).read(
            "modelDescription.xml")).find("CoSimulation").attrib
        assert {k: cs[k] for k in ("canGetAndSetFMUState", "canSerializeFMUState", "hasEventMode",
                                   "providesIntermediateUpdate")} == {
            "canGetAndSetFMUState": "true", "canSerializeFMUState": "true", "hasEventMode": "false",
            "providesIntermediateUpdate": "false"}
        assert md3.defaultExperiment.stepSize == md2.defaultExperiment.stepSize == "0.0001"


#: model -> start values for fmpy.simulate_fmu (inputs held, parameters set)
START = {
    "PumaPlant": {"v[1]": 2.0, "v[2]": 5.0, "tau_ext[3]": 0.3, "q_start[2]": 0.5, "substeps": 2},
    "FuzzyController": SETTINGS["FuzzyController"],
    "PDController": SETTINGS["PDController"],
    "CircleTrajectory": SETTINGS["CircleTrajectory"],
}


def ramps(model: str):
    """fmpy input signals: the RAMPS of test_hosts from their settings, over 0.05 s."""
    names = list(RAMPS[model])
    if not names:
        return None
    signal = np.zeros(2, dtype=[("time", np.float64)] + [(n, np.float64) for n in names])
    signal["time"] = (0.0, 0.05)
    for n in names:
        signal[n] = (START[model].get(n, 0.0), START[model].get(n, 0.0) + RAMPS[model][n] * 0.05)
    return signal


@pytest.mark.parametrize("model", list(START))
def test_fmpy_simulates_the_fmi3_fmu_as_the_fmi2_one_bit_for_bit(project_fmus, project_fmus3, model):
    runs = [fmpy.simulate_fmu(str(fmus[model]), stop_time=0.05, output_interval=1e-3,
                              start_values=START[model], input=ramps(model))
            for fmus in (project_fmus, project_fmus3)]
    assert runs[0].dtype.names == runs[1].dtype.names and len(runs[0]) == len(runs[1]) == 51
    for name in runs[0].dtype.names:
        assert np.array_equal(runs[0][name], runs[1][name]), name
    changing = [n for n in runs[0].dtype.names[1:] if len(set(runs[0][n])) > 1]
    assert changing, "the outputs must move"


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_runs_every_fmu_with_its_defaults(project_fmus, project_fmus3, version):
    """No options: fmpy takes the DefaultExperiment (2 s at 0.1 ms) and the plant stays finite."""
    for model, fmu in (project_fmus if version == 2 else project_fmus3).items():
        result = fmpy.simulate_fmu(str(fmu))
        assert result["time"][-1] == 2.0 and len(result) > 100, model
        assert all(np.isfinite(result[n]).all() for n in result.dtype.names), model


@pytest.fixture(scope="module")
def c_host3(tmp_path_factory):
    return compile_c_host("fmi3_host", tmp_path_factory.mktemp("c_host3") / "fmi3_host")


@pytest.mark.parametrize("place", ["in-process", "child"])
@pytest.mark.parametrize("model", list(SETTINGS))
def test_a_c_host_on_the_fmi3_headers_prints_what_fmpy_computes(project_fmus, project_fmus3, c_host3,
                                                                 tmp_path, model, place):
    """Every Python hidden (where this machine can): the FMU's own Python runs the slave, in
    the host's process or in a child; the outputs equal those of the FMI 2.0 FMU in fmpy."""
    md = fmpy.read_model_description(str(project_fmus[model]))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    expected = fmpy_lines(project_fmus[model], tmp_path / "py", SETTINGS[model], RAMPS[model], outputs)
    unzipped, md3, var = unzip(project_fmus3[model], tmp_path / "c")
    args = [str(c_host3)]
    for name, value in SETTINGS[model].items():
        args += ["--set", f"{var[name].valueReference}{':i' if var[name].type == 'Int32' else ''}={value!r}"]
    for name, rate in RAMPS[model].items():
        args += ["--ramp", f"{var[name].valueReference}={rate!r}"]
    args += [str(unzipped), model, md3.instantiationToken, "0.001", "40"]
    args += [f"{n}={var[n].valueReference}" for n in outputs]
    env = {**clean_env(), "PUMA_COSIM_FMU_PROCESS": "child" if place == "child" else "auto"}
    proc = subprocess.run(without_python(args) if can_hide_python() else args, capture_output=True,
                          text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == expected


# ------------------------------------------------------------------ the calling rules

class Raw:
    """One FMI 3.0 instance called through fmpy's raw bindings, its messages collected."""

    def __init__(self, fmu, tmp_path, name="raw", event_mode=False, token=None):
        from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

        self.md = fmpy.read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.unzipdir = str(fmpy.extract(str(fmu), str(tmp_path / name)))
        self.fmu = FMU3Slave(guid=self.md.instantiationToken, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.log = []
        self.callback = fmi3LogMessageCallback(
            lambda env, status, cat, msg: self.log.append((status, msg.decode())))
        self.instance = self.fmu.fmi3InstantiateCoSimulation(
            name.encode(), (token or self.md.instantiationToken).encode(),
            (self.unzipdir + "/resources/").encode(), False, True, event_mode, False, None, 0, None,
            self.callback, fmi3IntermediateUpdateCallback())

    def call(self, function: str, *args) -> int:
        return getattr(self.fmu.dll, function)(self.instance, *args)

    def start(self):
        assert self.call("fmi3EnterInitializationMode", False, 0.0, 0.0, False, 0.0) == 0
        assert self.call("fmi3ExitInitializationMode") == 0
        return self

    def step(self, t, h=1e-3):
        flags = [c_bool(True) for _ in range(3)]
        reached = c_double(-1.0)
        status = self.call("fmi3DoStep", t, h, True, *map(byref, flags), byref(reached))
        return status, [f.value for f in flags], reached.value

    def get(self, names, kind="Float64", ctype=c_double):
        n = len(names)
        out = (ctype * n)()
        status = self.call(f"fmi3Get{kind}", (c_uint32 * n)(*(self.vr[k] for k in names)), n, out, n)
        return status, list(out)

    def set(self, values: dict, kind="Float64", ctype=c_double):
        n = len(values)
        return self.call(f"fmi3Set{kind}", (c_uint32 * n)(*(self.vr[k] for k in values)), n,
                         (ctype * n)(*values.values()), n)

    def free(self):
        self.fmu.fmi3FreeInstance(self.instance)
        unload_library(self.fmu)      # the raw function does not unload


def messages(raw, status=3):
    return [m for s, m in raw.log if s == status]


def test_refused_instantiations_say_why(project_fmus3, tmp_path):
    raw = Raw(project_fmus3["CircleTrajectory"], tmp_path, "ev", event_mode=True)
    assert not raw.instance
    assert any("eventModeUsed = true" in m and "no event mode" in m for m in messages(raw))
    unload_library(raw.fmu)
    raw = Raw(project_fmus3["CircleTrajectory"], tmp_path, "tok", token="{not-it}")
    assert not raw.instance
    assert any("instantiationToken '{not-it}' does not match" in m for m in messages(raw))
    unload_library(raw.fmu)


def test_a_step_time_outputs_and_the_independent_variable(project_fmus3, tmp_path):
    raw = Raw(project_fmus3["CircleTrajectory"], tmp_path).start()
    for k in range(3):
        status, flags, reached = raw.step(k * 1e-3)
        assert (status, flags, reached) == (0, [False, False, False], (k + 1) * 1e-3)
    assert raw.get(["time"]) == (0, [3e-3])
    assert raw.get(["time", "pos_ref[1]"])[1][0] == 3e-3
    assert raw.set({"time": 1.0}) == 3
    assert any("independent variable time, which cannot be set" in m for m in messages(raw))
    raw.free()


def test_wrong_calls_are_fmi3_errors_that_terminate_the_instance(project_fmus3, tmp_path):
    raw = Raw(project_fmus3["CircleTrajectory"], tmp_path)
    assert raw.step(0.0)[0] == 3                               # before initialization
    assert any("fmi3DoStep refused with fmi3Error" in m and "now terminated" in m for m in messages(raw))
    assert raw.call("fmi3EnterInitializationMode", False, 0.0, 0.0, False, 0.0) == 3   # terminated
    assert raw.call("fmi3Reset") == 0
    raw.start()
    n = 1
    vr = (c_uint32 * 1)(raw.vr["pos_ref[1]"])
    assert raw.call("fmi3GetFloat64", vr, n, (c_double * 2)(), 2) == 3           # nValues != nvr
    assert any("nValues = 2" in m for m in messages(raw))
    raw.call("fmi3Reset")
    raw.start()
    for call, args, words in (
            ("fmi3EnterEventMode", (), "has no event mode"),
            ("fmi3UpdateDiscreteStates", (None,) * 6, "has no event mode"),
            ("fmi3GetFloat32", (vr, 1, (ctypes.c_float * 1)(), 1), "not a Float32 variable"),
            ("fmi3GetOutputDerivatives", (vr, 1, (c_int32 * 1)(1), (c_double * 1)(), 1),
             "maxOutputDerivativeOrder = 0"),
            ("fmi3GetContinuousStates", ((c_double * 1)(), 1), "not available in Co-Simulation"),
            ("fmi3EnterConfigurationMode", (), "no structural parameters")):
        raw.log.clear()
        assert raw.call(call, *args) == 3, call
        assert any(words in m for m in messages(raw)), (call, raw.log)
        assert raw.call("fmi3Reset") == 0
        raw.start()
    raw.free()
    stale = Raw(project_fmus3["CircleTrajectory"], tmp_path, "stale")
    handle = stale.instance
    stale.fmu.fmi3FreeInstance(handle)
    assert stale.call("fmi3ExitInitializationMode") == 3      # a freed instance: looked up, refused
    unload_library(stale.fmu)


def test_booleans_are_one_byte(project_fmus3, tmp_path):
    raw = Raw(project_fmus3["FuzzyController"], tmp_path)
    assert raw.call("fmi3EnterInitializationMode", False, 0.0, 0.0, False, 0.0) == 0
    assert raw.set({"feedforward": True, "integral": False}, "Boolean", c_bool) == 0
    assert raw.get(["integral", "feedforward"], "Boolean", c_bool) == (0, [False, True])
    raw.free()


def test_states_round_trip_and_a_refused_step(project_fmus3, tmp_path):
    raw = Raw(project_fmus3["PumaPlant"], tmp_path).start()
    names = ["q[1]", "q[2]", "dq[3]"]
    raw.set({"v[1]": 3.0})
    raw.step(0.0)
    state = c_void_p()
    assert raw.call("fmi3GetFMUState", byref(state)) == 0
    raw.step(1e-3)
    after = raw.get(names)
    assert raw.call("fmi3SetFMUState", state) == 0
    assert raw.get(["time"])[1] == [1e-3]
    raw.step(1e-3)
    assert raw.get(names) == after
    size = c_size_t()
    assert raw.call("fmi3SerializedFMUStateSize", state, byref(size)) == 0
    data = (ctypes.c_uint8 * size.value)()
    assert raw.call("fmi3SerializeFMUState", state, data, size) == 0
    copy = c_void_p()
    assert raw.call("fmi3DeserializeFMUState", data, size, byref(copy)) == 0
    assert raw.call("fmi3SetFMUState", copy) == 0
    raw.step(1e-3)
    assert raw.get(names) == after
    for s in (state, copy):
        assert raw.call("fmi3FreeFMUState", byref(s)) == 0
    assert raw.call("fmi3SetFMUState", state) == 3              # freed: unknown
    raw.call("fmi3Reset")
    raw.start()
    raw.set({"v[1]": math.nan})
    status, flags, reached = raw.step(0.0)
    assert (status, flags, reached) == (3, [False, False, False], 0.0)   # refused: terminated
    assert raw.step(0.0)[0] == 3 and any("terminated" in m for m in messages(raw))
    raw.free()


# ------------------------------------------------------------------ through this master

@pytest.mark.parametrize("name, algorithm, step, stop", [
    ("paper-a", "jacobi", 1e-4, 0.05),
    ("paper-a", "gauss-seidel", 1e-4, 0.05),
    ("paper-b", "jacobi", 1e-3, 1.4),          # through the disturbance pulse
    ("paper-b", "gauss-seidel", 1e-3, 1.4),
])
def test_scenarios_with_the_fmi3_fmus_give_the_fmi2_samples_bit_for_bit(project_fmus, project_fmus3,
                                                                        name, algorithm, step, stop):
    fmi2, fmi3 = (fmi_samples(next(iter(fmus.values())).parent, name, algorithm, step, stop, "calm")
                  for fmus in (project_fmus, project_fmus3))
    assert fmi2.shape == fmi3.shape == (round(stop / step) + 1, len(COLUMNS))
    assert np.array_equal(fmi2, fmi3)
    assert np.ptp(fmi2, axis=0).max() > 0


def test_build_writes_fmi3_fmus_and_ssp_files_that_run(tmp_path, capsys):
    """``puma-cosim build --fmi-version 3``: four FMI 3.0 FMUs and the scenarios' SSP files,
    which validate and run through this master as the FMI 2.0 ones do."""
    from puma_cosim import cli

    out = tmp_path / "fmus3"
    assert cli.main(["build", "--fmi-version", "3", "--out", str(out)]) == 0
    for model in ("PumaPlant", "FuzzyController", "PDController", "CircleTrajectory"):
        assert fmpy.read_model_description(str(out / f"{model}.fmu")).fmiVersion == "3.0"
    capsys.readouterr()
    assert cli.main(["validate", str(out / "paper-a.ssp")]) == 0
    assert capsys.readouterr().out.rstrip().endswith("0 error(s), 0 warning(s)")
    assert cli.main(["run", str(out / "paper-a.ssp"), "--step", "1e-3", "--stop", "0.02",
                     "--no-figures", "--out", str(tmp_path / "run")]) == 0
    assert (tmp_path / "run" / "results.csv").read_text().count("\n") == 22
