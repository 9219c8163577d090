"""The Python an FMU carries: ``binaries/linux64/python/``, made from the running interpreter.

An FMU's slave needs its Python's stdlib and nothing else (the slave's packages,
pythonfmu included, are in ``resources/``). So each FMU carries, for hosts without that
Python (a C host, a Python host of another version):

- ``lib/libpython3.11.so.1.0``: this interpreter's libpython (stripped of its symbol
  table: the code is the same bytes, so the values are the same bits);
- ``lib/python311.zip``: the stdlib as ``.pyc``, *stored* (a deflated entry could not be
  read before zlib is importable); left out: the test suites, IDLE, tkinter and turtle,
  ensurepip and site-packages;
- ``lib/python3.11/lib-dynload/``: the extension modules, without the test modules,
  those that need a terminal or a GUI library (readline, curses, tkinter, nis, ossaudiodev)
  and those of OpenSSL and SQLite (``ssl``, ``sqlite3``; ``hashlib`` keeps its builtin
  hashes): 6.7 MB, 40 % of the bundle, for modules a slave has no use for;
- ``lib/``: the libraries those need beyond glibc (libffi, zlib, OpenSSL, ...), found
  with ``ldd``, and ``libpumacosim_glibc.so``, the polyfill of the glibc functions newer
  than the floor; every ELF file's glibc symbol versions are lowered to the floor
  (:mod:`puma_cosim.building.glibc_floor`);
- ``LICENSES/``: Python's licence and the Debian copyright file of each library.

The folder is made once per interpreter and cached (``python-<digest>/`` in
:func:`puma_cosim.cache.root`); ``bundle.json`` in it lists what it holds.

The light variant (``puma-cosim build --python traced``) carries only the modules a slave
imported while :func:`traced_modules` drove it through every kind of call (3.5 MB
instead of 8.5 MB per FMU): a module the slave imports only on a path the trace did not
take is missing there.
"""
from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import py_compile
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

from puma_cosim.building import BuildError, glibc_floor
from puma_cosim.files import temporary, temporary_folder

logger = logging.getLogger(__name__)

FOLDER_NAME = "python"                 # beside the layer, in binaries/<platform>/
FOLDER = f"binaries/linux64/{FOLDER_NAME}"   # in an FMI 2.0 FMU
VERSION = f"{sys.version_info.major}.{sys.version_info.minor}"
ZIP_NAME = f"python{sys.version_info.major}{sys.version_info.minor}.zip"
DYNLOAD = f"python{VERSION}/lib-dynload"
COMPAT = "libpumacosim_glibc.so"

LEFT_OUT_PACKAGES = {"test", "tests", "idle_test", "idlelib", "tkinter", "turtledemo", "ensurepip",
                     "site-packages", "dist-packages", "__pycache__"}
LEFT_OUT_MODULES = {"turtle.py", "this.py", "antigravity.py"}
LEFT_OUT_EXTENSIONS = re.compile(r"^(_test|_ctypes_test|_xxtest|xx|_tkinter|readline|_curses|nis|"
                                 r"ossaudiodev|_ssl|_hashlib|_sqlite3)")
GLIBC = glibc_floor.GLIBC_LIBS | {"libanl.so.1", "linux-vdso.so.1"}   # never carried


def find_libpython() -> Path:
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
                return Path(p).absolute()
    raise BuildError(
        f"no shared libpython{ver} found for {sys.executable} (looked in {[d for d in dirs if d]}); "
        "the FMUs carry it: use a Python built with --enable-shared, or install the distribution's "
        f"libpython{ver} package")


def _stdlib() -> Path:
    return Path(sysconfig.get_path("stdlib"))


def _dynload() -> Path:
    return Path(sysconfig.get_config_var("DESTSHARED") or _stdlib() / "lib-dynload")


def _digest() -> str:
    """Of the interpreter (its libpython and stdlib folder) and of the code making the bundle."""
    h = hashlib.sha256(sys.version.encode())
    for path in (find_libpython(), _stdlib(), _dynload()):
        st = path.stat()
        h.update(f"{path.resolve()}:{st.st_size}:{st.st_mtime_ns}".encode())
    here = Path(__file__).parent
    for source in (here / "bundle.py", here / "glibc_floor.py", *sorted((here / "native" / "compat").glob("*"))):
        h.update(source.read_bytes())
    return h.hexdigest()[:16]


