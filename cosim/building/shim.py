"""The project's native FMI layer for pythonfmu-built FMUs on Linux: loadable by any host.

``install_shim(fmu)`` compiles ``cosim/building/native/*.c`` with the machine's C compiler
and rewrites the FMU in place: the compiled layer becomes ``binaries/linux64/<id>.so``
(pythonfmu's own binary for Linux is left out: the layer replaces it), its child
process ``binaries/linux64/<id>-slave``, the Python the FMU carries
``binaries/linux64/python/`` (:mod:`puma_cosim.building.bundle`), and
``resources/pumacosim_runtime_<digest>.py`` (``cosim/building/runtime.py``) is added.
The layer runs the slave in the host's Python where it is the FMU's version, else in
the bundled one (in this process, or in a child where the host runs another Python),
enforces the FMI 2.0 calling rules per instance (``puma_cosim.master.fmi_rules``) and
calls the Python slave (docs/native-hosts.md). Every other member of the FMU
(modelDescription.xml, resources, the win64 binary) keeps its content;
``resources/native_shim.json`` is added for inspection only.

``install_shim(fmu, fmi_version=3)`` makes the FMU an FMI 3.0 Co-Simulation FMU
instead: the same slave behind the layer's FMI 3.0 functions (``fmi3_api.c``), its
model description converted (:mod:`puma_cosim.building.fmi3_description`), everything
binary in ``binaries/x86_64-linux/`` (the FMI 3.0 platform tuple) and no other
platform's binary (pythonfmu's win64 one is FMI 2.0).

What the layer must know is written into two headers at build time: ``fmi_rules.h``
(the calling rules) and ``shim_config.h`` (the FMU's identity, the bundled Python, the
runtime module's name).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from puma_cosim.building import BuildError, bundle, glibc_floor
from puma_cosim.building.fmi3_description import fmi3_model_description
from puma_cosim.files import temporary
from puma_cosim.master import fmi_rules, fmu_process

NATIVE = Path(__file__).parent / "native"
FMI2_HEADERS = NATIVE / "fmi2"    # the standard FMI 2.0 headers (Modelica Association, BSD)
FMI3_HEADERS = NATIVE / "fmi3"    # the standard FMI 3.0 headers, v3.0.2 (Modelica Association, BSD)
COMMON = [NATIVE / f for f in ("python_api.c", "interpreter.c", "slave.c", "channel.c", "wire.c",
                                "messages.c")]
LAYER = [*COMMON, *(NATIVE / f for f in ("child_client.c", "child_spawn.c", "registry.c",
                                         "instance.c", "states.c", "calls.c"))]
SHIM_SOURCES = [*LAYER, NATIVE / "fmi2_api.c"]
SHIM3_SOURCES = [*LAYER, NATIVE / "fmi3_api.c"]
CHILD_SOURCES = [*COMMON, NATIVE / "child_main.c"]
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
"""The folder of this platform's binaries in an FMI 2.0 and an FMI 3.0 FMU."""
RUNTIME = Path(__file__).with_name("runtime.py")
CFLAGS = ("-fPIC", "-O2", "-fvisibility=hidden", "-std=gnu11")
# Named as files: since glibc 2.34 -ldl and -lpthread find empty archives, and an older
# glibc needs the libraries themselves (docs/native-hosts.md, the glibc floor).
GLIBC_PARTS = ("-Wl,--no-as-needed", "-l:libdl.so.2", "-l:libpthread.so.0", "-Wl,--as-needed")


def runtime_module() -> str:
    """``pumacosim_runtime_<digest>``: the runtime's module name inside an FMU (its digest
    is the source's: two FMUs with the same runtime share the module, others cannot clash)."""
    return f"pumacosim_runtime_{hashlib.sha256(RUNTIME.read_bytes()).hexdigest()[:12]}"


def _c_string(s: str) -> str:
    """A C string literal (octal escapes for anything not plain printable ASCII)."""
    return '"' + "".join(chr(b) if 32 <= b < 127 and chr(b) not in '"\\?' else f"\\{b:03o}"
                         for b in s.encode()) + '"'


