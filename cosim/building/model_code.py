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

import logging
import os
import shutil
import subprocess
import sysconfig
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from puma_cosim.building import BuildError

logger = logging.getLogger(__name__)

COMPILED = ("plant_kernel", "kinematics", "task_space", "fuzzy", "scaling", "trajectory",
            "controllers")
"""The modules of ``components`` compiled (their hot paths: docs/performance.md)."""

MODEL_CODE = ("compiled", "python")
"""``puma-cosim build --model-code``: compiled extensions beside the sources, or sources only."""

CFLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-fno-fast-math", "-fno-strict-aliasing",
          "-fwrapv", "-DNDEBUG", "-Wno-unused-function", "-Wno-unreachable-code")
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


def _cythonize(source: Path, module: str, c_file: Path) -> None:
    from Cython.Compiler import Main

    options = Main.CompilationOptions(
        Main.default_options, output_file=str(c_file), language_level=3,
        compiler_directives={"cdivision": False, "boundscheck": True, "wraparound": True,
                             "binding": False, "embedsignature": True})
    result = Main.compile_single(str(source), options, full_module_name=module)
    if result.num_errors:
        raise BuildError(f"Cython could not compile {source} ({result.num_errors} errors)")


def _compile_c(c_file: Path, out: Path, cc: str) -> None:
    include = sysconfig.get_paths()["include"]
    command = [cc, *CFLAGS, f"-I{include}", "-shared", str(c_file), "-o", str(out), "-lm"]
    run = subprocess.run(command, capture_output=True, text=True)
    if run.returncode != 0:
        raise BuildError(f"compiling {c_file.name} failed:\n{run.stderr.strip()[-2000:]}")


def compile_modules(folder: Path, package: str, modules=COMPILED, cc: str = "cc",
                    floor: tuple[int, ...] | None = (2, 28)) -> list[Path]:
    """Compile ``folder/<m>.py`` for each of ``modules`` into ``folder/<m><EXT_SUFFIX>``,
    the extension of module ``package.<m>``; returns the extensions' paths.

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
        for name in modules:                           # Cython is not thread-safe
            _cythonize(folder / f"{name}.py", f"{package}.{name}", build / f"{name}.c")
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            outs = list(pool.map(lambda n: _finish(n, build, folder, cc, floor), modules))
    finally:
        shutil.rmtree(build, ignore_errors=True)
    return outs


def _finish(name: str, build: Path, folder: Path, cc: str, floor) -> Path:
    out = folder / f"{name}{SUFFIX}"
    _compile_c(build / f"{name}.c", out, cc)
    if floor is not None:
        from puma_cosim.building import glibc_floor
        glibc_floor.lower_glibc(out, floor)
    return out


def compiled_or_warn(folder: Path, package: str, modules=COMPILED) -> list[Path]:
    """:func:`compile_modules`, or, where the model code cannot be compiled here, a
    warning (once per process) and no extensions: the sources run as plain Python."""
    try:
        return compile_modules(folder, package, modules)
    except ModelCodeUnavailable as why:
        if not _warned:
            _warned.append(True)
            logger.warning("the model code runs as plain Python (%s slower per step): %s",
                           "about 4x", why)
        return []


_warned: list[bool] = []
