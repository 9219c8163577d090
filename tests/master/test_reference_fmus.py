"""FMI 3.0 through the master with the Modelica Reference FMUs (tests/reference_fmus,
v0.0.41, built by the ``reference_fmus`` fixture), alone and mixed with FMI 2.0 FMUs.

Alone, each must give fmpy's ``simulate_fmu`` samples bit for bit, with the same
communication step and output grid (``output_interval`` = the step, which for
Co-Simulation is fmpy's communication step). The comparison is fair at events too:
fmpy instantiates with ``eventModeUsed = false`` unless asked for event mode (its
``use_event_mode`` is False by default), as the master does, so BouncingBall handles
its bounces inside fmi3DoStep in both, and fmpy records one sample per step, as we do
(with event mode it would record twice at an event). fmpy passes the step as
``t_{n+1} - t_n``, we pass ``h``; the FMUs compare communication points within a
tolerance, so the difference in the last bit changes nothing (the test would show it).
"""
import subprocess
import sys
import zipfile

import fmpy
import numpy as np
import pytest

from puma_cosim.master import (Connection, Manipulator, Observer, RunStatus, Simulation,
                               SimulationError, System, stepping)
from puma_cosim.master.validate import ERROR, validate

QUIET = dict(log=lambda *args: None)
RUNNERS = {"native": stepping.run_native, "python": stepping.run_python}


class Columns(Observer):
    """Every communication point's values of ``names`` (exchanged or not)."""

    def __init__(self, names):
        self.names, self.rows, self.read = list(names), [], None

    def observe(self, sim, n, t):
        if self.read is None:
            self.read = sim.reader(self.names)
        self.rows.append((t, *self.read()))

    def __getitem__(self, name):
        column = ["time", *self.names].index(name)
        return np.array([row[column] for row in self.rows])


def ours_and_fmpys(fmu, step, stop, start_values=None, runner=None):
    """(our result, our columns, fmpy's result) of ``fmu`` alone, as instance ``m``."""
    flat = {name: np.ravel(value).tolist() if np.ndim(value) else value   # row-major
            for name, value in (start_values or {}).items()}
    theirs = fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=step, start_values=flat)
    names = []
    for name in theirs.dtype.names[1:]:
        shape = theirs[name].shape[1:]
        names += [f"m.{name}"] if not shape else [f"m.{name}[{i + 1}]" for i in range(shape[0])]
    overrides = {}
    for name, value in (start_values or {}).items():
        if np.ndim(value):                  # A[i,j], 1-based
            overrides.update({f"m.{name}[{','.join(str(i + 1) for i in index)}]": float(v)
                              for index, v in np.ndenumerate(value)})
        else:
            overrides[f"m.{name}"] = value
    ours = Columns(names)
    result = Simulation(System({"m": fmu}), step, stop, overrides=overrides, observers=[ours],
                        runner=runner, **QUIET).run()
    return result, ours, theirs


def assert_same_samples(ours, theirs):
    """Every column of fmpy's result equals ours bit for bit (an array column element by
    element, ``y[i]``, 1-based)."""
    assert np.array_equal(ours["time"], theirs["time"])
    for name in theirs.dtype.names[1:]:
        column = np.asarray(theirs[name], dtype=np.float64)
        if column.ndim == 1:
            assert np.array_equal(ours[f"m.{name}"], column), name
        else:
            for i in range(column.shape[1]):
                assert np.array_equal(ours[f"m.{name}[{i + 1}]"], column[:, i]), (name, i)


FEEDTHROUGH_STARTS = {
    "Float32_continuous_input": 0.1, "Float64_continuous_input": 3.25, "Int8_input": -5,
    "UInt8_input": 200, "Int16_input": -300, "UInt16_input": 60000, "Int32_input": -70000,
    "UInt32_input": 4_000_000_000, "Int64_input": -2**40, "UInt64_input": 2**40,
    "Boolean_input": True, "Enumeration_input": 2}


