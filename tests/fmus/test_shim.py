"""The native FMI layer (cosim/building/shim.py, cosim/building/native) makes pythonfmu FMUs
load in non-Python hosts, and computes what pythonfmu's own binary computes.

A plain C host (tests/c_host/fmi2_host.c), run with an environment stripped of every
Python hint (and, where this machine allows, with every Python installation hidden), must
print exactly (``%.17g``) what fmpy computes with the unshimmed FMU.
"""
from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from c_host import can_hide_python, clean_env, compile_c_host, without_python
from fmu_driver import close_slave

from puma_cosim.building import BuildError, bundle
from puma_cosim.building.shim import compile_shim, install_shim, runtime_module

HERE = Path(__file__).parents[1]
SCRIPT = HERE / "native_fmus" / "integrator.py"
MID = "Integrator"
H, N_STEPS = 0.1, 25
OUTPUTS = ["x", "y", "n", "host_marker"]

FMI2_FUNCTIONS = """
fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate fmi2FreeInstance
fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode fmi2Terminate
fmi2Reset fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal fmi2SetInteger
fmi2SetBoolean fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate
fmi2SerializedFMUstateSize fmi2SerializeFMUstate fmi2DeSerializeFMUstate
fmi2GetDirectionalDerivative fmi2SetRealInputDerivatives fmi2GetRealOutputDerivatives
fmi2DoStep fmi2CancelStep fmi2GetStatus fmi2GetRealStatus fmi2GetIntegerStatus
fmi2GetBooleanStatus fmi2GetStringStatus""".split()

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("gcc") is None,
                                reason="linux64 shim; needs gcc")


@pytest.fixture(scope="module")
def shim_fmus(tmp_path_factory) -> tuple[Path, Path]:
    """(plain pythonfmu FMU, the same FMU with the shim installed)."""
    from pythonfmu.builder import FmuBuilder

    d = tmp_path_factory.mktemp("native_fmus")
    plain = FmuBuilder.build_FMU(SCRIPT, dest=d / "plain")
    shimmed = d / "shimmed" / plain.name
    shimmed.parent.mkdir()
    shutil.copy2(plain, shimmed)
    install_shim(shimmed, cc="gcc")
    return plain, shimmed


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_c_host("fmi2_host", tmp_path_factory.mktemp("c_host") / "fmi2_host")


def unzip(fmu: Path, dest: Path) -> tuple[Path, str, dict[str, tuple[int, str]]]:
    """(dir, guid, {name: (vr, type)})."""
    from fmpy import read_model_description

    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    md = read_model_description(str(dest))
    return dest, md.guid, {v.name: (v.valueReference, v.type) for v in md.modelVariables}


def run_host(host: Path, unzipped: Path, guid: str, variables, n=N_STEPS, names=OUTPUTS, env=None,
             hide_python=False, mid=MID):
    specs = [f"{nm}={variables[nm][0]}" + (":i" if variables[nm][1] == "Integer" else "") for nm in names]
    argv = [str(host), str(unzipped), mid, guid, repr(H), str(n), *specs]
    return subprocess.run(without_python(argv) if hide_python else argv, capture_output=True, text=True,
                          env=env or clean_env(), cwd=unzipped, timeout=60)


def fmpy_lines(fmu: Path, dest: Path, n=N_STEPS, names=OUTPUTS) -> list[str]:
    """What fmi2_host prints, computed through fmpy in this process."""
    from fmpy.fmi2 import FMU2Slave

    unzipped, guid, variables = unzip(fmu, dest)
    slave = FMU2Slave(guid=guid, unzipDirectory=str(unzipped), modelIdentifier=MID, instanceName="instance")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        lines = ["# t " + " ".join(names)]
        for k in range(n):
            slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            row = ["%.17g" % ((k + 1) * H)]
            for nm in names:
                vr, typ = variables[nm]
                if typ == "Integer":
                    row.append("%d" % slave.getInteger([vr])[0])
                else:
                    row.append("%.17g" % slave.getReal([vr])[0])
            lines.append(" ".join(row))
    finally:
        close_slave(slave)
    return lines


def test_unshimmed_fmu_fails_in_c_host(shim_fmus, host, tmp_path):
    """The problem being fixed: pythonfmu's binary needs the Python C API in the process."""
    unzipped, guid, variables = unzip(shim_fmus[0], tmp_path / "u")
    proc = run_host(host, unzipped, guid, variables, n=1)
    assert proc.returncode == 2
    assert "undefined symbol" in proc.stderr


