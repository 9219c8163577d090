"""The master's reader of model descriptions against fmpy's reading of the same files
(puma_cosim.master.model_description): every attribute the master uses, on every model
description the tests hold, FMI 2.0 and 3.0."""
from pathlib import Path

import fmpy
import pytest

from puma_cosim.master import model_description
from puma_cosim.master.model_description import ModelDescriptionError

TESTS = Path(__file__).resolve().parents[1]
XML_FILES = [*sorted(TESTS.glob("reference_fmus/*/FMI3.xml")),
             TESTS / "fault_fmus" / "StatusFmu.xml"]

VARIABLE = ("name", "valueReference", "type", "description", "causality", "variability",
            "initial", "start", "unit", "displayUnit", "quantity", "min", "max", "shape")
"""The attributes compared as they are; dimensions, declared types and aliases below."""


def reading(md) -> dict:
    """What the master uses of a model description, as plain values."""
    def declared(t):
        return None if t is None else (t.name, t.type, t.unit, t.quantity,
                                       [(i.name, i.value, i.description) for i in t.items])

    def interface(i):       # fmpy's Model Exchange has no Co-Simulation flags
        return None if i is None else (i.modelIdentifier, i.needsExecutionTool,
                                       i.canGetAndSetFMUstate, *(getattr(i, k, False) for k in (
                                           "canHandleVariableCommunicationStepSize",
                                           "hasEventMode")))

    experiment = md.defaultExperiment
    return {
        "fmiVersion": md.fmiVersion, "modelName": md.modelName, "guid": md.guid,
        "coSimulation": interface(md.coSimulation),
        "modelExchange": interface(md.modelExchange),
        "scheduledExecution": interface(md.scheduledExecution),
        "defaultExperiment": None if experiment is None else tuple(
            getattr(experiment, k) for k in ("startTime", "stopTime", "tolerance", "stepSize")),
        "typeDefinitions": [declared(t) for t in md.typeDefinitions],
        "modelVariables": [
            {**{k: getattr(v, k) for k in VARIABLE},
             "declaredType": declared(v.declaredType),
             "dimensions": [(d.start, d.valueReference, d.variable.name if d.variable else None)
                            for d in v.dimensions],
             "alias": v.alias.name if v.alias is not None else None}
            for v in md.modelVariables],
    }


def assert_read_alike(source) -> None:
    ours = reading(model_description.read(source))
    theirs = reading(fmpy.read_model_description(str(source), validate=False))
    for key in theirs:
        if key != "modelVariables":
            assert ours[key] == theirs[key], key
    assert len(ours["modelVariables"]) == len(theirs["modelVariables"])
    for mine, fmpys in zip(ours["modelVariables"], theirs["modelVariables"]):
        if mine["type"].startswith("UInt"):  # fmpy 0.3 reads no min or max of these
            fmpys = {**fmpys, "min": mine["min"], "max": mine["max"]}
        assert mine == fmpys, mine["name"]


@pytest.mark.parametrize("xml", XML_FILES, ids=lambda p: p.parent.name + "/" + p.stem)
def test_the_reference_fmus_and_the_fault_fmu_read_as_fmpy_reads_them(xml):
    assert_read_alike(xml)


def test_the_projects_fmus_read_as_fmpy_reads_them(project_fmus, project_fmus3, tiny_fmus):
    for fmu in [*project_fmus.values(), *project_fmus3.values(), *tiny_fmus.values()]:
        assert_read_alike(fmu)


def test_the_comparison_sees_a_difference(monkeypatch):
    """A reading that differs in one attribute of one variable fails the comparison."""
    parse = model_description.parse

    def off_by_one(text):
        md = parse(text)
        md.modelVariables[-1].valueReference += 1
        return md

    monkeypatch.setattr(model_description, "parse", off_by_one)
    with pytest.raises(AssertionError):
        assert_read_alike(XML_FILES[0])


FMI3 = """<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="{{t}}">
<CoSimulation modelIdentifier="m"/><ModelVariables>{}</ModelVariables></fmiModelDescription>"""


def test_fmi3_aliases_strings_binaries_and_sized_arrays(tmp_path):
    """The parts of FMI 3.0 the Reference FMUs leave out: an alias with a description of
    its own, String and Binary start values, an array sized by a structural parameter."""
    xml = tmp_path / "modelDescription.xml"
    xml.write_text(FMI3.format(
        '<UInt64 name="n" valueReference="1" causality="structuralParameter" '
        'variability="fixed" start="3"/>'
        '<Float64 name="x" valueReference="2" causality="output" unit="m">'
        '<Dimension valueReference="1"/><Alias name="y" description="the same"/></Float64>'
        '<String name="s" valueReference="3" causality="parameter" variability="tunable">'
        '<Start value="hello"/></String>'
        '<Binary name="b" valueReference="4" causality="input"><Start value="0aff"/></Binary>'
        '<Int32 name="k" valueReference="5" causality="input" start="2"/>'))
    assert_read_alike(xml)
    md = model_description.read(xml)
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["x"].shape == (3,) and by_name["y"].alias is by_name["x"]
    assert by_name["y"].description == "the same" and by_name["y"].unit == "m"
    assert (by_name["s"].start, by_name["b"].start) == ("hello", "0aff")
    assert (by_name["k"].variability, by_name["k"].initial) == ("discrete", "exact")


@pytest.mark.parametrize("variables, message", [
    ('<Float64 name="x" valueReference="one"/>', "variable 'x': valueReference 'one'"),
    ('<Float64 name="x" valueReference="1" declaredType="T"/>', 'declaredType="T"'),
    ('<Float64 name="x" valueReference="1"><Dimension valueReference="7"/></Float64>',
     "value reference 7"),
    ('<Float64 name="x" valueReference="1" causality="input" variability="fixed"/>',
     'causality="input" with variability="fixed"'),
])
def test_a_description_the_master_cannot_read_says_what_and_where(variables, message):
    with pytest.raises(ModelDescriptionError, match=message):
        model_description.parse(FMI3.format(variables).encode())


def test_an_unsupported_version_or_broken_xml_is_refused():
    with pytest.raises(ModelDescriptionError, match="unsupported FMI version: 1.0"):
        model_description.parse(b'<fmiModelDescription fmiVersion="1.0"/>')
    with pytest.raises(ModelDescriptionError, match="modelDescription.xml"):
        model_description.parse(b"<fmiModelDescription")
