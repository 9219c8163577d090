"""Make pythonfmu-built FMUs loadable by non-Python hosts on Linux.

``install_shim(fmu)`` compiles ``cosim/native/fmu_shim.c`` with the machine's C
compiler and rewrites the FMU in place: pythonfmu's ``binaries/linux64/<id>.so``
becomes ``binaries/linux64/<id>_pythonfmu.so`` and the shim takes its name. The
shim loads the libpython this interpreter uses, sets up the module search path
of this environment, enforces the FMI 2.0 calling sequence per instance (wrong
calls: fmi2Error with a message; nothing after fmi2Fatal reaches pythonfmu) and
forwards the FMI 2.0 calls (see docs/native-hosts.md).
Every other member of the FMU (modelDescription.xml, resources, win64 binary)
keeps its content; ``resources/native_shim.json`` is added for inspection only.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

SHIM_SOURCE = Path(__file__).parent / "native" / "fmu_shim.c"
REAL_SUFFIX = "_pythonfmu"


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
    raise RuntimeError(
        f"no shared libpython{ver} found for {sys.executable} (looked in {[d for d in dirs if d]}); "
        "a native host needs Python built with --enable-shared or a libpython package")


def build_facts() -> dict:
    """What the shim must know about the Python this FMU is built with."""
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


def _c_string(s: str) -> str:
    """A C string literal (octal escapes for anything not plain printable ASCII)."""
    return '"' + "".join(chr(b) if 32 <= b < 127 and chr(b) not in '"\\?' else f"\\{b:03o}"
                         for b in s.encode()) + '"'


def compile_shim(out: Path, model_identifier: str, facts: dict, cc: str = "cc",
                 extra_args: tuple[str, ...] = (), guid: str | None = None,
                 fast_module: str | None = None) -> Path:
    """Compile the shim for ``model_identifier`` with ``facts`` (see build_facts) into ``out``.

    With ``guid``, fmi2Instantiate refuses any other GUID (as the FMI standard intends).
    With ``fast_module`` (the FMU's vendored ``slave_support``, see :func:`fast_module_of`),
    the shim serves fmi2GetReal, fmi2SetReal and fmi2DoStep of the initialized slave
    itself instead of through pythonfmu (docs/native-hosts.md).
    """
    compiler = shutil.which(cc)
    if compiler is None:
        raise RuntimeError(f"no C compiler {cc!r} found on PATH: the native FMU shim is compiled at build "
                           "time (install gcc, e.g. 'apt-get install gcc', or pass cc=...)")
    defines = {
        "SHIM_REAL_BINARY": f"{model_identifier}{REAL_SUFFIX}.so",
        "SHIM_MODEL_ID": model_identifier,
        "SHIM_LIBPYTHON": facts["libpython"],
        "SHIM_PY_VERSION": facts["python_version"],
        "SHIM_PY_HOME": facts["home"],
        "SHIM_PY_EXECUTABLE": facts["executable"],
        "SHIM_BUILD_PREFIX": facts["build_prefix"],
        "SHIM_PY_STDLIB": os.pathsep.join(facts["stdlib"]),
        "SHIM_PY_SITE_DIRS": repr(list(facts["site_dirs"])),
    }
    if guid is not None:
        defines["SHIM_GUID"] = guid
    if fast_module is not None:
        defines["SHIM_FAST_MODULE"] = fast_module
    args = [compiler, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-o", str(out), str(SHIM_SOURCE)]
    args[1:1] = [f"-D{k}={_c_string(v)}" for k, v in defines.items()]
    include = sysconfig.get_paths()["include"]
    if os.path.isfile(os.path.join(include, "Python.h")):
        args[1:1] = ["-I", include]
    else:  # no headers: PYTHONHOME-based fallback (see docs/native-hosts.md)
        args[1:1] = ["-DSHIM_NO_PYTHON_H"]
    args += [*extra_args, "-ldl", "-lpthread", "-lm"]
    proc = subprocess.run(args, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"compiling the FMU shim failed ({' '.join(args)}):\n{proc.stderr}")
    return out


def _model_identity(zf: zipfile.ZipFile) -> tuple[str, str]:
    """(modelIdentifier, guid) of the FMU's model description."""
    root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    cs = root.find("CoSimulation")
    if cs is None:
        raise ValueError("the FMU has no CoSimulation element")
    return cs.get("modelIdentifier"), root.get("guid")


def fast_module_of(names: list[str]) -> str | None:
    """``<package>.slave_support`` if the FMU (file ``names``) ships exactly one vendored
    ``resources/<package>/slave_support.py`` (cosim.building.builder), else None."""
    found = [n.split("/")[1] for n in names
             if re.fullmatch(r"resources/pumacosim_\w+/slave_support\.py", n)]
    return f"{found[0]}.slave_support" if len(found) == 1 else None


def install_shim(fmu_path, cc: str = "cc", serve: bool = True) -> None:
    """Rewrite the FMU at ``fmu_path`` in place so its linux64 binary loads in any host.

    With ``serve`` (and a vendored ``slave_support``), the shim serves the stepping calls
    itself (:func:`compile_shim`); ``serve=False`` forwards every call to pythonfmu.
    Idempotent: on an FMU that already has the shim, only the shim is rebuilt.
    """
    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as zin:
        mid, guid = _model_identity(zin)
        names = zin.namelist()
        binary = f"binaries/linux64/{mid}.so"
        real = f"binaries/linux64/{mid}{REAL_SUFFIX}.so"
        if binary not in names:
            raise ValueError(f"{fmu_path}: no {binary} in the FMU")
        shimmed = real in names
        facts = build_facts()
        out = fmu_path.with_name(fmu_path.name + ".shim-tmp")  # same directory: atomic replace
        with tempfile.TemporaryDirectory(prefix="fmu_shim_") as tmp:
            shim = compile_shim(Path(tmp) / f"{mid}.so", mid, facts, cc=cc, guid=guid,
                                fast_module=fast_module_of(names) if serve else None)
            try:
                _rewrite(zin, out, binary, real, shimmed, shim, facts)
            except BaseException:
                out.unlink(missing_ok=True)
                raise
    os.replace(out, fmu_path)


def _rewrite(zin: zipfile.ZipFile, out: Path, binary: str, real: str, shimmed: bool, shim: Path,
             facts: dict) -> None:
    """Copy ``zin`` to ``out`` with pythonfmu's binary renamed and the shim added."""
    with zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            if info.filename in (binary, "resources/native_shim.json"):
                if shimmed or info.filename != binary:
                    continue  # old shim / old facts: replaced below
                info = _renamed(info, real)
                zout.writestr(info, zin.read(binary))
            else:
                zout.writestr(info, zin.read(info.filename))
        zout.write(shim, binary, compress_type=zipfile.ZIP_DEFLATED)
        zout.writestr("resources/native_shim.json", json.dumps(facts, indent=1) + "\n",
                      compress_type=zipfile.ZIP_DEFLATED)


def _renamed(info: zipfile.ZipInfo, name: str) -> zipfile.ZipInfo:
    new = zipfile.ZipInfo(name, date_time=info.date_time)
    new.compress_type, new.external_attr, new.create_system = (
        info.compress_type, info.external_attr, info.create_system)
    return new
