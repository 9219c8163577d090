"""The native FMI layer built with AddressSanitizer and UBSan (``install_shim(fmu,
sanitize=True)``), driven by the C hosts built with them too (so libasan comes first in
the process), in-process and with the slave in a child (``<id>-slave`` is sanitized as
well): no sanitizer report.

* ``tests/c_host/fmi2_host.c`` prints what fmpy computes (test_hosts.py's comparison);
* ``tests/c_host/fmi2_calls.c`` answers test_hosts.py's wrong calls (``DISCIPLINE``) with
  the same statuses, and runs test_memcheck.py's normal use and misuse: the misuse of a
  freed component must be refused without touching freed memory (no heap-use-after-free).

Building a sanitized copy (install_shim: compiling the layer and its child, rewriting
the FMU with its carried Python) takes about 8 s per FMU on 2 shared cores; each host run
takes well under a second. So two FMUs are built, the plant and the fuzzy controller
(the largest slaves; Integer and Boolean variables): about 25 s for the module.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from c_host import compile_c_host
from test_hosts import DISCIPLINE, RAMPS, SETTINGS, fmpy_lines, run_c_host, run_calls, unzip
from test_memcheck import check_misuse, check_normal, misuse_calls, normal_calls

from puma_cosim.building.shim import install_shim

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("gcc") is None,
                                reason="linux64 layer; needs gcc")

MODELS = ("PumaPlant", "FuzzyController")
SANITIZE = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g")
OPTIONS = {"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0:halt_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
REPORT = re.compile(r"(ERROR|WARNING): AddressSanitizer|runtime error:|SUMMARY: \w+Sanitizer|"
                    r"ERROR: LeakSanitizer|ASan runtime does not come first")


@pytest.fixture(scope="module")
def sanitized_fmus(project_fmus, tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("sanitized_fmus")
    fmus = {}
    for model in MODELS:
        fmus[model] = dest / project_fmus[model].name
        shutil.copy2(project_fmus[model], fmus[model])
        install_shim(fmus[model], cc="gcc", sanitize=True)
    return fmus


@pytest.fixture(scope="module")
def hosts(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("sanitized_hosts")
    return {name: compile_c_host(name, folder / name, *SANITIZE) for name in ("fmi2_host", "fmi2_calls")}


@pytest.fixture(params=["in-process", "child"])
def place(request, monkeypatch) -> str:
    """Where the slave runs; the sanitizers' options in the hosts' environment (clean_env)."""
    for name, value in OPTIONS.items():
        monkeypatch.setenv(name, value)
    monkeypatch.setenv("PUMA_COSIM_FMU_PROCESS", request.param)
    return request.param


def no_report(proc) -> None:
    """Fails with the first sanitizer report on the host's stderr (its child's included),
    up to its SUMMARY line."""
    found = REPORT.search(proc.stderr)
    if found:
        start = proc.stderr.rfind("\n=====", 0, found.start()) + 1
        end = proc.stderr.find("\n", proc.stderr.find("SUMMARY:", found.start()) + 1)
        report = proc.stderr[start:end if end > 0 else None]
        pytest.fail(f"sanitizer report (exit {proc.returncode}):\n{report[:6000]}", pytrace=False)


def test_sanitized_layer_is_sanitized(sanitized_fmus, tmp_path):
    """The FMU's layer and its child are linked with libasan and libubsan (not lowered to
    the glibc floor)."""
    unzipped, md, _ = unzip(sanitized_fmus["PumaPlant"], tmp_path / "u")
    for name in ("PumaPlant.so", "PumaPlant-slave"):
        needed = subprocess.run(["readelf", "-d", str(unzipped / "binaries" / "linux64" / name)],
                                capture_output=True, text=True, check=True).stdout
        assert "libasan.so" in needed and "libubsan.so" in needed, (name, needed)


@pytest.mark.parametrize("model", MODELS)
def test_c_host_prints_what_fmpy_computes(project_fmus, sanitized_fmus, hosts, tmp_path, model, place):
    import fmpy

    md = fmpy.read_model_description(str(project_fmus[model]))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    proc = run_c_host(hosts["fmi2_host"], sanitized_fmus[model], tmp_path / "c", SETTINGS[model], outputs,
                      RAMPS[model])
    no_report(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "[Error]" not in proc.stderr and "[Warning]" not in proc.stderr, proc.stderr[-3000:]
    assert proc.stdout.splitlines() == fmpy_lines(project_fmus[model], tmp_path / "py", SETTINGS[model],
                                                  RAMPS[model], outputs)


@pytest.mark.parametrize("model", MODELS)
def test_wrong_calls_are_refused(sanitized_fmus, hosts, tmp_path, model, place):
    unzipped, md, _ = unzip(sanitized_fmus[model], tmp_path / "u")
    out = next(v for v in md.modelVariables if v.causality == "output").valueReference
    settable = next(v for v in md.modelVariables if v.causality in ("input", "parameter")
                    and v.type == "Real").valueReference
    calls = [c.format(vr=out, vr_in=settable) for c, _, _ in DISCIPLINE]
    proc, results, _ = run_calls(hosts["fmi2_calls"], unzipped, md, calls)
    no_report(proc)
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-3000:])
    assert [(c, s.split()[0]) for c, s, _ in results[1:]] == [(c, s) for c, (_, s, _) in zip(calls, DISCIPLINE)]


@pytest.mark.parametrize("model", MODELS)
def test_normal_use(sanitized_fmus, hosts, tmp_path, model, place):
    unzipped, md, _ = unzip(sanitized_fmus[model], tmp_path / "u")
    proc, results, _ = run_calls(hosts["fmi2_calls"], unzipped, md, normal_calls(md, model))
    no_report(proc)
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-3000:])
    check_normal(proc, results, md)


@pytest.mark.parametrize("model", MODELS)
def test_misuse_touches_no_freed_memory(sanitized_fmus, hosts, tmp_path, model, place):
    unzipped, md, _ = unzip(sanitized_fmus[model], tmp_path / "u")
    proc, results, _ = run_calls(hosts["fmi2_calls"], unzipped, md, misuse_calls())
    no_report(proc)
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-3000:])
    check_misuse(proc, results)
