"""Shared fixtures: the test FMUs (tiny pythonfmu ones, the project's, the C StatusFmu), built once per session."""
import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import pytest

from fmu_driver import Instance

from puma_cosim.building.shim import FMI2_HEADERS

TINY = Path(__file__).parent / "tiny_fmus"
FAULT = Path(__file__).parent / "fault_fmus"


@pytest.fixture(scope="session", autouse=True)
def temporary_files_in_pytests_folder(tmp_path_factory):
    """What the tests and the processes they start put in the temporary folder lands in
    pytest's own (which pytest rotates), not in /tmp."""
    folder = tmp_path_factory.mktemp("tmp")
    saved = os.environ.get("TMPDIR"), tempfile.tempdir
    os.environ["TMPDIR"] = tempfile.tempdir = str(folder)
    yield folder
    if saved[0] is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = saved[0]
    tempfile.tempdir = saved[1]


@pytest.fixture(scope="session")
def tiny_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{"Counter" | "Affine" | "Faulty": path to the built .fmu}`` (sources in tests/tiny_fmus)."""
    from pythonfmu.builder import FmuBuilder

    dest = tmp_path_factory.mktemp("tiny_fmus")
    return {script.stem.capitalize(): FmuBuilder.build_FMU(script, dest=dest)
            for script in sorted(TINY.glob("*.py"))}


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory) -> dict[str, Path]:
    """The project's four FMUs, built once per session by ``puma_cosim.building.builder.build_all``."""
    from puma_cosim.building.builder import build_all

    return build_all(tmp_path_factory.mktemp("project_fmus"))


@pytest.fixture(scope="session")
def project_fmus3(project_fmus, tmp_path_factory) -> dict[str, Path]:
    """The project's four FMUs as FMI 3.0 FMUs: copies of :func:`project_fmus` made FMI 3.0
    by ``install_shim(fmi_version=3)``, as ``build_all(fmi_version=3)`` makes them."""
    from puma_cosim.building.shim import install_shim

    dest = tmp_path_factory.mktemp("project_fmus3")
    made = {}
    for model, fmu in project_fmus.items():
        made[model] = Path(shutil.copy2(fmu, dest / fmu.name))
        install_shim(made[model], fmi_version=3)
    return made


@pytest.fixture
def instance(project_fmus):
    """A factory ``instance(model, start_values=None)`` of initialized instances."""
    made: list[Instance] = []

    def make(model: str, start_values=None, initialize=True) -> Instance:
        inst = Instance(project_fmus[model], name=f"{model.lower()}{len(made)}")
        made.append(inst)
        return inst.start(start_values) if initialize else inst

    yield make
    for inst in made:
        try:
            inst.close()
        except Exception:
            pass


@pytest.fixture(scope="session")
def status_fmu(tmp_path_factory) -> Path:
    """``StatusFmu.fmu`` (tests/fault_fmus): fails, or asks to end the simulation, on request."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler")
    root = tmp_path_factory.mktemp("status_fmu")
    binaries = root / "content" / "binaries" / "linux64"
    binaries.mkdir(parents=True)
    subprocess.run([compiler, "-shared", "-fPIC", "-O1", "-Wall", "-Werror",
                    "-Wno-unused-parameter", "-I", str(FMI2_HEADERS),
                    "-o", str(binaries / "StatusFmu.so"), str(FAULT / "status_fmu.c")],
                   check=True, capture_output=True)
    fmu = root / "StatusFmu.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.write(FAULT / "StatusFmu.xml", "modelDescription.xml")
        archive.write(binaries / "StatusFmu.so", "binaries/linux64/StatusFmu.so")
    return fmu


def _tmpfs(mount: Path, options: str):
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mount)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    return mount


@pytest.fixture
def small_disk(tmp_path):
    """A 96 KiB tmpfs (root only): a disk that fills up during a run."""
    yield _tmpfs(tmp_path / "disk", "size=96k")
    subprocess.run(["umount", str(tmp_path / "disk")], check=True)


@pytest.fixture
def read_only(tmp_path):
    """A read-only tmpfs (root only; root ignores file permissions, not a read-only mount)."""
    yield _tmpfs(tmp_path / "ro", "ro,size=64k")
    subprocess.run(["umount", str(tmp_path / "ro")], check=True)