def config_header(model_identifier: str, guid: str, bundle: dict, time_vr: int | None = None) -> str:
    """``shim_config.h``: the FMU's identity, the bundled Python (``bundle``: the facts of
    :func:`puma_cosim.building.bundle.make_bundle`), the runtime module, the rule of
    ``$PUMA_COSIM_FMU_PROCESS`` (:mod:`puma_cosim.master.fmu_process`); for FMI 3.0 the
    value reference of ``time``."""
    values = {
        "SHIM_MODEL_ID": model_identifier,
        "SHIM_GUID": guid,
        "SHIM_RUNTIME_MODULE": runtime_module(),
        "SHIM_PY_VERSION": bundle["python_version"],
        "SHIM_LIBPYTHON": bundle["libpython"],
        "SHIM_PY_ZIP": bundle["zip"],
        "SHIM_PY_DYNLOAD": bundle["dynload"],
        "SHIM_PRELOAD": ":".join(bundle["preload"]),
        "SHIM_GLIBC_COMPAT": bundle["compat"],
        "SHIM_GLIBC_FLOOR": bundle["glibc_floor"],
        **fmu_process.c_defines(),
        **({} if time_vr is None else {"SHIM_TIME_VR": f"{time_vr}u"}),
    }
    lines = ["/* shim_config.h -- written by puma_cosim.building.shim.config_header(); do not edit. */",
             "#ifndef SHIM_CONFIG_H", "#define SHIM_CONFIG_H"]
    lines += [f"#define {k} {v if isinstance(v, int) or k == 'SHIM_TIME_VR' else _c_string(v)}"
              for k, v in values.items()]
    return "\n".join(lines + ["#endif", ""])


def compile_shim(out: Path, model_identifier: str, guid: str, bundle: dict, cc: str = "cc",
                 extra_args: tuple[str, ...] = (), sanitize: bool = False, fmi_version: int = 2,
                 time_vr: int | None = None) -> tuple[Path, Path]:
    """Compile the layer for ``model_identifier`` (``guid``: the only GUID or
    instantiationToken it accepts) into ``out`` and its child process beside it
    (``<id>-slave``), both lowered to the glibc floor; ``bundle``: the facts of the Python
    the FMU carries. ``fmi_version`` 3: the FMI 3.0 functions (``time_vr``: the value
    reference of ``time``) instead of FMI 2.0's; the child is the same.
    ``sanitize``: for tests only, both built with AddressSanitizer and UBSan and not
    lowered (a host must have libasan first: be built with ``-fsanitize=address``)."""
    compiler = shutil.which(cc)
    if compiler is None:
        raise BuildError(f"no C compiler {cc!r} found on PATH: the native FMU layer is compiled at "
                         "build time (install gcc, e.g. 'apt-get install gcc', or pass cc=...)")
    child = out.with_name(f"{model_identifier}-slave")
    with temporary("pumacosim-shim-headers") as gen:
        Path(gen, "fmi_rules.h").write_text(fmi_rules.c_header())
        Path(gen, "shim_config.h").write_text(config_header(model_identifier, guid, bundle,
                                                             time_vr if fmi_version == 3 else None))
        include = sysconfig.get_paths()["include"]
        python_h = (["-I", include] if os.path.isfile(os.path.join(include, "Python.h"))
                    else ["-DSHIM_NO_PYTHON_H"])     # no headers: the PYTHONHOME-based fallback
        layer = SHIM3_SOURCES if fmi_version == 3 else SHIM_SOURCES
        for target, kind, sources in ((out, "-shared", layer), (child, "-pie", CHILD_SOURCES)):
            sanitizers = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g") if sanitize else ()
            args = [compiler, kind, *CFLAGS, *sanitizers, *python_h, "-I", gen, "-I", str(NATIVE), "-I",
                    str(FMI2_HEADERS), "-I", str(FMI3_HEADERS), "-o", str(target), *map(str, sources),
                    *extra_args, *GLIBC_PARTS, "-lm"]
            proc = subprocess.run(args, capture_output=True, text=True)
            if proc.returncode != 0:
                raise BuildError(f"compiling the FMU layer failed ({' '.join(map(str, args))}):\n{proc.stderr}")
            if not sanitize:    # libasan's symbol versions are not the floor's: tests only
                glibc_floor.lower_glibc(target)
    return out, child


def _model_identity(zf: zipfile.ZipFile) -> tuple[str, str]:
    """(modelIdentifier, guid) of the FMU's model description."""
    root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    cs = root.find("CoSimulation")
    if cs is None:
        raise BuildError("the FMU's modelDescription.xml has no CoSimulation element")
    return cs.get("modelIdentifier"), root.get("guid")


PYTHON_VARIANTS = ("stdlib", "traced")