@pytest.mark.parametrize("runner", sorted(RUNNERS))
@pytest.mark.parametrize("model, step, stop, starts, rows", [
    ("BouncingBall", 0.01, 3.0, None, 301),
    ("Dahlquist", 0.1, 10.0, {"k": 0.5}, 101),
    ("Feedthrough", 0.1, 2.0, FEEDTHROUGH_STARTS, 21),
    ("Stair", 0.2, 10.0, None, 46),            # it ends the simulation at t = 9
    ("VanDerPol", 0.1, 20.0, {"mu": 1.5}, 201),
    ("Resource", 0.2, 1.0, None, 6),
])
def test_alone_bit_identical_to_fmpy(reference_fmus, runner, model, step, stop, starts, rows):
    result, ours, theirs = ours_and_fmpys(reference_fmus[model], step, stop, starts,
                                          RUNNERS[runner])
    assert result.ok, result.message
    assert len(theirs) == rows and len(ours.rows) == rows
    assert_same_samples(ours, theirs)
    assert np.ptp(ours[ours.names[0]]) > 0 or model in ("Feedthrough", "Resource")


def test_the_reference_fmus_outputs_are_what_they_compute(reference_fmus):
    """Not only fmpy's numbers: Resource reads its resources/y.txt ('a' = 97), Feedthrough
    passes every type through (Float32 rounded to single precision), Stair counts the
    seconds and ends the simulation at 9 s (status ended, the last row kept)."""
    _, ours, _ = ours_and_fmpys(reference_fmus["Resource"], 0.2, 1.0)
    assert set(ours["m.y"]) == {97.0}
    _, ours, _ = ours_and_fmpys(reference_fmus["Feedthrough"], 0.1, 0.3, FEEDTHROUGH_STARTS)
    assert ours["m.Float32_continuous_output"][-1] == float(np.float32(0.1))
    assert ours["m.UInt32_output"][-1] == 4e9 and ours["m.Boolean_output"][-1] == 1.0
    result, ours, _ = ours_and_fmpys(reference_fmus["Stair"], 0.2, 10.0)
    assert result.status is RunStatus.ENDED and result.time == 45 * 0.2
    assert "instance 'm' ended the simulation at t=9.0 (terminateSimulation" in result.message
    assert list(ours["m.counter"][::5]) == [float(k) for k in range(1, 11)]


def test_bouncing_balls_alias_and_events(reference_fmus):
    """h_ft is an <Alias> of h (fmpy records it too): read through the alias's name; the
    ball bounces (v changes sign) and comes to rest."""
    _, ours, theirs = ours_and_fmpys(reference_fmus["BouncingBall"], 0.01, 3.0)
    assert "h_ft" in theirs.dtype.names and np.array_equal(ours["m.h_ft"], ours["m.h"])
    v = ours["m.v"]
    assert np.sum((v[:-1] < 0) & (v[1:] > 0)) >= 3


def test_a_connection_may_name_an_alias(reference_fmus, tiny_fmus):
    """bb.h_ft is an <Alias> of bb.h: a connection from it is one from h."""
    runs = []
    for name in ("h", "h_ft"):
        seen = Columns(["a.y"])
        system = System({"bb": reference_fmus["BouncingBall"], "a": tiny_fmus["Affine"]},
                        (Connection("bb", name, "a", "u"),))
        assert Simulation(system, 0.01, 0.5, observers=[seen], **QUIET).run().ok
        runs.append(seen["a.y"])
    assert np.array_equal(runs[0], runs[1]) and np.ptp(runs[0]) > 0


def test_state_space_arrays_element_by_element(reference_fmus):
    """StateSpace's arrays: A, B, C, D (3x3), x0, u and y (3), sized by the structural
    parameters' start values; A set element by element (row-major, 1-based), fmpy
    given the same A whole."""
    a = [[-1.0, 0.5, 0.0], [0.0, -2.0, 0.0], [0.1, 0.0, -0.5]]
    result, ours, theirs = ours_and_fmpys(reference_fmus["StateSpace"], 0.1, 2.0, {"A": a})
    assert result.ok and theirs["y"].shape == (21, 3)
    assert_same_samples(ours, theirs)
    sim = Simulation(System({"m": reference_fmus["StateSpace"]}), 0.1, 0.1, **QUIET)
    assert sim.output_names == [] and sim.initialize().ok
    assert sim.output_names == ["m.y[1]", "m.y[2]", "m.y[3]"]
    assert [sim.get(f"m.A[{i},{j}]") for i in (1, 2) for j in (1, 2, 3)] == [1, 0, 0, 0, 1, 0]
    names = list(sim.instances[0].variables)
    assert names[names.index("A[1,1]"):][:4] == ["A[1,1]", "A[1,2]", "A[1,3]", "A[2,1]"]
    assert names[-3:] == ["der(x[1])", "der(x[2])", "der(x[3])"]    # der(x)'s elements
    sim.close()


