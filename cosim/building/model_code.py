"""Compiled model code: the hot modules of ``components/`` compiled ahead of time.

The modules of :data:`COMPILED` are plain Python written in Cython's pure-Python mode
(typed locals in annotations, ``cython.cfunc`` helpers; ``components/cython_shim.py``
stands in for Cython where it is not installed). :func:`compile_modules` turns each
into a CPython extension module of the same full name beside its source, for the
Python running this build, so an import finds the extension first and the source
stays the reference and the fallback (another Python version ignores the extension).

Cython and not mypyc: Cython takes the full module name per module, which an FMU's
vendored copy of ``components`` needs (``pumacosim_<model>_<digest>.components``), and
makes each module one self-contained extension; mypyc builds a shared library per
group under a top-level name and checks every annotation at run time.

Same bits as plain Python: C doubles in the order of the source, no FMA contraction
(``-ffp-contract=off``), no fast-math, Python's division semantics (``cdivision``
off), libm's ``sin``/``cos``/``tanh`` as Python's ``math`` calls them. The extensions
need only libc and libm; their glibc symbol versions are lowered to the FMUs' floor.
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import os
import shutil
import subprocess
import sys
import sysconfig
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from puma_cosim.building import BuildError

logger = logging.getLogger(__name__)

COMPILED = ("plant_kernel", "controller_kernel", "trajectory_kernel", "clock_kernel")
"""The modules of ``components`` compiled (their hot paths: docs/performance.md)."""

MODEL_CODE = ("compiled", "python")
"""``puma-cosim build --model-code``: compiled extensions beside the sources, or sources only."""

CFLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-fno-fast-math", "-fno-strict-aliasing",
          "-fwrapv", "-DNDEBUG", "-Wno-unused-function", "-Wno-unreachable-code")
DIRECTIVES = {"cdivision": False, "boundscheck": True, "wraparound": True, "binding": False,
              "embedsignature": True}
"""Cython's directives: Python's division semantics (a ZeroDivisionError, not C's)."""
SUFFIX = sysconfig.get_config_var("EXT_SUFFIX")        # .cpython-311-x86_64-linux-gnu.so


class ModelCodeUnavailable(BuildError):
    """The model code cannot be compiled here (no Cython or no C compiler)."""


def unavailable_reason(cc: str = "cc") -> str | None:
    """Why :func:`compile_modules` cannot run on this machine, or None if it can."""
    try:
        import Cython  # noqa: F401
    except ImportError:
        return "Cython is not installed (pip install cython)"
    if shutil.which(cc) is None:
        return f"no C compiler {cc!r} on PATH (install gcc, e.g. 'apt-get install gcc')"
    return None


def compiler_version() -> str:
    """Cython's version, or ``"none"``: it decides the compiled code, so FMU caches key on
    it. Read from its distribution's folder name, without importing Cython (a run asks)."""
    spec = importlib.util.find_spec("Cython")
    if spec is None or not spec.origin:
        return "none"
    for info in Path(spec.origin).parents[1].glob("[Cc]ython-*.dist-info"):
        return info.name.removesuffix(".dist-info").split("-", 1)[1]
    import Cython

    return Cython.__version__


_CYTHONIZE = """\
import json, sys
from Cython.Compiler import Main
directives, jobs = json.loads(sys.argv[1])
for source, module, c_file in jobs:
    options = Main.CompilationOptions(Main.default_options, output_file=c_file,
                                      language_level=3, compiler_directives=directives)
    result = Main.compile_single(source, options, full_module_name=module)
    if result.num_errors:
        sys.exit(f"Cython could not compile {source} ({result.num_errors} errors)")
"""


def _cythonize(jobs: list[tuple[Path, str, Path]]) -> None:
    """Cython on each (source, module name, C file), one after the other, in a child
    process. Cython's compiler evaluates strings (its templates); a Ctrl-C that lands in
    one of those makes CPython 3.11 end the process by SIGINT at its exit even after the
    KeyboardInterrupt was handled, so a build interrupted in this process could not end
    with the command line's exit code 130."""
    args = json.dumps([DIRECTIVES, [[str(s), m, str(c)] for s, m, c in jobs]])
    run = subprocess.run([sys.executable, "-c", _CYTHONIZE, args], capture_output=True,
                         text=True)
    if run.returncode != 0:
        raise BuildError(f"Cython failed:\n{(run.stderr or run.stdout).strip()[-2000:]}")


def _compile_c(c_file: Path, out: Path, cc: str) -> None:
    include = sysconfig.get_paths()["include"]
    command = [cc, *CFLAGS, f"-I{include}", "-shared", str(c_file), "-o", str(out), "-lm"]
    run = subprocess.run(command, capture_output=True, text=True)
    if run.returncode != 0:
        raise BuildError(f"compiling {c_file.name} failed:\n{run.stderr.strip()[-2000:]}")


def compile_modules(folder: Path, package: str, modules=COMPILED, cc: str = "cc",
                    floor: tuple[int, ...] | None = (2, 28)) -> list[Path]:
    """Compile ``folder/<m>.py`` for each of ``modules`` into ``folder/<m><EXT_SUFFIX>``,
    the extension of module ``package.<m>``, and record their sources' digests
    (``components.extension_check``, replacing any record there); returns the extensions' paths.

    Raises :class:`ModelCodeUnavailable` without Cython or a C compiler, and
    :class:`BuildError` if a module does not compile.
    """
    reason = unavailable_reason(cc)
    if reason is not None:
        raise ModelCodeUnavailable(reason)
    folder = Path(folder)
    build = folder / "__cython__"
    build.mkdir(exist_ok=True)
    try:
        _cythonize([(folder / f"{name}.py", f"{package}.{name}", build / f"{name}.c")
                    for name in modules])
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            outs = list(pool.map(lambda n: _finish(n, build, folder, cc, floor), modules))
    finally:
        shutil.rmtree(build, ignore_errors=True)
    from puma_cosim.components import extension_check

    extension_check.write_record(folder, modules)
    return outs


def _finish(name: str, build: Path, folder: Path, cc: str, floor) -> Path:
    out = folder / f"{name}{SUFFIX}"
    _compile_c(build / f"{name}.c", out, cc)
    if floor is not None:
        from puma_cosim.building import glibc_floor
        glibc_floor.lower_glibc(out, floor)
    return out


def digest(modules=COMPILED) -> str:
    """What the extensions are made from: the modules' sources, Cython's version, this
    Python and the flags."""
    from puma_cosim import components

    h = hashlib.sha256(f"{compiler_version()} {sys.version} {CFLAGS}".encode())
    for name in modules:
        h.update(name.encode() + b"\0" + (Path(components.__file__).parent / f"{name}.py").read_bytes())
    return h.hexdigest()[:16]


def cached_extensions(cache_dir: Path | None = None, modules=COMPILED) -> Path:
    """A folder holding the compiled ``modules`` of this package's ``components`` (as
    ``components.<m>``; an extension's own name is only its last part, so a vendored copy
    ``<package>.components`` imports the same file) and their record, built on first use
    in :func:`puma_cosim.cache.root` (``model-code-<digest>``).

    Raises :class:`ModelCodeUnavailable` where they cannot be compiled here.
    """
    from puma_cosim import cache, components
    from puma_cosim.files import temporary_folder

    root = Path(cache_dir) if cache_dir else cache.root()
    folder = root / f"model-code-{digest(modules)}"
    if all((folder / f"{name}{SUFFIX}").is_file() for name in modules):
        return folder
    root.mkdir(parents=True, exist_ok=True)
    staging = temporary_folder("model-code-building", root)
    try:
        source = Path(components.__file__).parent
        for name in (*modules, "cython_shim"):
            shutil.copy2(source / f"{name}.py", staging / f"{name}.py")
        compile_modules(staging, "components", modules)
        try:
            staging.rename(folder)
        except OSError:                      # another process made it first
            if not folder.is_dir():
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return folder


def add_extensions(folder: Path, modules=COMPILED) -> list[Path]:
    """Put the compiled ``modules`` beside their sources in ``folder`` (a copy of
    ``components``) with their record; returns the extensions. Where they cannot be
    compiled here, one warning per process and none: the sources run as plain Python."""
    try:
        built = cached_extensions(modules=modules)
    except ModelCodeUnavailable as why:
        if not _warned:
            _warned.append(True)
            logger.warning("the model code runs as plain Python, about 5x slower per step: %s",
                           why)
        return []
    from puma_cosim.components import extension_check

    outs = [Path(shutil.copy2(built / f"{name}{SUFFIX}", Path(folder) / f"{name}{SUFFIX}"))
            for name in modules]
    shutil.copy2(built / extension_check.RECORD, Path(folder) / extension_check.RECORD)
    return outs


_warned: list[bool] = []