def test_shim_exports_fmi2_and_links_no_python(shim_fmus, tmp_path):
    unzipped, _, _ = unzip(shim_fmus[1], tmp_path / "u")
    shim = unzipped / "binaries" / "linux64" / f"{MID}.so"
    lib = ctypes.CDLL(str(shim))  # loads without any Python symbol being resolved
    missing = [f for f in FMI2_FUNCTIONS if not hasattr(lib, f)]
    assert not missing
    if shutil.which("nm"):
        out = subprocess.run(["nm", "-D", "--undefined-only", str(shim)], capture_output=True, text=True,
                             check=True).stdout
        assert not [ln for ln in out.splitlines() if " Py" in ln or " _Py" in ln]
        exported = subprocess.run(["nm", "-D", "--defined-only", str(shim)], capture_output=True, text=True,
                                  check=True).stdout.split()
        assert sorted(s for s in exported if s.startswith("fmi2")) == sorted(FMI2_FUNCTIONS)


def test_install_shim_keeps_everything_else(shim_fmus):
    plain, shimmed = shim_fmus
    with zipfile.ZipFile(plain) as zp, zipfile.ZipFile(shimmed) as zs:
        p_names, s_names = set(zp.namelist()), set(zs.namelist())
        binary, child = f"binaries/linux64/{MID}.so", f"binaries/linux64/{MID}-slave"
        runtime = f"resources/{runtime_module()}.py"
        folder = bundle.cached_bundle()[0]
        carried = {f"{bundle.FOLDER}/{p.relative_to(folder).as_posix()}": p for p in folder.rglob("*")
                   if p.is_file()}
        assert s_names == p_names | {runtime, "resources/native_shim.json", child} | set(carried)
        for name in p_names - {binary}:
            assert zp.read(name) == zs.read(name), name
        for name, path in carried.items():
            assert zs.read(name) == path.read_bytes(), name
        assert zs.read(binary) != zp.read(binary)       # the layer replaces pythonfmu's binary
        for name in (binary, child):                    # executable where the unzipper keeps modes
            assert zs.getinfo(name).external_attr >> 16 == 0o100755


def test_every_binary_of_the_fmu_needs_at_most_the_glibc_floor(shim_fmus, tmp_path):
    from puma_cosim.building.glibc_floor import glibc_needs

    unzipped, _, _ = unzip(shim_fmus[1], tmp_path / "u")
    floor = tuple(int(x) for x in bundle.cached_bundle()[1]["glibc_floor"].split("."))
    assert floor <= (2, 28)
    elf = [p for p in (unzipped / "binaries" / "linux64").rglob("*")
           if p.is_file() and p.read_bytes()[:4] == b"\x7fELF"]
    assert len(elf) > 50            # the layer, its child, libpython, the extension modules, libraries
    assert {p.name: glibc_needs(p) for p in elf if glibc_needs(p) > floor} == {}


def test_install_shim_is_idempotent(shim_fmus, tmp_path):
    again = tmp_path / shim_fmus[1].name
    shutil.copy2(shim_fmus[1], again)
    install_shim(again, cc="gcc")
    with zipfile.ZipFile(shim_fmus[1]) as z1, zipfile.ZipFile(again) as z2:
        assert sorted(z1.namelist()) == sorted(z2.namelist())
        for name in z1.namelist():
            assert z1.read(name) == z2.read(name), name


def test_fmpy_validate_unchanged(shim_fmus):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(shim_fmus[1])) == validate_fmu(str(shim_fmus[0]))


def test_c_host_matches_fmpy_to_the_last_digit(shim_fmus, host, tmp_path):
    plain, shimmed = shim_fmus
    unzipped, guid, variables = unzip(shimmed, tmp_path / "u")
    proc = run_host(host, unzipped, guid, variables)
    assert proc.returncode == 0, proc.stderr
    assert "Error" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == N_STEPS + 1
    assert lines == fmpy_lines(plain, tmp_path / "ref")
    assert all(ln.split()[-1] == "0" for ln in lines[1:])  # host_marker: not this interpreter