def test_a_whole_array_connection_between_two_state_spaces(reference_fmus):
    """ss1.y -> ss2.u, one connection for the three elements: under Jacobi ss2.u holds,
    after the step from t_n, ss1.y(t_n)."""
    fmu = reference_fmus["StateSpace"]
    seen = Columns([f"{i}.{v}[{k}]" for i, v in (("ss1", "y"), ("ss2", "u")) for k in (1, 2, 3)])
    result = Simulation(System({"ss1": fmu, "ss2": fmu}, (Connection("ss1", "y", "ss2", "u"),)),
                        0.1, 1.0, observers=[seen], **QUIET).run()
    assert result.ok
    for k in (1, 2, 3):
        y, u = seen[f"ss1.y[{k}]"], seen[f"ss2.u[{k}]"]
        assert np.array_equal(u[1:], y[:-1]) and np.ptp(y) > 0, k


def test_a_structural_parameter_is_not_set(reference_fmus):
    system = System({"ss": reference_fmus["StateSpace"]}, parameters={"ss": {"n": 2}})
    [error] = [p.message for p in validate(system) if p.severity == ERROR]
    assert error == ("start value for ss.n: a structural parameter can be changed only in "
                     "Configuration or Reconfiguration Mode (FMI 3.0.2 sections 2.3.6, 2.3.7 "
                     "and 2.4.7.4), which this master does not use; it keeps its start value, "
                     "which sizes the arrays that depend on it")

    class Resize(Manipulator):
        def manipulate(self, sim, n, t):
            if n == 2:
                sim.set("ss.n", 2)

    sim = Simulation(System({"ss": reference_fmus["StateSpace"]}), 0.1, 1.0,
                     manipulators=[Resize()], **QUIET)
    with pytest.raises(SimulationError, match=r"cannot set ss.n: a structural parameter can "
                                              r"be changed only in Configuration"):
        sim.run()


# ----------------------------------------------------------------------------- mixed with FMI 2.0
def mixed(tiny_fmus, reference_fmus):
    """src (Counter, FMI 2.0) -> ft (Feedthrough, FMI 3.0) -> a (Affine, FMI 2.0), h and
    h2 (Holder, FMI 2.0): src.y -> ft.Float64_continuous_input -> a.u; src.n ->
    ft.Int32_input, ft.Int32_output -> h.i; ft.Int16_output (-7) -> h2.i (widened to
    fmi2Integer), ft.Float32_continuous_output (float32(0.1)) -> h2.u (widened to Real)."""
    ft = "Float64_continuous"
    return System({"src": tiny_fmus["Counter"], "ft": reference_fmus["Feedthrough"],
                   "a": tiny_fmus["Affine"], "h": tiny_fmus["Holder"], "h2": tiny_fmus["Holder"]},
                  (Connection("src", "y", "ft", f"{ft}_input"),
                   Connection("ft", f"{ft}_output", "a", "u"),
                   Connection("src", "n", "ft", "Int32_input"),
                   Connection("ft", "Int32_output", "h", "i"),
                   Connection("ft", "Int16_output", "h2", "i"),
                   Connection("ft", "Float32_continuous_output", "h2", "u")),
                  {"ft": {"Int16_input": -7, "Float32_continuous_input": 0.1}})


