"""The master's loading of FMU binaries (puma_cosim.master.fmi_library): each function
typed as fmpy types it, a binary that lacks one refused by name, unloaded once."""
import shutil
import subprocess
import zipfile

import fmpy
import pytest
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmu_driver import unload_library

from puma_cosim.master import extractions, fmi_library
from puma_cosim.master.fmi_library import Library, LibraryError


def test_the_platform_folders_are_fmpys():
    assert (fmi_library.PLATFORM, fmi_library.PLATFORM_TUPLE, fmi_library.EXTENSION) == (
        fmpy.platform, fmpy.platform_tuple, fmpy.sharedLibraryExtension)


def signature(function) -> list[str]:
    """A ctypes function's result and argument types by name (callback and structure
    types are classes of each binding's own, of the same names)."""
    def name(t):
        return "None" if t is None else t.__name__
    return [name(function.restype), *map(name, function.argtypes)]


def unzipped(fmu, tmp_path):
    folder = tmp_path / fmu.stem
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    return folder


@pytest.mark.parametrize("version", [2, 3])
def test_every_function_is_typed_as_fmpy_types_it(version, status_fmu, reference_fmus,
                                                  tmp_path):
    fmu, slave = (status_fmu, FMU2Slave) if version == 2 else (reference_fmus["Feedthrough"],
                                                             FMU3Slave)
    folder = unzipped(fmu, tmp_path)
    md = fmpy.read_model_description(str(fmu))
    ours = Library(str(folder), md.coSimulation.modelIdentifier, version)
    theirs = slave(guid=md.guid, unzipDirectory=str(folder),
                   modelIdentifier=md.coSimulation.modelIdentifier)
    try:
        for name in fmi_library.SIGNATURES[version]:
            assert signature(ours.function(name)) == signature(getattr(theirs.dll, name)), name
    finally:
        unload_library(theirs)
        ours.unload()


def test_a_binary_that_lacks_a_function_is_refused_by_name(tmp_path):
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler")
    binaries = tmp_path / "binaries" / fmi_library.PLATFORM
    binaries.mkdir(parents=True)
    source = tmp_path / "partial.c"
    source.write_text("void *fmi2Instantiate(void) { return 0; }\n")
    subprocess.run([compiler, "-shared", "-fPIC", "-o", str(binaries / "partial.so"),
                    str(source)], check=True)
    with pytest.raises(LibraryError, match="lacks the FMI function fmi2FreeInstance"):
        Library(str(tmp_path), "partial", 2)
    with pytest.raises(LibraryError, match="cannot find the shared library"):
        Library(str(tmp_path), "absent", 2)
    (binaries / "text.so").write_text("not a library")
    with pytest.raises(LibraryError, match="cannot load the shared library"):
        Library(str(tmp_path), "text", 2)


def test_a_library_is_unloaded_once(status_fmu, tmp_path):
    library = Library(str(unzipped(status_fmu, tmp_path)), "StatusFmu", 2)
    library.unload()
    library.unload()
    assert library.dll is None


@pytest.mark.parametrize("member", ["/etc/x", "a\\b", "c:/x"])
def test_an_archive_with_an_absolute_or_backslashed_member_is_not_extracted(member, tmp_path):
    fmu = tmp_path / "bad.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", "<x/>")
        archive.writestr(member, "x")
    with pytest.raises(ValueError, match="illegal path"):
        extractions.extract(str(fmu), str(tmp_path / "out"), lambda name: True)
    assert not (tmp_path / "out").exists()
