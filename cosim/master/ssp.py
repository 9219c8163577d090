"""SSP 1.0 and 2.0 system descriptions: read and write ``.ssp`` archives
(``SystemStructure.ssd``).

The in-memory model is :class:`puma_cosim.master.system.System`: named FMU instances,
connections between their variables, start values per instance, the default experiment
and the connectors the file declares. Supported subset: one flat ``ssd:System`` of FMU
components, connections between component connectors (optionally with
``ssc:LinearTransformation``), inline or ``source``-referenced ``ssv`` parameter sets.
Anything else that changes the meaning of the system (nested systems, system-level
connectors, parameter mappings, other transformations, a component whose
``implementation`` is not Co-Simulation) is rejected with :class:`SspError`.

SSP 2.0 (``version="2.0"``, the same namespaces as 1.0): its connector and parameter
types (SSP 2.0 sections 4.5.1 and 6.2: Real, Float64, Float32, Integer, Int8 ... UInt64,
Boolean, String, Enumeration, Binary), array connectors (``ssc:Dimension``, section
4.5.3) and array parameters (a row-major value list, or ``ssv:Value`` elements, with
their Dimensions, which the reader turns into the elements ``name[i,j]`` of
:mod:`puma_cosim.master.arrays`), and connections of whole array connectors or of the
elements that ``startIndices``/``endIndices`` name (one index per dimension, read
1-based as the element names are; the standard leaves the base open). :func:`write_ssp`
writes SSP 2.0 when a system holds an FMI 3.0 FMU, SSP 1.0 otherwise.
"""
from __future__ import annotations

import math
import os
import struct
import tempfile
import zipfile
import zlib
from pathlib import Path

from lxml import etree

from puma_cosim.errors import CosimError, one_line
from puma_cosim.files import remove_stale, temporary_folder
from puma_cosim.master import extractions
from puma_cosim.master.arrays import array_type, element_name
from puma_cosim.master.kinds import INTEGER_RANGES, start_value
from puma_cosim.master.system import (Connection, Connector, DefaultExperiment, System,
                                      Unpacked, Value)

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NS_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
NS_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS_OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OSP_ANNOTATION = "com.opensimulationplatform"
SSD_NAME = "SystemStructure.ssd"
TEMPORARY = "pumacosim-ssp"
"""The prefix of the temporary folders an archive's members are extracted to one by one."""
FMU_MIME = "application/x-fmu-sharedlibrary"

_SSD, _SSC, _SSV, _OSP = (f"{{{ns}}}" for ns in (NS_SSD, NS_SSC, NS_SSV, NS_OSP))
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
_TYPES_2 = (*_TYPES, "Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32",
            "UInt32", "Int64", "UInt64", "Binary")
"""The types of SSP 1.0's connectors and parameters, and of SSP 2.0's (Clock aside)."""
_FLOATS = ("Real", "Float64", "Float32")


class SspError(CosimError, ValueError):
    """A system description that cannot be read or written; the message names file and element.

    The message is always one line: line breaks taken from the file are shown as ``\\n``.
    """

    def __init__(self, message: str):
        super().__init__(one_line(message))


# ----------------------------------------------------------------------------- reading

def read_ssp(path: str | Path, unpack_dir: str | Path | None = None) -> System:
    """Read an ``.ssp`` archive or a bare ``.ssd`` file.

    Parameters
    ----------
    path : the ``.ssp`` zip (FMUs under ``resources/``) or an ``.ssd`` whose component
        sources are relative to its folder
    unpack_dir : where the archive's FMUs are extracted, as the SSD refers to them; if None,
        the cache's folder of this archive content, filled once with every member but the
        SSD (:func:`_unpacked`), else a new temporary folder that lives as long as the
        returned system (:class:`puma_cosim.master.system.Unpacked`)

    Raises
    ------
    SspError
        not a zip, no ``SystemStructure.ssd``, broken XML (with line), a missing FMU,
        a missing attribute or an unsupported construct.
    """
    path = Path(path)
    if not path.is_file():
        raise SspError(f"{path}: no such file")
    if path.suffix.lower() == ".ssd":
        return _parse_ssd(path.read_bytes(), str(path), _folder_reader(path.parent))
    if not zipfile.is_zipfile(path):
        raise SspError(f"{path}: not an SSP archive (not a zip file)")
    unpacked = None
    try:
        with zipfile.ZipFile(path) as archive:
            if SSD_NAME not in archive.namelist():
                raise SspError(f"{path}: archive has no {SSD_NAME}")
            if unpack_dir:
                dest, whole = Path(unpack_dir), False
            else:
                dest, unpacked, whole = _unpacked(archive, path)
            system = _parse_ssd(_read_member(archive, SSD_NAME, path), f"{path}:{SSD_NAME}",
                                _archive_reader(archive, path, dest, whole))
            return system.replace(unpacked=unpacked)
    except BaseException as exc:
        if unpacked is not None:
            unpacked.remove()
        if isinstance(exc, _BROKEN_ZIP) and not isinstance(exc, SspError):
            # a damaged central directory, detected on opening
            raise SspError(f"{path}: broken SSP archive ({_reason(exc)})") from None
        raise