@pytest.mark.parametrize("runner", sorted(RUNNERS))
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_a_mixed_chain_hand_derived(tiny_fmus, reference_fmus, runner, algorithm):
    """Feedthrough passes its inputs through (its outputs equal the inputs it holds),
    Affine adds 1, Holder holds. Jacobi: one step late per hop; Gauss-Seidel in the
    order src, ft, a, h, h2: none."""
    names = ["ft.Float64_continuous_output", "a.y", "ft.Int32_output", "h.j", "h2.j", "h2.y"]
    seen = Columns(names)
    result = Simulation(mixed(tiny_fmus, reference_fmus), 0.1, 2.0, algorithm=algorithm,
                        observers=[seen], runner=RUNNERS[runner], **QUIET).run()
    assert result.ok and result.steps == 20
    n = np.arange(21)
    passed = seen["ft.Float64_continuous_output"]
    if algorithm == "jacobi":
        assert np.array_equal(passed, np.where(n >= 1, (n - 1) ** 2, 0))
        assert np.array_equal(seen["a.y"], np.where(n >= 2, (n - 2) ** 2 + 1, n))
        assert np.array_equal(seen["ft.Int32_output"], np.maximum(n - 1, 0))
        assert np.array_equal(seen["h.j"], np.maximum(n - 2, 0))
    else:
        assert np.array_equal(passed, n ** 2)
        assert np.array_equal(seen["a.y"], np.where(n >= 1, n ** 2 + 1, 0))
        assert np.array_equal(seen["ft.Int32_output"], n)
        assert np.array_equal(seen["h.j"], n)
    assert np.array_equal(seen["h2.j"], np.where(n >= 1, -7, 0))
    assert np.array_equal(seen["h2.y"], np.where(n >= 1, float(np.float32(0.1)), 0.0))


def test_a_mixed_system_through_ssp_2_0(tiny_fmus, reference_fmus, tmp_path):
    """Written as SSP 2.0 (an FMI 3.0 FMU in it), read back, run: the same samples."""
    from puma_cosim.master.ssp import read_ssp, write_ssp

    system = mixed(tiny_fmus, reference_fmus)
    path = write_ssp(system, tmp_path / "mixed.ssp")
    back = read_ssp(path, tmp_path / "unpacked")
    assert back.connections == system.connections and back.parameters == system.parameters
    runs = [Columns(["a.y", "h.j", "h2.y"]) for _ in range(2)]
    for s, observer in zip((system, back), runs):
        assert Simulation(s, 0.1, 1.0, observers=[observer], **QUIET).run().ok
    assert runs[0].rows == runs[1].rows


# ----------------------------------------------------------------------------- what is refused
def without_co_simulation(text):
    start = text.index("<CoSimulation")
    return text[:start] + text[text.index("/>", start) + 2:]


def with_co_simulation(text):
    """The Clocks FMU as if it offered Co-Simulation too (before ScheduledExecution, as the
    schema orders them)."""
    return text.replace("<ScheduledExecution", "<CoSimulation modelIdentifier=\"Clocks\" "
                        "hasEventMode=\"true\"/>\n <ScheduledExecution")


REFUSALS = {
    "model-exchange": ("BouncingBall", without_co_simulation,
                       "instance 'x': an FMI 3.0 Model Exchange FMU without Co-Simulation: "
                       "this master runs Co-Simulation FMUs only"),
    "scheduled-execution": ("Clocks", None,
                            "instance 'x': an FMI 3.0 Scheduled Execution FMU without "
                            "Co-Simulation: this master runs Co-Simulation FMUs only"),
    "clocks": ("Clocks", with_co_simulation,
               "instance 'x': an FMI 3.0 Co-Simulation FMU with clocks (inClock1, inClock2, "
               "inClock3, outClock), which needs Event Mode (eventModeUsed = true, FMI 3.0.2 "
               "section 2.3.1): this master runs Co-Simulation without Event Mode"),
}


@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_what_the_master_does_not_run_is_refused_in_one_line(reference_build, tmp_path, case):
    model, edit, words = REFUSALS[case]
    fmu = reference_build.description_only(model, tmp_path, edit)
    errors = [p.message for p in validate(System({"x": fmu})) if p.severity == ERROR]
    assert errors == [words]
    with pytest.raises(SimulationError, match="invalid system: " + words.replace(
            "(", r"\(").replace(")", r"\)")):
        Simulation(System({"x": fmu}), 0.1, 1.0, **QUIET)


