"""Property-based fuzzing of the SSP reader and the validation (issue 8, case 4).

1,000 generated system descriptions, as ``.ssd`` files and ``.ssp`` archives: random
components, connections and parameter bindings over the tiny FMUs' variables, then
damaged: truncated or corrupted zips, wrong namespaces, dropped attributes, renamed
elements, duplicated components, garbage bytes, unknown references and cycles.

What "a clear error and no traceback" means here, for every input:

* ``read_ssp`` either returns a System or raises ``SspError``, whose message is one
  line naming the file (and, for XML problems, the line and element);
* ``validate`` never raises; every problem is one line, ``error: ...`` or
  ``warning: ...``;
* building the run (``Simulation``, Gauss-Seidel) either succeeds or raises
  ``SimulationError`` whose lines each state one problem;
* a cycle under Gauss-Seidel is legal: the default order is a deterministic permutation
  of the instances (the same every time), topological where the graph allows, and every
  cycle is announced by a ``WARNING`` log line naming its instances, the instance at
  which the order breaks it and the connections that then read values of t_n.

Model descriptions of the tiny FMUs are read once (``read_model_descriptions`` is
patched to use the cache), so no FMU is unpacked per example.
"""
import shutil
import zipfile
from io import BytesIO

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from lxml import etree

from puma_cosim.master import (FmuFileError, FmuFiles, Simulation, SimulationError, default_order,
                               order_notes)
from puma_cosim.master.ssp import NS_SSC, NS_SSD, NS_SSV, SSD_NAME, SspError, read_ssp
from puma_cosim.master.validate import read_model_descriptions, validate

MODELS = ("Counter", "Affine", "Faulty")
NAMES = ("src", "A", "B", "C", "a.b", "", "src ", "A\nB")
CONNECTORS = ("y", "u", "n", "k", "c", "t_seen", "call_log", "nope", "")
VALUES = {"Real": ("1.5", "-0", "abc", "nan", "1e999", "", "1\n2"),
          "Integer": ("3", "3.5", "99999999999", "-2"),
          "Boolean": ("true", "false", "1", "yes"),
          "String": ("x", "")}
PARAMETERS = ("k", "c", "u", "y", "n", "discard_at", "call_log", "ghost")
SSD, SSC, SSV = (f"{{{ns}}}" for ns in (NS_SSD, NS_SSC, NS_SSV))


@pytest.fixture(scope="module")
def workdir(tiny_fmus, tmp_path_factory):
    """A folder with the tiny FMUs (sources of the .ssd cases) and the cached descriptions."""
    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "resources").mkdir()
    for model in MODELS:
        shutil.copy(tiny_fmus[model], folder / "resources" / f"{model}.fmu")
    from fmpy import read_model_description
    cache = {f"{m}.fmu": read_model_description(str(tiny_fmus[m])) for m in MODELS}
    return folder, cache


# ----------------------------------------------------------------------------- generation

@st.composite
def ssd_tree(draw) -> bytes:
    """A syntactically valid SSD of 1-4 components, connections and bindings.

    Half of them are "clean" (unique names, y -> u connections, numeric k and c), so
    that valid systems and their feedback cycles are well represented.
    """
    if draw(st.booleans()):
        return draw(clean_ssd())
    nsmap = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV}
    root = etree.Element(SSD + "SystemStructureDescription", nsmap=nsmap, version="1.0",
                         name="fuzz")
    system = etree.SubElement(root, SSD + "System", name="fuzz")
    elements = etree.SubElement(system, SSD + "Elements")
    names = draw(st.lists(st.sampled_from(NAMES), min_size=1, max_size=4))
    for name in names:
        comp = etree.SubElement(elements, SSD + "Component", name=name,
                                source=f"resources/{draw(st.sampled_from(MODELS))}.fmu")
        if draw(st.booleans()):
            comp.set("type", draw(st.sampled_from(("application/x-fmu-sharedlibrary",
                                                    "application/x-ssp-package"))))
        bindings = draw(st.lists(st.tuples(st.sampled_from(PARAMETERS),
                                           st.sampled_from(tuple(VALUES))), max_size=3))
        if bindings:
            binding = etree.SubElement(etree.SubElement(comp, SSD + "ParameterBindings"),
                                       SSD + "ParameterBinding")
            if draw(st.booleans()):
                binding.set("source", draw(st.sampled_from(("missing.ssv", "resources"))))
            pset = etree.SubElement(etree.SubElement(binding, SSD + "ParameterValues"),
                                    SSV + "ParameterSet", version="1.0", name="p")
            params = etree.SubElement(pset, SSV + "Parameters")
            for par, kind in bindings:
                typed = etree.SubElement(etree.SubElement(params, SSV + "Parameter", name=par),
                                         SSV + kind)
                typed.set("value", draw(st.sampled_from(VALUES[kind])))
    pool = list(dict.fromkeys(names)) + ["ghost"]
    conns = draw(st.lists(st.tuples(*[st.sampled_from(x) for x in
                                      (pool, CONNECTORS, pool, CONNECTORS)]), max_size=6))
    if draw(st.booleans()) and len(pool) > 2:  # a feedback cycle through every component
        ring = pool[:-1]
        conns += [(a, "y", b, "u") for a, b in zip(ring, ring[1:] + ring[:1])]
    if conns:
        connections = etree.SubElement(system, SSD + "Connections")
        for a, ac, b, bc in conns:
            el = etree.SubElement(connections, SSD + "Connection", startElement=a,
                                  startConnector=ac, endElement=b, endConnector=bc)
            if draw(st.integers(0, 4)) == 0:
                etree.SubElement(el, SSC + "LinearTransformation",
                                 factor=draw(st.sampled_from(("2", "nan", "x", "-1e308"))),
                                 offset="0.5")
    if draw(st.booleans()):
        etree.SubElement(root, SSD + "DefaultExperiment",
                         startTime=draw(st.sampled_from(("0", "0.5", "5", "inf", "t0"))),
                         stopTime=draw(st.sampled_from(("1", "2", "-1"))))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