def test_c_host_ignores_foreign_python_environment(shim_fmus, host, tmp_path):
    """The shim's interpreter is isolated: a host's PYTHONHOME/PYTHONPATH cannot break it."""
    unzipped, guid, variables = unzip(shim_fmus[1], tmp_path / "u")
    env = {**clean_env(), "PYTHONHOME": "/nonexistent", "PYTHONPATH": "/nonexistent/site-packages"}
    proc = run_host(host, unzipped, guid, variables, n=5, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == fmpy_lines(shim_fmus[0], tmp_path / "ref", n=5)


def test_c_host_without_dlclose_exits_cleanly(shim_fmus, tmp_path):
    """Unloading left to exit(): nothing is released twice."""
    exe = compile_c_host("fmi2_host", tmp_path / "fmi2_host_nodlclose", "-DFMI2_HOST_NO_DLCLOSE")
    unzipped, guid, variables = unzip(shim_fmus[1], tmp_path / "u")
    for _ in range(3):
        proc = run_host(exe, unzipped, guid, variables, n=3)
        assert proc.returncode == 0, proc.stderr
        assert proc.stderr.rstrip().endswith("fmi2_host: done")


def test_fallback_without_python_h_matches(shim_fmus, host, tmp_path):
    """-DSHIM_NO_PYTHON_H (build machine without Python headers) gives the same numbers."""
    unzipped, guid, variables = unzip(shim_fmus[1], tmp_path / "u")
    compile_shim(unzipped / "binaries" / "linux64" / f"{MID}.so", MID, guid, bundle.cached_bundle()[1],
                 cc="gcc", extra_args=("-DSHIM_NO_PYTHON_H",))
    proc = run_host(host, unzipped, guid, variables, n=5)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == fmpy_lines(shim_fmus[0], tmp_path / "ref", n=5)


def _maps_libpython() -> list[str]:
    with open("/proc/self/maps") as f:
        return sorted({ln.split()[-1] for ln in f if "libpython" in ln})


def test_fmpy_in_process_uses_this_interpreter(shim_fmus, tmp_path):
    plain, shimmed = shim_fmus
    path_before, libs_before = list(sys.path), _maps_libpython()
    sys._puma_native_marker = 1234.5
    try:
        lines = fmpy_lines(shimmed, tmp_path / "s", n=5)
    finally:
        del sys._puma_native_marker
    assert all(ln.split()[-1] == "1234.5" for ln in lines[1:])  # same `sys` module as this process
    # host configuration untouched (build site dir already there); resources/ prepended, as pythonfmu does
    assert sys.path == [str(tmp_path / "s" / "resources")] + path_before
    assert _maps_libpython() == libs_before  # no second libpython mapped
    strip = [" ".join(ln.split()[:-1]) for ln in lines]
    assert strip == [" ".join(ln.split()[:-1]) for ln in fmpy_lines(plain, tmp_path / "p", n=5)]


def _set_step_reset_trace(fmu: Path, dest: Path) -> list[float]:
    from fmpy.fmi2 import FMU2Slave

    unzipped, guid, v = unzip(fmu, dest)
    slave = FMU2Slave(guid=guid, unzipDirectory=str(unzipped), modelIdentifier=MID, instanceName="i")
    slave.instantiate()
    trace = []
    try:
        for u in (2.0, -0.25):
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.setReal([v["u"][0]], [u])
            slave.exitInitializationMode()
            for k in range(3):
                slave.doStep(k * H, H)
                trace += slave.getReal([v["x"][0], v["y"][0]]) + [float(slave.getInteger([v["n"][0]])[0])]
            slave.terminate()
            slave.reset()
    finally:
        close_slave(slave, terminate=False)
    return trace


def test_set_and_reset_as_pythonfmu(shim_fmus, tmp_path):
    assert _set_step_reset_trace(shim_fmus[1], tmp_path / "s") == _set_step_reset_trace(shim_fmus[0], tmp_path / "p")


def test_libcosimpy_runs_shimmed_fmu(shim_fmus, tmp_path):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    plain, shimmed = shim_fmus
    ref = fmpy_lines(plain, tmp_path / "ref", n=5)[-1].split()
    sys._puma_native_marker = 42.0
    try:
        execution = CosimExecution.from_step_size(step_size=int(H * 1e9))
        index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(shimmed), instance_name="integrator"))
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        assert execution.step(5)
        x, y, marker = observer.last_real_values(index, [0 + 1, 2, 4])
        (n,) = observer.last_integer_values(index, [3])
    finally:
        del sys._puma_native_marker
    assert n == 5 and marker == 42.0
    assert x == pytest.approx(float(ref[1]), rel=1e-12) and y == pytest.approx(float(ref[2]), rel=1e-12)