def _module_name(rel: Path) -> str:
    """``json.decoder`` of ``json/decoder.py``, ``json`` of ``json/__init__.py``."""
    parts = rel.with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _stdlib_files(stdlib: Path, modules: frozenset | None = None):
    for path in sorted(stdlib.rglob("*.py")):
        rel = path.relative_to(stdlib)
        if (LEFT_OUT_PACKAGES.intersection(rel.parts[:-1]) or rel.parts[0].startswith("config-")
                or (len(rel.parts) == 1 and rel.name in LEFT_OUT_MODULES)
                or (modules is not None and _module_name(rel) not in modules)):
            continue
        yield path, rel


def write_stdlib_zip(out: Path, stdlib: Path | None = None, modules: frozenset | None = None) -> int:
    """The stdlib (``modules`` of it, if given) as stored ``.pyc`` files in ``out``;
    returns the number of modules."""
    stdlib = stdlib or _stdlib()
    count = 0
    with temporary("pumacosim-stdlib") as tmp, zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zf:
        pyc = Path(tmp, "module.pyc")
        for path, rel in _stdlib_files(stdlib, modules):
            try:
                py_compile.compile(str(path), cfile=str(pyc), dfile=rel.as_posix(), doraise=True,
                                   invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
            except py_compile.PyCompileError:  # a file of the stdlib's own tests of bad syntax
                continue
            zf.write(pyc, rel.with_suffix(".pyc").as_posix())
            count += 1
    return count


@functools.lru_cache(maxsize=None)
def _needed(path: Path) -> dict[str, Path]:
    """soname -> file of the libraries ``path`` loads beyond glibc (``ldd``; without
    LD_PRELOAD, whose libraries ldd would list too)."""
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    out = subprocess.run(["ldd", str(path)], capture_output=True, text=True, env=env).stdout
    found = {}
    for line in out.splitlines():
        m = re.match(r"\s*(\S+)\s+=>\s+(\S+)", line)
        if m and m.group(1) not in GLIBC and not m.group(1).startswith("libpython"):
            found[m.group(1)] = Path(m.group(2))
    return found


def _load_order(libraries: dict[str, Path]) -> list[str]:
    """The sonames, each after the libraries it needs (so each finds them loaded)."""
    order: list[str] = []

    def visit(name: str, trail: tuple = ()) -> None:
        if name in order or name in trail:
            return
        for dep in _needed(libraries[name]):
            if dep in libraries:
                visit(dep, trail + (name,))
        order.append(name)

    for name in sorted(libraries):
        visit(name)
    return order


def _licence(library: Path) -> tuple[str, str | None]:
    """(Debian package, its copyright text) of a library, or (file name, None)."""
    real = library.resolve().name      # dpkg knows the file under /lib or /usr/lib: ask by name
    try:
        owners = subprocess.run(["dpkg", "-S", real], capture_output=True, text=True).stdout
    except OSError:
        owners = ""
    for line in owners.splitlines():
        package, _, path = line.partition(": ")
        copyright_file = Path("/usr/share/doc", package.split(":")[0], "copyright")
        if path.endswith("/" + real) and copyright_file.is_file():
            return package.split(":")[0], copyright_file.read_text(errors="replace")
    return library.name, None


def _strip(path: Path) -> None:
    strip = shutil.which("strip")
    if strip:
        subprocess.run([strip, "--strip-unneeded", str(path)], check=True, capture_output=True)


def make_bundle(out: Path, cc: str = "cc", modules: frozenset | None = None) -> dict:
    """Write the bundle of the running interpreter into the empty folder ``out``: the
    whole stdlib, or only ``modules`` (names, as in ``sys.modules``)."""
    lib = out / "lib"
    dynload = lib / DYNLOAD
    dynload.mkdir(parents=True)
    (out / "LICENSES").mkdir()
    libpython = find_libpython()
    elf = [lib / libpython.name]
    shutil.copy2(libpython, elf[0])
    extensions = sorted(p for p in _dynload().glob("*.so") if not LEFT_OUT_EXTENSIONS.match(p.name)
                        and (modules is None or p.name.split(".")[0] in modules))
    libraries: dict[str, Path] = {}
    for source in [libpython, *extensions]:
        libraries.update(_needed(source))
    for source in extensions:
        shutil.copy2(source, dynload / source.name)
        elf.append(dynload / source.name)
    licences = {}
    for name, source in libraries.items():
        shutil.copy2(source, lib / name)           # under its soname: how the loader asks for it
        elf.append(lib / name)
        package, text = _licence(source)
        licences[name] = package
        if text is None:
            logger.warning("no licence text found for %s (not a Debian package): the bundle "
                           "lacks it", source)
        else:
            (out / "LICENSES" / f"{package}.txt").write_text(text)
    shutil.copy2(_stdlib() / "LICENSE.txt", out / "LICENSES" / "python.txt")
    glibc_floor.compile_compat(lib / COMPAT, cc=cc)
    lowered = {}
    for path in elf:
        os.chmod(path, 0o755)
        _strip(path)
        report = glibc_floor.lower_glibc(path)
        lowered[path.relative_to(out).as_posix()] = ".".join(map(str, report["after"]))
    floor = max((glibc_floor.glibc_needs(p) for p in [*elf, lib / COMPAT]), default=(2, 17))
    count = write_stdlib_zip(lib / ZIP_NAME, modules=modules)
    facts = {
        "variant": "stdlib" if modules is None else "traced",
        "python_version": VERSION,
        "python": sys.version.split()[0],
        "libpython": libpython.name,
        "zip": ZIP_NAME,
        "dynload": DYNLOAD,
        "compat": COMPAT,
        "preload": [COMPAT, *_load_order({n: lib / n for n in libraries})],
        "glibc_floor": ".".join(map(str, floor)),
        "stdlib_modules": count,
        "extensions": [p.name for p in extensions],
        "libraries": licences,
        "glibc_needs": lowered,
    }
    (out / "bundle.json").write_text(json.dumps(facts, indent=1) + "\n")
    return facts


def cached_bundle(cache_dir: Path | None = None, modules: frozenset | None = None) -> tuple[Path, dict]:
    """The bundle folder of the running interpreter (made on first use) and its facts;
    ``modules``: only those (see :func:`make_bundle`)."""
    from puma_cosim import cache

    root = Path(cache_dir) if cache_dir else cache.root()
    which = "" if modules is None else "-" + hashlib.sha256(" ".join(sorted(modules)).encode()).hexdigest()[:8]
    folder = root / f"python-{_digest()}{which}"
    if not (folder / "bundle.json").is_file():
        root.mkdir(parents=True, exist_ok=True)
        staging = temporary_folder("bundle", root)
        try:
            make_bundle(staging, modules=modules)
            staging.rename(folder)
        except OSError:
            shutil.rmtree(staging, ignore_errors=True)
            if not (folder / "bundle.json").is_file():
                raise
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    return folder, json.loads((folder / "bundle.json").read_text())


_TRACE = """
import json, math, sys
resources, runtime, reals, inputs = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), json.loads(sys.argv[4])
sys.path.insert(0, resources)
slave = __import__(runtime).Slave(resources, "trace", False)
slave.setup_experiment(0.0, None, None)
slave.enter_initialization_mode()
slave.exit_initialization_mode()
for k in range(3):
    slave.set_real(inputs, [0.1] * len(inputs))
    slave.do_step(k * 1e-3, 1e-3)
    slave.get_real(reals)
state = slave.get_state()
slave.set_state(slave.state_from_bytes(slave.state_to_bytes(state)))
if inputs:
    slave.set_real(inputs[:1], [math.nan])
    slave.do_step(3e-3, 1e-3)                 # refused, with a message
slave.drain_log()
slave.terminate()
print(json.dumps(sorted(sys.modules)))
"""


def traced_modules(resources: Path) -> frozenset:
    """The modules a slave imports (``sys.modules`` of a fresh isolated interpreter, the
    interpreter's own start included) while it is made, initialized, stepped with its
    inputs set, its state saved, serialized and restored, a NaN input refused, and
    terminated. ``resources``: an FMU's extracted resources folder."""
    from xml.etree import ElementTree

    root = ElementTree.parse(resources.parent / "modelDescription.xml").getroot()
    variables = root.find("ModelVariables")
    reals = [int(v.get("valueReference")) for v in variables if v.find("Real") is not None]
    inputs = [int(v.get("valueReference")) for v in variables
              if v.find("Real") is not None and v.get("causality") == "input"]
    runtime = next(resources.glob("pumacosim_runtime_*.py")).stem
    proc = subprocess.run([sys.executable, "-I", "-S", "-c", _TRACE, str(resources), runtime,
                           json.dumps(reals), json.dumps(inputs)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"tracing the imports of the slave in {resources} failed:\n{proc.stderr}")
    return frozenset(json.loads(proc.stdout))


def add_to_fmu(zout: zipfile.ZipFile, folder: Path, under: str = FOLDER) -> None:
    """Write the bundle ``folder`` into an FMU being written, under ``under`` (an FMI 2.0
    FMU's :data:`FOLDER`, or its FMI 3.0 place)."""
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            zout.write(path, f"{under}/{path.relative_to(folder).as_posix()}",
                       compress_type=zipfile.ZIP_DEFLATED)
