"""The FMUs' compiled model code (``puma-cosim build --model-code``; docs/performance.md).

* FMUs built with the default ``compiled`` carry the extensions of
  ``model_code.COMPILED`` beside their sources, with the record of the sources they were
  made from; ``python`` FMUs carry none;
* scenarios A and B, under Jacobi and Gauss-Seidel, give the same samples at every
  communication step with either kind of FMU;
* the extensions need no glibc newer than the FMUs' floor (2.28);
* where they are actually loaded: in this host's process, and in the FMU's child with
  the carried Python and the machine's Python hidden (the processes' memory maps);
* without a C compiler the build warns once and the FMUs run their sources.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from samples import COLUMNS, fmi_samples

from puma_cosim.building import model_code
from puma_cosim.building.builder import build_all
from puma_cosim.building.glibc_floor import glibc_needs
from puma_cosim.components import extension_check

SUFFIX = model_code.SUFFIX


@pytest.fixture(scope="module")
def python_fmus(tmp_path_factory) -> dict[str, Path]:
    return build_all(tmp_path_factory.mktemp("python_fmus"), model_code="python")


def carried(fmu: Path) -> dict[str, bytes]:
    """``{name: bytes}`` of the files of the FMU's vendored ``components`` folder."""
    with zipfile.ZipFile(fmu) as z:
        return {Path(n).name: z.read(n) for n in z.namelist()
                if Path(n).parent.name == "components" and n.startswith("resources/")}


def test_compiled_fmus_carry_the_extensions_with_the_record_of_their_sources(project_fmus,
                                                                            python_fmus):
    for model, fmu in project_fmus.items():
        files = carried(fmu)
        record = json.loads(files[extension_check.RECORD])
        assert set(record) == set(model_code.COMPILED), model
        for name in model_code.COMPILED:
            assert f"{name}{SUFFIX}" in files
            assert record[name] == f"{len(files[name + '.py'])}-{zlib.crc32(files[name + '.py']):08x}"
    for model, fmu in python_fmus.items():
        assert not [n for n in carried(fmu) if n.endswith(".so")], model


@pytest.mark.parametrize("name, algorithm", [("paper-a", "jacobi"), ("paper-a", "gauss-seidel"),
                                             ("paper-b", "jacobi"), ("paper-b", "gauss-seidel")])
def test_compiled_and_python_fmus_give_the_same_samples_at_every_step(project_fmus, python_fmus,
                                                                      name, algorithm):
    """Over the whole scenario at the paper's step (20000 steps; B through its pulse)."""
    compiled, python = (fmi_samples(next(iter(fmus.values())).parent, name, algorithm, 1e-4,
                                    2.0, "calm") for fmus in (project_fmus, python_fmus))
    assert compiled.shape == python.shape == (20001, len(COLUMNS))
    assert np.array_equal(compiled, python)
    assert np.ptp(compiled, axis=0).max() > 0


def test_the_extensions_need_no_glibc_newer_than_the_floor():
    folder = model_code.cached_extensions()
    for name in model_code.COMPILED:
        assert glibc_needs(folder / f"{name}{SUFFIX}") <= (2, 28), name


PROBE = """
import os, sys, fmpy
from pathlib import Path
from fmpy.fmi2 import FMU2Slave
md = fmpy.read_model_description(sys.argv[1])
fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(sys.argv[1]),
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
fmu.instantiate(); fmu.setupExperiment(startTime=0.0); fmu.enterInitializationMode()
fmu.exitInitializationMode(); fmu.doStep(0.0, 1e-3)
children = [p.name for p in Path("/proc").iterdir() if p.name.isdigit()
            and (p / "stat").read_text().rsplit(")", 1)[1].split()[1] == str(os.getpid())]
for pid in ["self", *children]:
    maps = Path(f"/proc/{pid}/maps").read_text()
    print(pid, " ".join(sorted({line.split()[-1] for line in maps.splitlines()
                                if "_kernel" in line})))
fmu.terminate(); fmu.freeInstance()
"""