def test_c_host_without_any_python_matches_fmpy(shim_fmus, host, tmp_path):
    """Every Python installation hidden: the FMU's own Python computes the same bits."""
    if not can_hide_python():
        pytest.skip("hiding the Python installations needs root and unshare (a mount namespace)")
    plain, shimmed = shim_fmus
    unzipped, guid, variables = unzip(shimmed, tmp_path / "u")
    hidden = subprocess.run(without_python(["sh", "-c", f"test -e {sys.base_prefix}/bin || echo hidden"]),
                            capture_output=True, text=True)
    assert hidden.stdout.strip() == "hidden"
    proc = run_host(host, unzipped, guid, variables, hide_python=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == fmpy_lines(plain, tmp_path / "ref")


def test_child_process_from_a_read_only_folder_without_mode_bits(shim_fmus, host, tmp_path):
    """Unzipped without mode bits, on a read-only mount: the child runs through the loader."""
    if not can_hide_python():
        pytest.skip("a read-only mount needs root and unshare (a mount namespace)")
    unzipped, guid, variables = unzip(shim_fmus[1], tmp_path / "u")
    child = unzipped / "binaries" / "linux64" / f"{MID}-slave"
    child.chmod(0o644)
    argv = [str(host), str(unzipped), MID, guid, repr(H), "5", *(f"{n}={variables[n][0]}" for n in ("x", "y"))]
    script = f"mount --bind -o ro '{unzipped}' '{unzipped}' && exec \"$@\""
    proc = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", script, "sh", *argv],
                          capture_output=True, text=True, env={**clean_env(), "PUMA_COSIM_FMU_PROCESS": "child"},
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert child.stat().st_mode & 0o777 == 0o644            # not made executable: it could not be
    reference = [" ".join(ln.split()[:3]) for ln in fmpy_lines(shim_fmus[0], tmp_path / "ref", n=5)]
    assert proc.stdout.splitlines()[1:] == reference[1:]


def test_missing_bundled_python_is_reported(shim_fmus, host, tmp_path):
    unzipped, guid, variables = unzip(shim_fmus[1], tmp_path / "u")
    libpython = unzipped / bundle.FOLDER / "lib" / bundle.cached_bundle()[1]["libpython"]
    libpython.unlink()
    proc = run_host(host, unzipped, guid, variables, n=1)
    assert proc.returncode == 3  # fmi2Instantiate returned NULL
    assert "[Error][logStatusError] instance: cannot load the bundled libpython" in proc.stderr
    assert str(libpython) in proc.stderr and f"carries Python {bundle.VERSION}" in proc.stderr


def test_slave_outside_the_stdlib_is_reported_in_a_c_host(host, tmp_path):
    """A slave that imports numpy: the FMU carries the stdlib only; the host is told."""
    from pythonfmu.builder import FmuBuilder

    fmu = FmuBuilder.build_FMU(HERE / "native_fmus" / "numpy_user.py", dest=tmp_path)
    install_shim(fmu, cc="gcc")
    unzipped, guid, variables = unzip(fmu, tmp_path / "u")
    proc = run_host(host, unzipped, guid, variables, n=1, names=["x"], mid="NumpyUser")
    assert proc.returncode == 3
    assert "could not be made" in proc.stderr and "No module named 'numpy'" in proc.stderr


def test_missing_runtime_is_reported(shim_fmus, host, tmp_path):
    unzipped, guid, variables = unzip(shim_fmus[1], tmp_path / "u")
    (unzipped / "resources" / f"{runtime_module()}.py").unlink()
    proc = run_host(host, unzipped, guid, variables, n=1)
    assert proc.returncode == 3
    assert "[Error][logStatusError]" in proc.stderr and "could not be made" in proc.stderr
    assert f"No module named '{runtime_module()}'" in proc.stderr


def test_no_compiler_is_a_clear_error(shim_fmus, tmp_path):
    fmu = tmp_path / shim_fmus[0].name
    shutil.copy2(shim_fmus[0], fmu)
    before = fmu.read_bytes()
    with pytest.raises(RuntimeError, match="no C compiler 'no-such-cc'"):   # a BuildError
        install_shim(fmu, cc="no-such-cc")
    assert fmu.read_bytes() == before


def test_unknown_python_variant_is_refused(shim_fmus, tmp_path):
    fmu = tmp_path / shim_fmus[0].name
    shutil.copy2(shim_fmus[0], fmu)
    with pytest.raises(BuildError, match="python='all': one of stdlib, traced"):
        install_shim(fmu, cc="gcc", python="all")