def install_shim(fmu_path, cc: str = "cc", python: str = "stdlib", sanitize: bool = False,
                 fmi_version: int = 2) -> None:
    """Rewrite the FMU at ``fmu_path`` in place so its linux64 binary loads in any host
    (module docstring). ``python``: the Python it carries, the whole stdlib or only what
    its slave imports (:mod:`puma_cosim.building.bundle`). Idempotent: on an FMU that
    already has the layer, it is rebuilt. ``sanitize``: the layer built with ASan and
    UBSan (:func:`compile_shim`), for tests only. ``fmi_version`` 3: the FMU becomes an
    FMI 3.0 FMU (module docstring; from an FMI 2.0 FMU only)."""
    if fmi_version not in PLATFORM:
        raise BuildError(f"fmi_version={fmi_version!r}: 2 or 3")
    if python not in PYTHON_VARIANTS:
        raise BuildError(f"python={python!r}: one of {', '.join(PYTHON_VARIANTS)}")
    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as zin:
        mid, guid = _model_identity(zin)
        binary = f"binaries/linux64/{mid}.so"
        if binary not in zin.namelist():
            raise BuildError(f"{fmu_path}: no {binary} in the FMU")
        md3, time_vr = (fmi3_model_description(zin.read("modelDescription.xml")) if fmi_version == 3
                        else (None, None))
        out = fmu_path.with_name(fmu_path.name + ".shim-tmp")  # same directory: atomic replace
        with temporary("pumacosim-shim") as tmp:
            modules = _traced(zin, Path(tmp)) if python == "traced" else None
            folder, facts = bundle.cached_bundle(modules=modules)
            shim, child = compile_shim(Path(tmp) / f"{mid}.so", mid, guid, facts, cc=cc, sanitize=sanitize,
                                       fmi_version=fmi_version, time_vr=time_vr)
            try:
                _rewrite(zin, out, shim, child, folder, facts, md3)
            except BaseException:
                out.unlink(missing_ok=True)
                raise
    os.replace(out, fmu_path)


def _traced(zin: zipfile.ZipFile, tmp: Path) -> frozenset:
    """The modules the FMU's slave imports, traced with its resources and this runtime."""
    unpacked = tmp / "traced"
    zin.extractall(unpacked, [n for n in zin.namelist()
                              if n == "modelDescription.xml" or n.startswith("resources/")])
    shutil.copy2(RUNTIME, unpacked / "resources" / f"{runtime_module()}.py")
    return bundle.traced_modules(unpacked / "resources")


def _rewrite(zin: zipfile.ZipFile, out: Path, shim: Path, child: Path, folder: Path, facts: dict,
             md3: bytes | None = None) -> None:
    """Copy ``zin`` to ``out`` with the layer ``shim``, its ``child``, the bundled Python
    and the runtime in resources; ``md3``: as an FMI 3.0 FMU with this model description
    (its binaries in ``binaries/x86_64-linux``, no other platform's)."""
    platform = PLATFORM[3 if md3 else 2]
    binary, slave = (f"binaries/{platform}/{path.name}" for path in (shim, child))
    carried = f"binaries/{platform}/{bundle.FOLDER_NAME}"
    runtime = f"resources/{runtime_module()}.py"
    ours = (binary, slave, runtime, "resources/native_shim.json")
    with zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            name = info.filename
            if name in ours or name.startswith(carried + "/") or (
                    name.startswith("resources/pumacosim_runtime_") and name.endswith(".py")
            ) or name.endswith("_pythonfmu.so") or (md3 and name.startswith("binaries/")):
                continue        # replaced below (or pythonfmu's old binary, no longer used)
            zout.writestr(info, md3 if md3 and name == "modelDescription.xml" else zin.read(name))
        for path, name in ((shim, binary), (child, slave)):
            info = zipfile.ZipInfo.from_file(path, name)
            info.external_attr = (0o100755 << 16)   # executable where the unzipper keeps modes
            info.compress_type = zipfile.ZIP_DEFLATED
            zout.writestr(info, path.read_bytes())
        bundle.add_to_fmu(zout, folder, carried)
        zout.write(RUNTIME, runtime, compress_type=zipfile.ZIP_DEFLATED)
        shim_facts = {"bundle": carried, **{key: facts[key] for key in (
            "python", "python_version", "variant", "glibc_floor", "libraries")}}
        zout.writestr("resources/native_shim.json", json.dumps(shim_facts, indent=1) + "\n",
                      compress_type=zipfile.ZIP_DEFLATED)