@pytest.mark.parametrize("place", ["in-process", "child"])
def test_the_plant_runs_its_compiled_kernels_in_the_host_and_in_the_child(project_fmus, place,
                                                                         tmp_path):
    """The memory maps of the host process and of the FMU's child (the FMU's own Python,
    with the machine's Python hidden: PYTHON* unset) show which kernels each runs: the
    plant's and the clock of its doStep."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env.update(PUMA_COSIM_FMU_PROCESS=place, TMPDIR=str(tmp_path))
    run = subprocess.run([sys.executable, "-c", PROBE, str(project_fmus["PumaPlant"])],
                         env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    mapped = dict((line.split(" ", 1) + [""])[:2] for line in run.stdout.splitlines())
    vendored = {pid for pid, files in mapped.items()
                if "pumacosim_pumaplant" in files and f"plant_kernel{SUFFIX}" in files
                and f"clock_kernel{SUFFIX}" in files}
    assert vendored == ({"self"} if place == "in-process" else set(mapped) - {"self"}), mapped
    if place == "child":
        assert len(mapped) == 2                     # the host and the FMU's child


def test_without_a_c_compiler_the_build_warns_once_and_the_fmus_run_their_sources(tmp_path):
    """A fresh cache and a PATH without ``cc``: no extensions, one warning for two FMUs,
    and the FMU computes."""
    script = f"""
import logging, sys
from pathlib import Path
logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
from puma_cosim.building.builder import build_all
fmus = build_all(Path({str(tmp_path / 'fmus')!r}), models=["CircleTrajectory", "PumaPlant"])
import fmpy
r = fmpy.simulate_fmu(str(fmus["PumaPlant"]), stop_time=0.01, output_interval=1e-3,
                      start_values={{"v[1]": 5.0}}, output=["q[1]"])
print("q1", r["q[1]"][-1])
"""
    env = {**os.environ, "PATH": str(Path(sys.executable).parent),      # no cc there
           "PUMA_COSIM_CACHE": str(tmp_path / "cache")}
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    warnings = [ln for ln in run.stderr.splitlines() if "runs as plain Python" in ln]
    assert len(warnings) == 1, run.stderr
    assert "no C compiler" in warnings[0]
    assert float(run.stdout.split("q1")[1]) > 0.0
    for fmu in (tmp_path / "fmus").glob("*.fmu"):
        assert not [n for n in carried(fmu) if n.endswith(".so")]


def test_an_extension_that_does_not_match_its_source_is_not_run(tmp_path):
    """An edited source beside its extension: the source runs, with one warning."""
    folder = tmp_path / "pkg" / "components"
    built = model_code.cached_extensions()
    folder.mkdir(parents=True)
    (folder.parent / "__init__.py").write_text("")
    here = Path(extension_check.__file__).parent
    for name in ("__init__", "extension_check", "cython_shim", "plant_kernel"):
        (folder / f"{name}.py").write_bytes((here / f"{name}.py").read_bytes())
    (folder / f"plant_kernel{SUFFIX}").write_bytes((built / f"plant_kernel{SUFFIX}").read_bytes())
    (folder / extension_check.RECORD).write_bytes((built / extension_check.RECORD).read_bytes())
    probe = "import pkg.components.plant_kernel as m; print(m.__file__)"
    fresh = subprocess.run([sys.executable, "-W", "always", "-c", probe], cwd=tmp_path,
                           capture_output=True, text=True, timeout=60)
    assert fresh.stdout.strip().endswith(SUFFIX) and "do not match" not in fresh.stderr
    with open(folder / "plant_kernel.py", "a") as f:
        f.write("\n# edited\n")
    stale = subprocess.run([sys.executable, "-W", "always", "-c", probe], cwd=tmp_path,
                           capture_output=True, text=True, timeout=60)
    assert stale.stdout.strip().endswith("plant_kernel.py"), stale.stderr
    assert stale.stderr.count("do not match their sources") == 1


def test_the_caches_key_on_cythons_version_without_importing_it():
    probe = ("import sys; from puma_cosim.building import model_code; "
             "v = model_code.compiler_version(); print(v, 'Cython' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=60)
    import Cython

    assert run.stdout.split() == [Cython.__version__, "False"]