# what zipfile and zlib raise for damaged, truncated or unsupported archive members
_BROKEN_ZIP = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError,
               NotImplementedError, RuntimeError, ValueError, OverflowError)


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _read_member(archive: zipfile.ZipFile, member: str, path: Path) -> bytes:
    try:
        return archive.read(member)
    except _BROKEN_ZIP as exc:
        raise SspError(f"{path}: cannot read '{member}' from the archive "
                       f"({_reason(exc)})") from None


def _folder_reader(folder: Path):
    def resolve(source: str, where: str) -> Path:
        file = folder / source
        if not file.is_file():
            raise SspError(f"{where}: file '{source}' not found")
        return file
    return resolve


def _unpacked(archive: zipfile.ZipFile, path: Path) -> tuple[Path, Unpacked | None, bool]:
    """Where the archive's members are read from: the cache's folder of this archive
    content (:mod:`puma_cosim.master.extractions`: named by the members' names, CRC-32s and
    sizes), extracted whole at its first read, so that later runs copy nothing (28 MB for
    paper-a.ssp); else, where the cache cannot be written, a temporary folder holding them
    all (its :class:`Unpacked`); or, where a member cannot be extracted, an empty temporary
    folder for the members the SSD refers to, each extracted as it is (its errors named
    there). The flag: the folder holds every member."""
    def include(name: str) -> bool:
        return name != SSD_NAME and not name.endswith("/")

    def fill(_: str, folder: str) -> str:
        for info in archive.infolist():
            name = info.filename
            if include(name) and _extract(archive, name, Path(folder)) != Path(folder, name):
                raise zipfile.BadZipFile(f"member name '{name}' is not a plain path")
        return folder

    remove_stale(tempfile.gettempdir(), TEMPORARY)      # of dead runs, as below
    try:
        folder, cached = extractions.extracted(path, extractions.name(archive, include, "ssp"),
                                               fill)
    except (*_BROKEN_ZIP, OSError):
        unpacked = Unpacked(temporary_folder(TEMPORARY))
        return unpacked.path, unpacked, False
    return Path(folder), None if cached else Unpacked(folder), True


def _archive_reader(archive: zipfile.ZipFile, path: Path, dest: Path, whole: bool = False):
    """Each member the SSD refers to, as a file under ``dest``: extracted on first use, or
    already there if ``whole``."""
    names = set(archive.namelist())
    extracted: dict[str, Path] = {}

    def resolve(source: str, where: str) -> Path:
        member = source.removeprefix("./")
        if member not in names:
            raise SspError(f"{where}: '{source}' not found in {path}")
        if whole:
            return dest / member
        if member not in extracted:
            try:
                extracted[member] = _extract(archive, member, dest)
            except _BROKEN_ZIP as exc:
                raise SspError(f"{where}: cannot extract '{source}' from {path} "
                               f"({_reason(exc)})") from None
            except OSError as exc:
                raise SspError(f"{where}: cannot extract '{source}' from {path} "
                               f"({exc.strerror or exc})") from None
        return extracted[member]
    return resolve