@st.composite
def clean_ssd(draw) -> bytes:
    """An SSD the validation accepts: Affine/Faulty/Counter, outputs y feeding inputs u."""
    nsmap = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV}
    root = etree.Element(SSD + "SystemStructureDescription", nsmap=nsmap, version="1.0",
                         name="clean")
    system = etree.SubElement(root, SSD + "System", name="clean")
    elements = etree.SubElement(system, SSD + "Elements")
    names = draw(st.lists(st.sampled_from(("A", "B", "C", "D", "src")), min_size=1,
                          max_size=5, unique=True))
    models = {n: draw(st.sampled_from(MODELS)) for n in names}
    for name in names:
        comp = etree.SubElement(elements, SSD + "Component", name=name,
                                source=f"resources/{models[name]}.fmu")
        if models[name] == "Affine" and draw(st.booleans()):
            binding = etree.SubElement(etree.SubElement(comp, SSD + "ParameterBindings"),
                                       SSD + "ParameterBinding")
            params = etree.SubElement(etree.SubElement(etree.SubElement(
                binding, SSD + "ParameterValues"), SSV + "ParameterSet", version="1.0",
                name="p"), SSV + "Parameters")
            etree.SubElement(etree.SubElement(params, SSV + "Parameter", name="k"),
                             SSV + "Real", value=repr(draw(st.floats(-10, 10))))
    inputs = [n for n in names if models[n] != "Counter"]
    if len(inputs) >= 2 and draw(st.booleans()):  # a ring: one feedback cycle through all
        wires = [(inputs[i - 1], target) for i, target in enumerate(inputs)]
    else:  # each input one driver, from any component (self-loops and cycles possible)
        targets = draw(st.lists(st.sampled_from(inputs), unique=True)) if inputs else []
        wires = [(draw(st.sampled_from(names)), target) for target in targets]
    if wires:
        connections = etree.SubElement(system, SSD + "Connections")
        for source, target in wires:
            etree.SubElement(connections, SSD + "Connection", startElement=source,
                             startConnector="y", endElement=target, endConnector="u")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


@st.composite
def damaged(draw, data: bytes) -> bytes:
    """``data`` with one of the damages a real file can have (or none)."""
    kind = draw(st.one_of(st.just("none"), st.sampled_from((
        "namespace", "attribute", "tag", "duplicate", "truncate", "garbage", "not-xml"))))
    if kind == "none":
        return data
    if kind == "namespace":
        wrong = draw(st.sampled_from((b"http://ssp-standard.org/SSP1/Wrong",
                                      b"http://www.w3.org/1999/xhtml", b"urn:x")))
        which = draw(st.sampled_from((NS_SSD, NS_SSC, NS_SSV))).encode()
        return data.replace(which, wrong, draw(st.sampled_from((1, -1))))
    if kind in ("attribute", "tag", "duplicate"):
        root = etree.fromstring(data)
        nodes = list(root.iter())
        node = nodes[draw(st.integers(0, len(nodes) - 1))]
        if kind == "attribute" and node.attrib:
            del node.attrib[draw(st.sampled_from(sorted(node.attrib)))]
        elif kind == "tag":
            q = etree.QName(node)
            node.tag = f"{{{q.namespace}}}{q.localname[:-1] or 'X'}" if q.namespace else "X"
        elif kind == "duplicate" and node.getparent() is not None:
            node.addnext(etree.fromstring(etree.tostring(node)))
        return etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    if kind == "truncate":
        return data[:draw(st.integers(0, len(data)))]
    if kind == "garbage":
        at = draw(st.integers(0, len(data)))
        return data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
    return draw(st.sampled_from((b"", b"\x00\xff", b"<a>", "é".encode("latin-1"),
                                 b"<?xml version='1.0'?><ssd:X xmlns:ssd='x'/>")))


