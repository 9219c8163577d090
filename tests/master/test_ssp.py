"""SSP 1.0 reading and writing: round trip, conformance, libcosim loading, clear errors."""
import zipfile

import pytest
from lxml import etree

from puma_cosim.master.ssp import (NS_SSC, NS_SSD, NS_SSV, Connection, DefaultExperiment,
                                   SspError, System, read_ssp, write_ssp)

NS = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV}


@pytest.fixture
def system(tiny_fmus):
    return System({"src": tiny_fmus["Counter"], "a1": tiny_fmus["Affine"], "a2": tiny_fmus["Affine"]},
                  (Connection("src", "y", "a1", "u"), Connection("a1", "y", "a2", "u", 2.5, -1.0)),
                  {"a1": {"k": 0.1, "c": 1e-300}, "src": {}},
                  DefaultExperiment(0.5, 2.0, 1e-3), name="chain")


def test_write_then_read_round_trips_exactly(system, tmp_path):
    path = write_ssp(system, tmp_path / "chain.ssp")
    back = read_ssp(path, unpack_dir=tmp_path / "unpacked")
    assert list(back.components) == ["src", "a1", "a2"]
    assert back.components["a1"] == back.components["a2"] == tmp_path / "unpacked/resources/Affine.fmu"
    assert back.connections == system.connections
    assert back.parameters == {"a1": {"k": 0.1, "c": 1e-300}}
    assert back.default_experiment == DefaultExperiment(0.5, 2.0, 1e-3)
    assert back.name == "chain"
    assert sorted(zipfile.ZipFile(path).namelist()) == [
        "SystemStructure.ssd", "resources/Affine.fmu", "resources/Counter.fmu"]


def test_written_ssd_is_namespaced_and_declares_connectors(system, tmp_path):
    path = write_ssp(system, tmp_path / "chain.ssp")
    root = etree.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    assert root.tag == f"{{{NS_SSD}}}SystemStructureDescription" and root.get("version") == "1.0"
    a1 = root.find("ssd:System/ssd:Elements/ssd:Component[@name='a1']", NS)
    assert a1.get("source") == "resources/Affine.fmu"
    kinds = {c.get("name"): c.get("kind") for c in a1.iterfind("ssd:Connectors/ssd:Connector", NS)}
    assert kinds == {"u": "input", "y": "output", "k": "parameter", "c": "parameter"}
    assert a1.find("ssd:Connectors/ssd:Connector/ssc:Real", NS) is not None
    par = a1.find(".//ssv:ParameterSet/ssv:Parameters/ssv:Parameter[@name='k']/ssv:Real", NS)
    assert par.get("value") == "0.1"


def test_value_types_survive(tiny_fmus, tmp_path):
    system = System({"f": tiny_fmus["Faulty"]}, parameters={"f": {"call_log": "x y", "discard_at": 3.0}})
    back = read_ssp(write_ssp(system, tmp_path / "f.ssp"))
    assert back.parameters == {"f": {"call_log": "x y", "discard_at": 3.0}}
    assert type(back.parameters["f"]["discard_at"]) is float


def test_libcosim_loads_written_ssp(system, tmp_path):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(write_ssp(system, tmp_path / "c.ssp")), 1_000_000)
    assert execution.num_slaves() == 3
    assert execution.step(3)