def _extract(archive: zipfile.ZipFile, member: str, dest: Path) -> Path:
    """``member`` of ``archive`` written under ``dest``. A stored member (an FMU, a zip
    itself: :func:`write_ssp` stores them) is copied from its offset in the archive,
    by the kernel where it can, without computing its CRC-32 (28 MB for paper-a.ssp:
    30-40 ms); the FMU's own members carry theirs, checked when it is extracted."""
    info = archive.getinfo(member)
    if info.compress_type != zipfile.ZIP_STORED or info.flag_bits & 0x1 or info.is_dir():
        return Path(archive.extract(member, dest))
    target = dest / member
    if not target.resolve().is_relative_to(dest.resolve()):
        raise zipfile.BadZipFile(f"member name '{member}' leaves the archive's folder")
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(archive.filename, "rb") as source, open(target, "wb") as out:
        source.seek(info.header_offset)
        header = source.read(30)            # the local file header (APPNOTE 4.3.7)
        if len(header) != 30 or header[:4] != b"PK\x03\x04":
            raise zipfile.BadZipFile(f"bad local header of '{member}'")
        name_length, extra_length = struct.unpack("<HH", header[26:30])
        _copy_range(source, out, info.header_offset + 30 + name_length + extra_length,
                    info.file_size, member)
    return target


def _copy_range(source, out, offset: int, size: int, member: str) -> None:
    """``size`` bytes of ``source`` from ``offset`` into ``out``."""
    try:
        while size:
            done = os.copy_file_range(source.fileno(), out.fileno(), size, offset)
            if done == 0:
                raise zipfile.BadZipFile(f"'{member}' is cut short")
            size, offset = size - done, offset + done
        return
    except (AttributeError, OSError):   # no copy_file_range here, or not for these
        pass                              # files: the rest is copied through Python
    source.seek(offset)
    while size:
        chunk = source.read(min(size, 1 << 20))
        if not chunk:
            raise zipfile.BadZipFile(f"'{member}' is cut short")
        out.write(chunk)
        size -= len(chunk)


def _parse_xml(data: bytes, where: str) -> etree._Element:
    try:
        return etree.fromstring(data, etree.XMLParser(resolve_entities=False))
    except etree.XMLSyntaxError as exc:
        msg = " ".join(str(exc.msg).split())  # libxml2 messages may span lines
        raise SspError(f"{where}: broken XML at line {exc.lineno}: {msg}") from None


def _where(file: str, el: etree._Element) -> str:
    return f"{file} line {el.sourceline}: <{etree.QName(el).localname}>"


def _attr(el: etree._Element, name: str, file: str) -> str:
    value = el.get(name)
    if value is None:
        raise SspError(f"{_where(file, el)} lacks attribute '{name}'")
    return value


def _float(el: etree._Element, name: str, file: str, default: float | None = None):
    text = el.get(name)
    if text is None:
        if default is None:
            raise SspError(f"{_where(file, el)} lacks attribute '{name}'")
        return default
    try:
        value = float(text)
    except ValueError:
        raise SspError(f"{_where(file, el)}: {name}='{text}' is not a number") from None
    if not math.isfinite(value):
        raise SspError(f"{_where(file, el)}: {name}='{text}' is not a finite number")
    return value