@st.composite
def ssp_archive(draw, ssd: bytes) -> bytes:
    """An .ssp zip of ``ssd`` (FMU members are placeholders), possibly truncated or corrupted."""
    buffer = BytesIO()
    method = draw(st.sampled_from((zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)))
    with zipfile.ZipFile(buffer, "w", method) as archive:
        if draw(st.integers(0, 9)):
            archive.writestr(SSD_NAME, ssd)
        for model in MODELS:
            archive.writestr(f"resources/{model}.fmu", b"placeholder " * 20)
    data = buffer.getvalue()
    kind = draw(st.one_of(st.just("whole"), st.sampled_from(("truncate", "flip"))))
    if kind == "truncate":
        return data[:draw(st.integers(0, len(data) - 1))]
    if kind == "flip":
        at = draw(st.integers(0, len(data) - 1))
        return data[:at] + bytes([data[at] ^ draw(st.integers(1, 255))]) + data[at + 1:]
    return data


# ----------------------------------------------------------------------------- the property

def one_line(text: str) -> bool:
    return bool(text.strip()) and "\n" not in text and "Traceback" not in text


@settings(max_examples=1000, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(data=st.data())
def test_malformed_system_files_give_a_clear_error(workdir, monkeypatch, data):
    folder, cache = workdir
    ssd = data.draw(ssd_tree().flatmap(damaged), label="ssd")
    if data.draw(st.booleans(), label="as .ssp"):
        path = folder / "case.ssp"
        path.write_bytes(data.draw(ssp_archive(ssd), label="zip"))
        unpack = folder / "unpacked"
        shutil.rmtree(unpack, ignore_errors=True)
        read = lambda: read_ssp(path, unpack_dir=unpack)  # noqa: E731
    else:
        path = folder / "case.ssd"
        path.write_bytes(ssd)
        read = lambda: read_ssp(path)  # noqa: E731

    try:
        system = read()
    except SspError as error:
        assert one_line(str(error)) and str(path) in str(error), str(error)
        event("read_ssp: SspError")
        return

    class Known(FmuFiles):
        """The FMU files, their model descriptions read once per test session."""

        def model_description(self, fmu):
            return cache[fmu.name] if fmu.name in cache else super().model_description(fmu)

    try:
        mds = read_model_descriptions(system, Known())  # a non-FMU source: FmuFileError
    except FmuFileError as error:
        assert one_line(str(error)) and "is not a readable FMU" in str(error)
        event("model descriptions: FmuFileError")
        return
    problems = validate(system, mds)
    for problem in problems:
        assert one_line(str(problem)) and str(problem).split(":")[0] in ("error", "warning")

    order = default_order(system)
    assert sorted(order) == sorted(system.components) and order == default_order(system)
    notes = order_notes(system, order)
    if not notes:  # acyclic: the default order is topological
        position = {n: i for i, n in enumerate(order)}
        for c in system.connections:
            if c.start_element != c.end_element and c.start_element in position \
                    and c.end_element in position:
                assert position[c.start_element] < position[c.end_element]

    logged = []
    try:
        sim = Simulation(system, step=0.1, stop=1.0, algorithm="gauss-seidel",
                         log=lambda *m: logged.append(m), backend=Known())
    except SimulationError as error:
        lines = str(error).splitlines()
        assert lines and all(one_line(line) for line in lines), str(error)
        if lines[0].startswith("invalid system"):  # else a setting: step, stop, start
            assert any(p.severity == "error" for p in problems)
        event("Simulation: SimulationError")
        return
    assert not any(p.severity == "error" for p in problems)
    cycle_notes = [m[3] for m in logged if m[2] == "order"]
    assert cycle_notes == notes and all(m[1] == "WARNING" for m in logged)
    for note in cycle_notes:
        assert one_line(note) and "feedback cycle" in note and "breaks it at" in note
    assert sim.order == order
    event("valid system" + (" with a cycle" if notes else ""))