@pytest.mark.parametrize("case", [*sorted(REFUSALS), "structural-parameter"])
def test_the_cli_prints_the_refusal_and_exits_2(reference_build, reference_fmus, tmp_path, case):
    from puma_cosim.master.ssp import write_ssp

    if case == "structural-parameter":
        system, extra = System({"x": reference_fmus["StateSpace"]}), ["--set", "x.n=2"]
        words = "override for x.n: a structural parameter can be changed only"
    else:
        model, edit, words = REFUSALS[case]
        system, extra = System({"x": reference_build.description_only(model, tmp_path, edit)}), []
    ssp = write_ssp(system, tmp_path / "refused.ssp")    # reads the descriptions only
    proc = subprocess.run([sys.executable, "-m", "puma_cosim.cli", "run", str(ssp), "--step",
                           "0.1", "--stop", "1", "--no-figures", "--out", str(tmp_path / "out"),
                           *extra], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("puma-cosim: error: "), proc.stderr
    assert words in lines[0]


def test_validation_reports_fmi3_problems_as_it_does_fmi2_ones(tiny_fmus, reference_fmus,
                                                               reference_build, tmp_path):
    ft, ss = reference_fmus["Feedthrough"], reference_fmus["StateSpace"]
    bare = reference_build.description_only("Feedthrough", tmp_path)      # no binary
    system = System(
        {"src": tiny_fmus["Counter"], "ft": ft, "ss": ss, "ft2": bare},
        (Connection("src", "y", "ft", "Float32_continuous_input"),   # Real -> Float32
         Connection("ft", "Int64_output", "src", "n"),               # to an output
         Connection("ft", "UInt64_output", "ss", "u[1]"),            # integer -> float
         Connection("ft", "Float64_continuous_output", "ss", "u[2]"),  # u[1], u[3] not
         Connection("ss", "y", "ft", "Int8_input"),                  # array -> scalar
         Connection("ft", "String_output", "ft2", "String_input"),
         Connection("src", "y", "ft2", "Float64_continuous_input", 2.0, 1.0)),
        {"ft": {"UInt8_input": 256, "Binary_input": "zz", "Int8_inpt": 1},
         "ss": {"m": 1, "u": 1.0}})
    errors = {p.message for p in validate(system) if p.severity == ERROR}
    expected = {
        "instance 'ft2': Feedthrough.fmu has no binaries/x86_64-linux/Feedthrough.so for this "
        "platform (it has no binaries)",
        "connection src.y -> ft.Float32_continuous_input: type mismatch, src.y is Real (FMI 2.0) "
        "but ft.Float32_continuous_input is Float32 (FMI 3.0): not every Real fits Float32",
        "connection ft.Int64_output -> src.n: output connected to output (src.n)",
        "connection ft.Int64_output -> src.n: type mismatch, ft.Int64_output is Int64 (FMI 3.0) "
        "but src.n is Integer (FMI 2.0): not every Int64 fits Integer",
        "connection ft.UInt64_output -> ss.u[1]: type mismatch, ft.UInt64_output is UInt64 but "
        "ss.u[1] is Float64",
        "input array ss.u: u[3] is not connected, the other elements are: FMI 3.0 sets an array "
        "whole, so connect every element or none",
        "connection ss.y -> ft.Int8_input: ss.y is an array of 3 elements but ft.Int8_input is "
        "a scalar",
        "connection ft.String_output -> ft2.String_input: String connections are not supported",
        "start value for ft.UInt8_input: 256 does not fit type UInt8 (0 to 255)",
        "start value for ft.Binary_input: 'zz' does not fit type Binary",
        "start value 'ft.Int8_inpt': instance 'ft' has no variable 'Int8_inpt' (did you mean "
        "'Int8_input'?)",
        "start value for ss.m: a structural parameter can be changed only in Configuration or "
        "Reconfiguration Mode (FMI 3.0.2 sections 2.3.6, 2.3.7 and 2.4.7.4), which this master "
        "does not use; it keeps its start value, which sizes the arrays that depend on it",
        "start value for ss.u: an array of 3 elements; give its elements (u[1], ...) their values",
    }
    assert errors == expected
    transformed = validate(System({"src": tiny_fmus["Counter"], "ft": ft},
                                  (Connection("src", "y", "ft", "Float64_continuous_input", 2.0),
                                   Connection("src", "n", "ft", "Int64_input", 2.0))))
    assert [p.message for p in transformed if p.severity == ERROR] == [
        "connection src.n -> ft.Int64_input: a linear transformation needs Real variables "
        "(Float64 in FMI 3.0)"]


def test_the_written_ssp_2_0_declares_typed_array_connectors(tiny_fmus, reference_fmus, tmp_path):
    from lxml import etree

    from puma_cosim.master.ssp import NS_SSC, NS_SSD, NS_SSV, write_ssp

    system = System({"src": tiny_fmus["Counter"], "ft": reference_fmus["Feedthrough"],
                     "ss": reference_fmus["StateSpace"]},
                    (Connection("src", "y", "ss", "u[2]"),),
                    {"ft": {"Int8_input": -3, "Binary_input": b"\x01\xff", "Enumeration_input": 2},
                     "ss": {"A[1,1]": 0.5, "x0[1]": 1.0, "x0[2]": 2.0, "x0[3]": 3.0}})
    root = etree.fromstring(zipfile.ZipFile(write_ssp(system, tmp_path / "s.ssp"))
                            .read("SystemStructure.ssd"))
    ns = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV}
    assert root.get("version") == "2.0"

    def connector(component, name):
        return root.find(f"ssd:System/ssd:Elements/ssd:Component[@name='{component}']/"
                         f"ssd:Connectors/ssd:Connector[@name='{name}']", ns)

    for name, kind in (("Float32_continuous_input", "Float32"), ("Int8_output", "Int8"),
                       ("UInt64_input", "UInt64"), ("Boolean_output", "Boolean"),
                       ("String_input", "String"), ("Binary_output", "Binary"),
                       ("Enumeration_input", "Enumeration")):
        assert connector("ft", name).find(f"ssc:{kind}", ns) is not None, name
    assert connector("src", "y").find("ssc:Real", ns) is not None
    a = connector("ss", "A")
    assert a.get("kind") == "parameter" and a.find("ssc:Float64", ns) is not None
    assert [d.get("sizeConnector") for d in a.iterfind("ssc:Dimension", ns)] == ["n", "n"]
    assert connector("ss", "n").get("kind") == "structuralParameter"
    conn = root.find("ssd:System/ssd:Connections/ssd:Connection", ns)
    assert (conn.get("endConnector"), conn.get("endIndices")) == ("u", "2")
    params = {p.get("name"): p for p in root.iterfind(".//ssv:Parameter", ns)}
    assert params["x0"].find("ssv:Float64", ns).get("value") == "1.0 2.0 3.0"
    assert [d.get("size") for d in params["x0"].iterfind("ssv:Dimension", ns)] == ["3"]
    assert params["A"].find("ssv:Float64", ns).get("value").split()[:2] == ["0.5", "0.0"]
    assert params["Int8_input"].find("ssv:Int8", ns).get("value") == "-3"
    assert params["Binary_input"].find("ssv:Binary", ns).get("value") == "01ff"
    assert params["Enumeration_input"].find("ssv:Enumeration", ns).get("value") == "2"