def test_bare_ssd_with_external_ssv(tiny_fmus, tmp_path):
    (tmp_path / "resources").mkdir()
    (tmp_path / "resources/Affine.fmu").write_bytes(tiny_fmus["Affine"].read_bytes())
    (tmp_path / "a.ssv").write_text(f"""<ssv:ParameterSet xmlns:ssv="{NS_SSV}" version="1.0" name="p">
      <ssv:Parameters><ssv:Parameter name="k"><ssv:Real value="4"/></ssv:Parameter>
      <ssv:Parameter name="c"><ssv:Integer value="2"/></ssv:Parameter></ssv:Parameters>
    </ssv:ParameterSet>""")
    (tmp_path / "s.ssd").write_text(f"""<?xml version="1.0"?>
    <x:SystemStructureDescription xmlns:x="{NS_SSD}" name="s" version="1.0">
      <x:System name="s"><x:Elements>
        <x:Component name="a" source="resources/Affine.fmu">
          <x:ParameterBindings><x:ParameterBinding source="a.ssv"/></x:ParameterBindings>
        </x:Component></x:Elements>
      </x:System></x:SystemStructureDescription>""")
    system = read_ssp(tmp_path / "s.ssd")
    assert system.components == {"a": tmp_path / "resources/Affine.fmu"}
    assert system.parameters == {"a": {"k": 4.0, "c": 2}}
    assert system.default_experiment == DefaultExperiment()


def ssp_with(tmp_path, ssd: str | None, members=()):
    path = tmp_path / "bad.ssp"
    with zipfile.ZipFile(path, "w") as z:
        if ssd is not None:
            z.writestr("SystemStructure.ssd", ssd)
        for m in members:
            z.writestr(m, b"")
    return path


GOOD_HEAD = f'<ssd:SystemStructureDescription xmlns:ssd="{NS_SSD}" name="s" version="1.0">'


@pytest.mark.parametrize("ssd, members, message", [
    (None, (), r"bad.ssp: archive has no SystemStructure.ssd"),
    (GOOD_HEAD + "\n<ssd:System name='s'>\n<ssd:Elements>\n</ssd:System>", (),
     r"bad.ssp:SystemStructure.ssd: broken XML at line 4"),
    (GOOD_HEAD + "<ssd:System name='s'><ssd:Elements><ssd:Component name='a' "
     "source='resources/A.fmu'/></ssd:Elements></ssd:System></ssd:SystemStructureDescription>", (),
     r"line 1: <Component>: 'resources/A.fmu' not found in .*bad.ssp"),
    (GOOD_HEAD + "<ssd:System name='s'><ssd:Elements>\n<ssd:Component source='resources/A.fmu'/>"
     "</ssd:Elements></ssd:System></ssd:SystemStructureDescription>", ("resources/A.fmu",),
     r"SystemStructure.ssd line 2: <Component> lacks attribute 'name'"),
    (GOOD_HEAD + "<ssd:System name='s'><ssd:Elements><ssd:Component name='a' "
     "source='resources/A.fmu'/></ssd:Elements><ssd:Connections>\n\n<ssd:Connection "
     "startElement='a' startConnector='y' endElement='a'/></ssd:Connections></ssd:System>"
     "</ssd:SystemStructureDescription>", ("resources/A.fmu",),
     r"line 3: <Connection> lacks attribute 'endConnector'"),
    (GOOD_HEAD + "</ssd:SystemStructureDescription>", (), r"has no ssd:System"),
])
def test_errors_name_file_and_element(tmp_path, ssd, members, message):
    with pytest.raises(SspError, match=message):
        read_ssp(ssp_with(tmp_path, ssd, members))


def test_not_a_zip(tmp_path):
    (tmp_path / "x.ssp").write_text("hello")
    with pytest.raises(SspError, match=r"x.ssp: not an SSP archive \(not a zip file\)"):
        read_ssp(tmp_path / "x.ssp")


def test_writer_reports_missing_fmu(tmp_path):
    with pytest.raises(SspError, match="FMU file '.*nope.fmu' not found"):
        write_ssp(System({"a": tmp_path / "nope.fmu"}), tmp_path / "out.ssp")


def _ssp_with(tmp_path, fmu: bytes, compress: int, name: str = "s.ssp"):
    """An SSP of one component whose FMU bytes are ``fmu``, stored or deflated."""
    ssd = ('<?xml version="1.0" encoding="UTF-8"?>'
           f'<ssd:SystemStructureDescription xmlns:ssd="{NS_SSD}" version="1.0" name="s">'
           '<ssd:System name="s"><ssd:Elements><ssd:Component name="c" '
           'source="resources/c.fmu"/></ssd:Elements></ssd:System>'
           '</ssd:SystemStructureDescription>')
    path = tmp_path / name
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.writestr("resources/c.fmu", fmu, compress_type=compress)
    return path


