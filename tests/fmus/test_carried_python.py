"""The Python the project's FMUs carry, where no Python is installed: on this machine with
every Python installation hidden, in a Debian bullseye chroot (glibc 2.31, made by
tests/old_glibc.py with debootstrap; .ci/run makes it), and in its light variant.

The C host (tests/c_host/fmi2_host.c, lowered to the same floor as the FMUs) runs the
plant; its lines in the chroot (in-process and with the slave in a child process) and
those of the plant built with ``python="traced"`` must equal those of the plant as built
on this machine.
"""
from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import pytest
from c_host import can_hide_python, clean_env, compile_c_host, without_python

import old_glibc
from puma_cosim.building.glibc_floor import glibc_needs, lower_glibc
from puma_cosim.building.shim import GLIBC_PARTS

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the linux64 layer")

H, STEPS = 1e-3, 40
INSIDE = Path("/opt/fmu")


@pytest.fixture(scope="module")
def bullseye() -> Path:
    root = old_glibc.chroot("bullseye", create=False)
    if root is None:
        pytest.skip("no bullseye chroot: 'python tests/old_glibc.py' (root, debootstrap) makes one; .ci/run does")
    return root


def _unzip(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


@pytest.fixture(scope="module")
def plant(project_fmus, tmp_path_factory) -> tuple[Path, Path]:
    """(unzipped plant FMU, host lowered to the floor)."""
    folder = tmp_path_factory.mktemp("old_glibc")
    unzipped = _unzip(project_fmus["PumaPlant"], folder / "PumaPlant")
    host = compile_c_host("fmi2_host", folder / "fmi2_host", *GLIBC_PARTS)
    lower_glibc(host)
    assert glibc_needs(host) <= (2, 28)
    return unzipped, host


def _argv(host: Path, unzipped: Path, at: Path | None = None) -> list[str]:
    """The host's command for the plant unzipped in ``unzipped`` (seen at ``at`` by the host):
    two voltages set, one ramped, four outputs."""
    from fmpy import read_model_description

    md = read_model_description(str(unzipped))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return [str(host), "--set", f"{vr['v[1]']}=2.0", "--set", f"{vr['v[2]']}=-1.5", "--ramp",
            f"{vr['v[3]']}=40.0", str(at or unzipped), "PumaPlant", md.guid, repr(H), str(STEPS),
            *(f"{n}={vr[n]}" for n in ("q[1]", "q[2]", "q[3]", "dq[3]"))]


@pytest.fixture(scope="module")
def here(plant) -> list[str]:
    import subprocess

    if not can_hide_python():
        pytest.skip("hiding the Python installations needs root and unshare")
    unzipped, host = plant
    proc = subprocess.run(without_python(_argv(host, unzipped)), capture_output=True, text=True,
                          env=clean_env(), timeout=60)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.splitlines()


@pytest.mark.parametrize("place", ["in-process", "child"])
def test_plant_on_glibc_2_31_without_python(bullseye, plant, here, place):
    unzipped, host = plant
    env = {**old_glibc.ENV, "PUMA_COSIM_FMU_PROCESS": place}
    probe = old_glibc.run_in(bullseye, ["sh", "-c", "ldd --version | head -1; command -v python3 || echo none"])
    assert "2.31" in probe.stdout and probe.stdout.split()[-1] == "none"
    proc = old_glibc.run_in(bullseye, _argv(INSIDE / "fmi2_host", unzipped, at=INSIDE / "fmu"),
                            {host: INSIDE / "fmi2_host", unzipped: INSIDE / "fmu"}, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].endswith("done") and "Error" not in proc.stderr, proc.stderr
    assert "not found" not in proc.stderr, proc.stderr  # no loader warning either
    assert len(here) == STEPS + 1
    assert proc.stdout.splitlines() == here


def test_the_light_variant_computes_the_same(project_fmus, plant, here, tmp_path):
    """``python="traced"``: only the modules the slave imported in a trace, same lines."""
    import subprocess

    from puma_cosim.building.builder import build_fmu

    unzipped, host = plant
    light = build_fmu("PumaPlant", tmp_path / "light", python="traced")
    with zipfile.ZipFile(light) as z:
        carried = [n for n in z.namelist() if n.startswith("binaries/linux64/python/lib/python3")]
        facts = z.read("resources/native_shim.json").decode()
    assert '"variant": "traced"' in facts
    assert 1 <= len(carried) < 20                    # a few extension modules, not 60
    assert light.stat().st_size < 0.5 * project_fmus["PumaPlant"].stat().st_size
    light_unzipped = _unzip(light, tmp_path / "u")
    for place in ("in-process", "child"):
        proc = subprocess.run(without_python(_argv(host, light_unzipped)), capture_output=True, text=True,
                              env={**clean_env(), "PUMA_COSIM_FMU_PROCESS": place}, timeout=60)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.splitlines() == here, place



def test_this_master_extracts_the_carried_python_only_where_it_needs_it(project_fmus, monkeypatch):
    """Its own Python serves the FMU: binaries/linux64/python/ is not written; asked for
    children, it is."""
    import shutil

    from puma_cosim.master.fmi import extract_for_here

    folders = set()
    for place, carried in (("auto", False), ("child", True)):
        monkeypatch.setenv("PUMA_COSIM_FMU_PROCESS", place)
        folder, cached = extract_for_here(project_fmus["PumaPlant"])
        folder = Path(folder)
        folders.add(folder)
        try:
            assert (folder / "binaries/linux64/PumaPlant.so").is_file()
            assert (folder / "binaries/linux64/python/lib").is_dir() == carried, place
        finally:
            if not cached:
                shutil.rmtree(folder)
    assert len(folders) == 2, "the two extractions are two folders of the cache"