SSD_2 = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" name="s" version="2.0">
  <ssd:System name="s">
    <ssd:Elements>
      <ssd:Component name="ss1" source="resources/StateSpace.fmu" implementation="CoSimulation">
        <ssd:Connectors>
          <ssd:Connector name="y" kind="output"><ssc:Float64/><ssc:Dimension sizeConnector="r"/></ssd:Connector>
          <ssd:Connector name="u" kind="input"><ssc:{u_type}/><ssc:Dimension size="3"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="2.0" name="p"><ssv:Parameters>
            <ssv:Parameter name="x0"><ssv:Float64 value="1 2 3"/><ssv:Dimension size="3"/></ssv:Parameter>
            <ssv:Parameter name="C"><ssv:Float64 value="0 1 0 0 0 2 3 0 0"/><ssv:Dimension size="3"/><ssv:Dimension size="3"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="ss2" source="resources/StateSpace.fmu"/>
      <ssd:Component name="ft" source="resources/Feedthrough.fmu">
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="2.0" name="q"><ssv:Parameters>
            <ssv:Parameter name="Int8_input"><ssv:Int8 value="-128"/></ssv:Parameter>
            <ssv:Parameter name="UInt64_input"><ssv:UInt64 value="18446744073709551615"/></ssv:Parameter>
            <ssv:Parameter name="Binary_input"><ssv:Binary value="0aff"/></ssv:Parameter>
            <ssv:Parameter name="Float32_continuous_input"><ssv:Float32 value="0.5"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="ss1" startConnector="y" endElement="ss2" endConnector="u"/>
      <ssd:Connection startElement="ss1" startConnector="y" startIndices="3" endElement="ft" endConnector="Float64_continuous_input"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def ssd_2(reference_fmus, folder, u_type="Float64"):
    (folder / "resources").mkdir(exist_ok=True)
    for model in ("StateSpace", "Feedthrough"):
        (folder / "resources" / f"{model}.fmu").write_bytes(reference_fmus[model].read_bytes())
    path = folder / "SystemStructure.ssd"
    path.write_text(SSD_2.replace("{u_type}", u_type))
    return path