def _parse_ssd(data: bytes, file: str, resolve) -> System:
    root = _parse_xml(data, file)
    if root.tag != _SSD + "SystemStructureDescription":
        namespace = etree.QName(root).namespace
        if etree.QName(root).localname == "SystemStructureDescription":
            raise SspError(f"{_where(file, root)} has the namespace '{namespace}', not the "
                           f"SSP 1.0 namespace '{NS_SSD}'")
        raise SspError(f"{_where(file, root)} is not an ssd:SystemStructureDescription")
    system = root.find(_SSD + "System")
    if system is None:
        raise SspError(f"{_where(file, root)} has no ssd:System")
    for unsupported in ("Connectors", "ParameterBindings"):
        el = system.find(_SSD + unsupported)
        if el is not None and len(el):
            raise SspError(f"{_where(file, el)}: system-level {unsupported} are not supported")

    components: dict[str, Path] = {}
    parameters: dict[str, dict[str, Value]] = {}
    connectors: dict[str, dict[str, Connector]] = {}
    elements = system.find(_SSD + "Elements")
    for el in elements if elements is not None else ():
        if not isinstance(el.tag, str):
            continue  # comments, processing instructions
        if el.tag != _SSD + "Component":
            raise SspError(f"{_where(file, el)}: only ssd:Component elements are supported")
        name = _attr(el, "name", file)
        if name in components:
            raise SspError(f"{_where(file, el)}: duplicate component name '{name}'")
        kind = el.get("type", FMU_MIME)
        if kind != FMU_MIME:
            raise SspError(f"{_where(file, el)}: component '{name}' of type '{kind}' is not an FMU")
        implementation = el.get("implementation", "any")
        if implementation not in ("any", "CoSimulation"):
            raise SspError(f"{_where(file, el)}: component '{name}' asks for its "
                           f"{implementation} implementation; this master runs Co-Simulation")
        components[name] = resolve(_attr(el, "source", file), _where(file, el))
        declared = _read_connectors(el, file)
        if declared:
            connectors[name] = declared
        values = _read_bindings(el, file, resolve)
        if values:
            parameters[name] = values

    connections = []
    conns = system.find(_SSD + "Connections")
    for el in conns.iterfind(_SSD + "Connection") if conns is not None else ():
        ends = [el.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector")]
        for attr, value in zip(("startElement", "startConnector", "endElement", "endConnector"), ends):
            if value is None:
                what = "system-level connectors are not supported" if attr.endswith("Element") \
                    else f"lacks attribute '{attr}'"
                raise SspError(f"{_where(file, el)} {what}")
        factor, offset = 1.0, 0.0
        for tr in el.iterfind(_SSC + "*"):
            if etree.QName(tr).localname != "LinearTransformation":
                raise SspError(f"{_where(file, tr)}: only LinearTransformation is supported")
            factor = _float(tr, "factor", file, 1.0)
            offset = _float(tr, "offset", file, 0.0)
        for k, attr in ((1, "startIndices"), (3, "endIndices")):
            if el.get(attr) is not None:
                ends[k] = element_name(ends[k], [i - 1 for i in _indices(el, attr, file)])
        connections.append(Connection(*ends, factor=factor, offset=offset))

    return System(components, tuple(connections), parameters,
                  _read_default_experiment(root, file), _attr(system, "name", file),
                  connectors=connectors)


def _indices(el: etree._Element, attr: str, file: str) -> list[int]:
    """The 1-based indices of an SSP 2.0 connection's ``startIndices``/``endIndices``."""
    text = el.get(attr, "")
    try:
        indices = [int(token) for token in text.split()]
    except ValueError:
        indices = []
    if not indices or min(indices) < 1:
        raise SspError(f"{_where(file, el)}: {attr}='{text}' is not a list of indices 1, 2, ...")
    return indices


def _read_connectors(component: etree._Element, file: str) -> dict[str, Connector]:
    """The connectors a component declares: kind, ssc type and dimensions."""
    declared = {}
    for con in component.iterfind(f"{_SSD}Connectors/{_SSD}Connector"):
        name = _attr(con, "name", file)
        typed = [t for t in con if isinstance(t.tag, str) and etree.QName(t).namespace == NS_SSC
                 and etree.QName(t).localname in (*_TYPES_2, "Clock")]
        shape = []
        for dim in con.iterfind(_SSC + "Dimension"):
            size = dim.get("size")
            if size is not None and not size.isdigit():
                raise SspError(f"{_where(file, dim)}: size='{size}' is not a whole number")
            shape.append(None if size is None else int(size))
        declared[name] = Connector(con.get("kind"),
                                   etree.QName(typed[0]).localname if typed else None,
                                   tuple(shape))
    return declared


def _read_default_experiment(root: etree._Element, file: str) -> DefaultExperiment:
    de = root.find(_SSD + "DefaultExperiment")
    if de is None:
        return DefaultExperiment()
    stop = de.get("stopTime")
    step = None
    for fixed in de.iterfind(f"{_SSD}Annotations/{_SSC}Annotation/{_OSP}Algorithm/"
                             f"{_OSP}FixedStepAlgorithm"):
        step = _float(fixed, "baseStepSize", file)
    return DefaultExperiment(_float(de, "startTime", file, 0.0),
                             None if stop is None else _float(de, "stopTime", file), step)


def _read_bindings(component: etree._Element, file: str, resolve) -> dict[str, Value]:
    values: dict[str, Value] = {}
    for binding in component.iterfind(f"{_SSD}ParameterBindings/{_SSD}ParameterBinding"):
        if binding.find(_SSD + "ParameterMapping") is not None:
            raise SspError(f"{_where(file, binding)}: parameter mappings are not supported")
        source = binding.get("source")
        if source is not None:
            ssv = resolve(source, _where(file, binding))
            ssv_file = str(ssv)
            try:
                data = ssv.read_bytes()
            except OSError as exc:
                raise SspError(f"{_where(file, binding)}: cannot read '{source}' "
                               f"({exc.strerror or exc})") from None
            pset = _parse_xml(data, ssv_file)
        else:
            ssv_file = file
            pset = binding.find(f"{_SSD}ParameterValues/{_SSV}ParameterSet")
            if pset is None:
                raise SspError(f"{_where(file, binding)} has no ssd:ParameterValues/ssv:ParameterSet")
        if pset.tag != _SSV + "ParameterSet":
            raise SspError(f"{_where(ssv_file, pset)} is not an ssv:ParameterSet")
        prefix = binding.get("prefix", "")     # SSP 1.0: prepended to the set's names
        for par in pset.iterfind(f"{_SSV}Parameters/{_SSV}Parameter"):
            name = prefix + _attr(par, "name", ssv_file)
            values.update(_parameter_values(par, name, ssv_file))
    return values


def _is_integer(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True


def _parameter_values(par: etree._Element, name: str, file: str) -> dict[str, Value]:
    """``{name: value}`` of one ssv:Parameter; of an SSP 2.0 array parameter (with
    ``ssv:Dimension`` elements), one per element ``name[i,j]`` in row-major order."""
    for typed in par:
        if not isinstance(typed.tag, str) or etree.QName(typed).namespace != NS_SSV:
            continue
        kind = etree.QName(typed).localname
        if kind not in _TYPES_2:
            continue
        shape = _parameter_shape(par, file)
        if not shape:
            return {name: _typed_value(typed, kind, _attr(typed, "value", file), file)}
        texts = [_attr(v, "value", file) for v in typed.iterfind(_SSV + "Value")]
        if not texts:
            text = _attr(typed, "value", file)
            texts = text.split() if kind not in ("String", "Enumeration", "Binary") else [text]
        count = 1
        for n in shape:
            count *= n
        if len(texts) != count:
            raise SspError(f"{_where(file, typed)}: {len(texts)} values for an array of "
                           f"{'x'.join(map(str, shape))} = {count} elements")
        indices = _row_major(shape)
        return {element_name(name, index): _typed_value(typed, kind, text, file)
                for index, text in zip(indices, texts)}
    raise SspError(f"{_where(file, par)} '{par.get('name')}' has no typed value")


def _parameter_shape(par: etree._Element, file: str) -> tuple[int, ...]:
    """The dimensions of an SSP 2.0 array parameter (each must give its size)."""
    shape = []
    for dim in par.iterfind(_SSV + "Dimension"):
        size = dim.get("size", "")
        if not size.isdigit() or int(size) < 1:
            raise SspError(f"{_where(file, dim)}: a parameter's Dimension needs a size >= 1")
        shape.append(int(size))
    return tuple(shape)


def _row_major(shape: tuple[int, ...]) -> list[tuple[int, ...]]:
    """Every 0-based index of an array of ``shape``, in row-major order."""
    indices: list[tuple[int, ...]] = [()]
    for n in shape:
        indices = [index + (i,) for index in indices for i in range(n)]
    return indices


def _typed_value(typed: etree._Element, kind: str, text: str, file: str) -> Value:
    """One value of the ssv type ``kind`` from its text."""
    try:
        if kind in _FLOATS:
            value = float(text)
            if not math.isfinite(value):
                raise ValueError
            return value
        if kind == "Enumeration" and not _is_integer(text):
            if not text.strip():
                raise ValueError
            return text          # an item name (SSP 1.0), checked against the FMU
        if kind in INTEGER_RANGES or kind == "Enumeration":
            value = int(text)
            # SSP 2.0 section 4.5.1: an Enumeration's underlying type is Integer's
            low, high = INTEGER_RANGES["Integer" if kind == "Enumeration" else kind]
            if not low <= value <= high:
                raise ValueError
            return value
        if kind == "Boolean":
            return {"true": True, "false": False, "1": True, "0": False}[text]
        if kind == "Binary":
            return bytes.fromhex(text)
        return text
    except (ValueError, KeyError):
        raise SspError(f"{_where(file, typed)}: value='{text}' is not a valid {kind}") from None


# ----------------------------------------------------------------------------- writing

def write_ssp(system: System, path: str | Path) -> Path:
    """Write ``system`` as an SSP archive with its FMUs under ``resources/``: SSP 2.0 if
    it holds an FMI 3.0 FMU, else SSP 1.0.

    Connectors are declared for every input, output and parameter of each FMU (kind,
    type and unit from its model description; an FMI 3.0 array as one array connector
    with its dimensions), so other SSP tools (libcosim) can check the connections.
    Start values of every element of an FMI 3.0 array become one array parameter, those
    of some elements one parameter per element; a connection to an element names the
    array connector and the element's ``startIndices``/``endIndices``.
    ``default_experiment.step`` becomes the OSP fixed-step annotation.
    """
    from puma_cosim.master import descriptions

    path = Path(path)
    sources: dict[Path, str] = {}
    for fmu in system.components.values():
        if fmu not in sources:
            if not fmu.is_file():
                raise SspError(f"{path}: FMU file '{fmu}' not found")
            stem, n = fmu.stem, 1
            while f"resources/{stem}.fmu" in sources.values():
                n += 1
                stem = f"{fmu.stem}_{n}"
            sources[fmu] = f"resources/{stem}.fmu"
    xml = _build_ssd(system, sources, {fmu: descriptions.read(fmu) for fmu in sources})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, xml)
        for fmu, member in sources.items():   # an FMU is a zip already: stored, read as fast as copied
            archive.write(fmu, member, compress_type=zipfile.ZIP_STORED)
    return path


def _format(value: Value, var_type: str | None = None, version: str = "1.0") -> tuple[str, str]:
    """SSV type name and text of a start value (repr keeps floats bit-exact); a value of
    an Enumeration variable is an ssv:Enumeration (its item name, or integer); in SSP 2.0
    a value of an FMI 3.0 variable has the variable's type."""
    if var_type == "Enumeration" and isinstance(value, (int, str)) and not isinstance(value, bool):
        return "Enumeration", str(value)
    if version == "2.0" and var_type in _TYPES_2 and var_type not in _TYPES:
        if var_type == "Binary":
            return "Binary", (bytes(value) if isinstance(value, (bytes, bytearray))
                              else bytes.fromhex(str(value))).hex()
        return var_type, repr(float(value)) if var_type in _FLOATS else str(int(value))
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Integer", str(value)
    if isinstance(value, float):
        return "Real", repr(value)
    if isinstance(value, str):
        return "String", value
    raise SspError(f"start value {value!r} has unsupported type {type(value).__name__}")


def _connector_kinds(version: str) -> tuple[str, ...]:
    base = ("input", "output", "parameter", "calculatedParameter")
    return (*base, "structuralParameter") if version == "2.0" else base


def _build_ssd(system: System, sources: dict[Path, str], descriptions) -> bytes:
    E = etree.Element
    S = etree.SubElement
    version = "2.0" if any(str(md.fmiVersion).startswith("3") for md in descriptions.values()) \
        else "1.0"
    nsmap = {"ssd": NS_SSD, "ssc": NS_SSC, "ssv": NS_SSV}
    if system.default_experiment.step is not None:
        nsmap["osp"] = NS_OSP  # on the root: libcosim reads xmlns attributes as elements
    root = E(_SSD + "SystemStructureDescription", nsmap=nsmap, name=system.name, version=version)
    sys_el = S(root, _SSD + "System", name=system.name)
    elements = S(sys_el, _SSD + "Elements")
    enumerations: dict[str, object] = {}      # declared type name -> SimpleType
    array_of: dict[str, dict[str, tuple[str, list[int]]]] = {}   # element -> (array, index)
    types = _TYPES_2 if version == "2.0" else _TYPES
    for name, fmu in system.components.items():
        comp = S(elements, _SSD + "Component", name=name, type=FMU_MIME, source=sources[fmu])
        connectors = S(comp, _SSD + "Connectors")
        md = descriptions[fmu]
        by_vr = {v.valueReference: v for v in md.modelVariables}
        arrays_here = array_of[name] = {}
        for var in md.modelVariables:
            if var.causality not in _connector_kinds(version) or getattr(var, "alias", None):
                continue
            if var.type == "Clock":
                continue
            con = S(connectors, _SSD + "Connector", name=var.name, kind=var.causality)
            kind = var.type if var.type in types else "Real"
            typed = S(con, _SSC + kind)
            if kind in _FLOATS and var.unit:
                typed.set("unit", var.unit)
            if kind == "Enumeration" and var.declaredType is not None:
                typed.set("name", var.declaredType.name)
                enumerations[var.declaredType.name] = var.declaredType
            for dim in var.dimensions:
                if dim.start is not None:
                    S(con, _SSC + "Dimension", size=str(dim.start))
                else:
                    S(con, _SSC + "Dimension", sizeConnector=by_vr[dim.valueReference].name)
            if var.dimensions:
                for index in _row_major(tuple(int(d) for d in var.shape)):
                    arrays_here[element_name(var.name, index)] = (var.name, [i + 1 for i in index])
        values = system.parameters.get(name)
        if values:
            binding = S(S(comp, _SSD + "ParameterBindings"), _SSD + "ParameterBinding")
            pset = S(S(binding, _SSD + "ParameterValues"), _SSV + "ParameterSet",
                     version=version, name=f"{name}_start_values")
            _write_parameters(S(pset, _SSV + "Parameters"), values, md, version)
    if system.connections:
        conns = S(sys_el, _SSD + "Connections")
        for c in system.connections:
            el = S(conns, _SSD + "Connection", startElement=c.start_element,
                   startConnector=c.start_connector, endElement=c.end_element,
                   endConnector=c.end_connector)
            for element, connector, attr in ((c.start_element, c.start_connector, "start"),
                                             (c.end_element, c.end_connector, "end")):
                array = array_of.get(element, {}).get(connector)
                if array is not None:
                    el.set(f"{attr}Connector", array[0])
                    el.set(f"{attr}Indices", " ".join(map(str, array[1])))
            if (c.factor, c.offset) != (1.0, 0.0):
                S(el, _SSC + "LinearTransformation", factor=repr(float(c.factor)),
                  offset=repr(float(c.offset)))
    if enumerations:
        defs = S(root, _SSD + "Enumerations")
        for type_name, declared in enumerations.items():
            enum = S(defs, _SSC + "Enumeration", name=type_name)
            for item in declared.items:
                S(enum, _SSC + "Item", name=item.name, value=str(item.value))
    de = system.default_experiment
    de_el = S(root, _SSD + "DefaultExperiment", startTime=repr(float(de.start)))
    if de.stop is not None:
        de_el.set("stopTime", repr(float(de.stop)))
    if de.step is not None:
        ann = S(S(de_el, _SSD + "Annotations"), _SSC + "Annotation", type=OSP_ANNOTATION)
        algo = S(ann, _OSP + "Algorithm")
        S(algo, _OSP + "FixedStepAlgorithm", baseStepSize=repr(float(de.step)))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _write_parameters(params: etree._Element, values: dict[str, Value], md, version: str) -> None:
    """The ssv:Parameter elements of one component's start values: an FMI 3.0 array whose
    every element has a value (given, or its start value) as one array parameter."""
    S = etree.SubElement
    types = {v.name: v.type for v in md.modelVariables}
    written: set[str] = set()
    for var in md.modelVariables:
        if not var.dimensions or getattr(var, "alias", None):
            continue
        indices = _row_major(tuple(int(d) for d in var.shape))
        names = [element_name(var.name, index) for index in indices]
        if not any(n in values for n in names):
            continue
        starts = str(var.start).split() if var.start is not None else []
        if var.type in ("String", "Binary") or not (
                all(n in values for n in names) or len(starts) == len(names)):
            continue                    # written element by element below
        par = S(params, _SSV + "Parameter", name=var.name)
        texts = []
        for k, n in enumerate(names):
            value = values[n] if n in values else start_value(var.type, starts[k])
            kind, text = _format(value, var.type, version)
            texts.append(text)
        if kind in ("String", "Enumeration", "Binary"):
            typed = S(par, _SSV + kind)
            for text in texts:
                S(typed, _SSV + "Value", value=text)
        else:
            S(par, _SSV + kind, value=" ".join(texts))
        for d in var.shape:
            S(par, _SSV + "Dimension", size=str(int(d)))
        written.update(names)
    for var_name, value in values.items():
        if var_name in written:
            continue
        kind, text = _format(value, types.get(var_name, array_type(var_name, types)), version)
        S(S(params, _SSV + "Parameter", name=var_name), _SSV + kind, value=text)
