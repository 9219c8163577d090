"""The project's native FMI layer for pythonfmu-built FMUs on Linux: loadable by any host.

``install_shim(fmu)`` compiles ``cosim/building/native/*.c`` with the machine's C compiler
and rewrites the FMU in place: the compiled layer becomes ``binaries/linux64/<id>.so``
(pythonfmu's own binary for Linux is left out: the layer replaces it), and
``resources/pumacosim_runtime_<digest>.py`` (``cosim/building/runtime.py``) is added.
The layer loads the libpython this interpreter uses where the host has no Python, sets
up the module search path of this environment, enforces the FMI 2.0 calling rules per
instance (``puma_cosim.master.fmi_rules``) and calls the Python slave (docs/native-hosts.md).
Every other member of the FMU (modelDescription.xml, resources, the win64 binary) keeps
its content; ``resources/native_shim.json`` is added for inspection only.

What the layer must know is written into two headers at build time: ``fmi_rules.h``
(the calling rules) and ``shim_config.h`` (the FMU's identity, the Python it was built
with, the runtime module's name).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from puma_cosim.errors import CosimError
from puma_cosim.files import temporary
from puma_cosim.master import fmi_rules

NATIVE = Path(__file__).parent / "native"
FMI2_HEADERS = NATIVE / "fmi2"    # the standard FMI 2.0 headers (Modelica Association, BSD)
SOURCES = sorted(NATIVE.glob("*.c"))
RUNTIME = Path(__file__).with_name("runtime.py")
CFLAGS = ("-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-std=gnu11")


class BuildError(CosimError, RuntimeError):
    """An FMU or its native layer cannot be built here (no compiler, a failed compile)."""


def _find_libpython() -> str:
    """Absolute path of the shared libpython of the running interpreter."""
    cfg = sysconfig.get_config_var
    ver = f"{sys.version_info.major}.{sys.version_info.minor}"
    names = [cfg("INSTSONAME"), cfg("LDLIBRARY"), f"libpython{ver}{getattr(sys, 'abiflags', '')}.so.1.0",
             f"libpython{ver}.so"]
    dirs = [cfg("LIBDIR"), os.path.join(cfg("LIBDIR") or "", cfg("MULTIARCH") or ""), cfg("LIBPL"),
            os.path.join(sys.base_prefix, "lib")]
    for d in filter(None, dirs):
        for n in filter(None, names):
            p = os.path.join(d, n)
            if n.endswith((".so", ".so.1.0")) and os.path.isfile(p):
                return os.path.abspath(p)
    raise BuildError(
        f"no shared libpython{ver} found for {sys.executable} (looked in {[d for d in dirs if d]}); "
        "a native host needs Python built with --enable-shared or a libpython package")


def build_facts() -> dict:
    """What the layer must know about the Python this FMU is built with."""
    bases = tuple(os.path.abspath(p) for p in {sys.base_prefix, sys.base_exec_prefix})
    site_dirs = [d for d in site.getsitepackages() if os.path.isdir(d)]
    if site.ENABLE_USER_SITE and os.path.isdir(site.getusersitepackages()):
        site_dirs.append(site.getusersitepackages())
    stdlib = [p for p in sys.path if p and os.path.abspath(p).startswith(bases)
              and os.path.basename(p) not in ("site-packages", "dist-packages") and p not in site_dirs]
    if not stdlib:
        stdlib = [sysconfig.get_path("stdlib"), os.path.join(sysconfig.get_path("stdlib"), "lib-dynload")]
    return {
        "libpython": _find_libpython(),
        "python_version": f"{sys.version_info.major}.{sys.version_info.minor}",
        "home": sys.base_prefix,
        "executable": sys.executable,
        "build_prefix": sys.prefix,
        "stdlib": stdlib,
        "site_dirs": site_dirs,
    }


def runtime_module() -> str:
    """``pumacosim_runtime_<digest>``: the runtime's module name inside an FMU (its digest
    is the source's: two FMUs with the same runtime share the module, others cannot clash)."""
    return f"pumacosim_runtime_{hashlib.sha256(RUNTIME.read_bytes()).hexdigest()[:12]}"


def _c_string(s: str) -> str:
    """A C string literal (octal escapes for anything not plain printable ASCII)."""
    return '"' + "".join(chr(b) if 32 <= b < 127 and chr(b) not in '"\\?' else f"\\{b:03o}"
                         for b in s.encode()) + '"'