def test_an_ssp_2_0_file_with_arrays_and_typed_parameters(reference_fmus, tmp_path):
    from puma_cosim.master.ssp import read_ssp

    system = read_ssp(ssd_2(reference_fmus, tmp_path))
    c = {(1, 2): 1.0, (2, 3): 2.0, (3, 1): 3.0}                 # row-major
    assert system.parameters["ss1"] == {
        "x0[1]": 1.0, "x0[2]": 2.0, "x0[3]": 3.0, **{
            f"C[{i},{j}]": c.get((i, j), 0.0) for i in (1, 2, 3) for j in (1, 2, 3)}}
    assert system.parameters["ft"] == {"Int8_input": -128, "UInt64_input": 2**64 - 1,
                                       "Binary_input": b"\n\xff",
                                       "Float32_continuous_input": 0.5}
    assert system.connections[1] == Connection("ss1", "y[3]", "ft", "Float64_continuous_input")
    assert system.connectors["ss1"]["u"].shape == (3,)
    assert [p for p in validate(system) if p.severity == ERROR] == []
    names = [f"ss1.{v}[{k}]" for v in ("y", "x") for k in (1, 2, 3)]
    seen = Columns([*names, "ss2.u[1]", "ft.Float64_continuous_output", "ft.UInt64_output"])
    assert Simulation(system, 0.1, 0.5, observers=[seen], **QUIET).run().ok
    assert np.array_equal(seen["ss2.u[1]"][1:], seen["ss1.y[1]"][:-1])    # Jacobi
    assert np.array_equal(seen["ft.Float64_continuous_output"][1:], seen["ss1.y[3]"][:-1])
    x = [seen[f"ss1.x[{k}]"] for k in (1, 2, 3)]          # y = C x + D u, D = I, u = 1 2 3
    assert np.array_equal(seen["ss1.y[1]"], x[1] + 1.0) and np.ptp(x[1]) > 0
    assert np.array_equal(seen["ss1.y[2]"], 2.0 * x[2] + 2.0)
    assert np.array_equal(seen["ss1.y[3]"], 3.0 * x[0] + 3.0)
    assert seen["ft.UInt64_output"][0] == float(2**64 - 1)


def test_an_ssp_2_0_connector_must_declare_the_fmus_variable(reference_fmus, tmp_path):
    from puma_cosim.master.ssp import read_ssp

    system = read_ssp(ssd_2(reference_fmus, tmp_path, u_type="Float32"))
    assert [p.message for p in validate(system) if p.severity == ERROR] == [
        "connector ss1.u: declared as Float32, but the FMU's variable is Float64"]


def test_an_ssp_component_asking_for_model_exchange_is_refused(reference_fmus, tmp_path):
    from puma_cosim.master.ssp import SspError, read_ssp

    path = ssd_2(reference_fmus, tmp_path)
    path.write_text(path.read_text().replace('implementation="CoSimulation"',
                                             'implementation="ModelExchange"'))
    with pytest.raises(SspError, match="component 'ss1' asks for its ModelExchange "
                                       "implementation; this master runs Co-Simulation"):
        read_ssp(path)


def test_validate_cli_reports_fmi3_problems(reference_fmus, tmp_path):
    path = ssd_2(reference_fmus, tmp_path, u_type="Int32")
    proc = subprocess.run([sys.executable, "-m", "puma_cosim.cli", "validate", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "error: connector ss1.u: declared as Int32, but the FMU's variable is Float64" \
        in proc.stdout.splitlines()
    assert proc.stdout.strip().splitlines()[-1].startswith(f"{path}: 1 error(s), ")