@pytest.mark.parametrize("compress", [zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED])
def test_a_member_fmu_is_copied_out_byte_for_byte(tmp_path, compress, monkeypatch):
    """Stored FMUs are copied from their offset (by the kernel, and through Python where
    copy_file_range is missing), deflated ones extracted: the same bytes either way."""
    import os
    payload = os.urandom(3 << 20)
    path = _ssp_with(tmp_path, payload, compress)
    assert read_ssp(path, unpack_dir=tmp_path / "k").components["c"].read_bytes() == payload
    monkeypatch.delattr(os, "copy_file_range")
    assert read_ssp(path, unpack_dir=tmp_path / "p").components["c"].read_bytes() == payload


def test_a_member_cut_short_is_a_clear_error(tmp_path, monkeypatch):
    """The directory promises more bytes than the archive holds: SspError, by name."""
    path = _ssp_with(tmp_path, b"x" * 100_000, zipfile.ZIP_STORED)
    getinfo = zipfile.ZipFile.getinfo

    def longer(self, name):
        info = getinfo(self, name)
        if name == "resources/c.fmu":
            info.file_size += 10 ** 6
        return info

    monkeypatch.setattr(zipfile.ZipFile, "getinfo", longer)
    with pytest.raises(SspError, match="cannot extract 'resources/c.fmu'.*cut short"):
        read_ssp(path, unpack_dir=tmp_path / "u")


def test_an_archive_is_unpacked_once_per_content_into_the_cache(system, tmp_path, monkeypatch):
    from puma_cosim.master import ssp

    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path / "cache"))
    path = write_ssp(system, tmp_path / "chain.ssp")
    first = read_ssp(path)
    folder = first.components["a1"].parent.parent
    assert folder.parent == tmp_path / "cache" and first.unpacked is None
    assert sorted(p.name for p in (folder / "resources").iterdir()) == ["Affine.fmu", "Counter.fmu"]
    assert first.components["a1"].read_bytes() == system.components["a1"].read_bytes()
    monkeypatch.setattr(ssp, "_extract", None)           # a second read copies nothing
    assert read_ssp(path).components == first.components
    monkeypatch.undo()
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path / "cache"))
    other_ssd = write_ssp(system.replace(parameters={"a1": {"k": 0.5}}), tmp_path / "ssd.ssp")
    assert read_ssp(other_ssd).components == first.components       # the same FMUs: shared
    alone = System({"a1": system.components["a1"]}, (), {})
    assert read_ssp(write_ssp(alone, tmp_path / "alone.ssp")).components["a1"].parent.parent \
        not in (folder, None)                                          # other members


def test_without_a_writable_cache_the_members_live_as_long_as_the_system(system, tmp_path,
                                                                         monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(blocked / "cache"))     # under a file
    back = read_ssp(write_ssp(system, tmp_path / "chain.ssp"))
    folder = back.unpacked.path
    assert back.components["a1"] == folder / "resources/Affine.fmu" and folder.is_dir()
    del back
    import gc
    gc.collect()
    assert not folder.exists()


def test_a_member_that_cannot_be_unpacked_whole_is_named_only_where_it_is_used(system, tmp_path,
                                                                               monkeypatch):
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path / "cache"))
    path = write_ssp(system, tmp_path / "chain.ssp")
    with zipfile.ZipFile(path, "a") as z:
        z.writestr("../outside.txt", "x")                 # not referenced: no error
    back = read_ssp(path)
    assert back.unpacked is not None and back.components["src"].is_file()
    assert not (tmp_path / "outside.txt").exists() and not list((tmp_path / "cache").glob("*/"))