def config_header(model_identifier: str, guid: str, facts: dict) -> str:
    """``shim_config.h``: the FMU's identity, the build's Python, the runtime module."""
    values = {
        "SHIM_MODEL_ID": model_identifier,
        "SHIM_GUID": guid,
        "SHIM_RUNTIME_MODULE": runtime_module(),
        "SHIM_LIBPYTHON": facts["libpython"],
        "SHIM_PY_VERSION": facts["python_version"],
        "SHIM_PY_HOME": facts["home"],
        "SHIM_PY_EXECUTABLE": facts["executable"],
        "SHIM_BUILD_PREFIX": facts["build_prefix"],
        "SHIM_PY_STDLIB": os.pathsep.join(facts["stdlib"]),
        "SHIM_PY_SITE_DIRS": repr(list(facts["site_dirs"])),
    }
    lines = ["/* shim_config.h -- written by puma_cosim.building.shim.config_header(); do not edit. */",
             "#ifndef SHIM_CONFIG_H", "#define SHIM_CONFIG_H"]
    lines += [f"#define {k} {_c_string(v)}" for k, v in values.items()]
    return "\n".join(lines + ["#endif", ""])


def compile_shim(out: Path, model_identifier: str, guid: str, facts: dict, cc: str = "cc",
                 extra_args: tuple[str, ...] = ()) -> Path:
    """Compile the layer for ``model_identifier`` (``guid``: the only one fmi2Instantiate
    accepts) with ``facts`` (:func:`build_facts`) into ``out``."""
    compiler = shutil.which(cc)
    if compiler is None:
        raise BuildError(f"no C compiler {cc!r} found on PATH: the native FMU layer is compiled at "
                         "build time (install gcc, e.g. 'apt-get install gcc', or pass cc=...)")
    with temporary("pumacosim-shim-headers") as gen:
        Path(gen, "fmi_rules.h").write_text(fmi_rules.c_header())
        Path(gen, "shim_config.h").write_text(config_header(model_identifier, guid, facts))
        args = [compiler, *CFLAGS, "-I", gen, "-I", str(NATIVE), "-I", str(FMI2_HEADERS),
                "-o", str(out), *map(str, SOURCES)]
        include = sysconfig.get_paths()["include"]
        if os.path.isfile(os.path.join(include, "Python.h")):
            args[1:1] = ["-I", include]
        else:  # no headers: PYTHONHOME-based fallback (see docs/native-hosts.md)
            args[1:1] = ["-DSHIM_NO_PYTHON_H"]
        args += [*extra_args, "-ldl", "-lpthread", "-lm"]
        proc = subprocess.run(args, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling the FMU layer failed ({' '.join(args)}):\n{proc.stderr}")
    return out


def _model_identity(zf: zipfile.ZipFile) -> tuple[str, str]:
    """(modelIdentifier, guid) of the FMU's model description."""
    root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    cs = root.find("CoSimulation")
    if cs is None:
        raise ValueError("the FMU has no CoSimulation element")
    return cs.get("modelIdentifier"), root.get("guid")


def install_shim(fmu_path, cc: str = "cc") -> None:
    """Rewrite the FMU at ``fmu_path`` in place so its linux64 binary loads in any host
    (module docstring). Idempotent: on an FMU that already has the layer, it is rebuilt."""
    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as zin:
        mid, guid = _model_identity(zin)
        binary = f"binaries/linux64/{mid}.so"
        if binary not in zin.namelist():
            raise ValueError(f"{fmu_path}: no {binary} in the FMU")
        facts = build_facts()
        out = fmu_path.with_name(fmu_path.name + ".shim-tmp")  # same directory: atomic replace
        with temporary("pumacosim-shim") as tmp:
            shim = compile_shim(Path(tmp) / f"{mid}.so", mid, guid, facts, cc=cc)
            try:
                _rewrite(zin, out, binary, shim, facts)
            except BaseException:
                out.unlink(missing_ok=True)
                raise
    os.replace(out, fmu_path)


def _rewrite(zin: zipfile.ZipFile, out: Path, binary: str, shim: Path, facts: dict) -> None:
    """Copy ``zin`` to ``out`` with the layer as ``binary`` and the runtime in resources."""
    runtime = f"resources/{runtime_module()}.py"
    ours = (binary, runtime, "resources/native_shim.json")
    with zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            name = info.filename
            if name in ours or (name.startswith("resources/pumacosim_runtime_")
                                and name.endswith(".py")) or name.endswith("_pythonfmu.so"):
                continue        # replaced below (or pythonfmu's old binary, no longer used)
            zout.writestr(info, zin.read(name))
        zout.write(shim, binary, compress_type=zipfile.ZIP_DEFLATED)
        zout.write(RUNTIME, runtime, compress_type=zipfile.ZIP_DEFLATED)
        zout.writestr("resources/native_shim.json", json.dumps(facts, indent=1) + "\n",
                      compress_type=zipfile.ZIP_DEFLATED)
