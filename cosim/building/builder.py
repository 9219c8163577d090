"""Build the project's FMUs from ``fmu_src/`` with pythonfmu, and complete them.

pythonfmu writes a model description without units and with an incomplete
``ModelStructure``; :func:`complete_model_description` adds the
``UnitDefinitions`` for every unit the variables use, the ``InitialUnknowns``
(every output) and the ranges of :data:`RANGES`.

Isolation: pythonfmu puts every FMU's ``resources/`` first on the host's
``sys.path`` and all FMUs of a process share one module cache, so two FMUs
that ship a module of the same name (or a host that has one) would see
whichever copy was imported first. :func:`stage_isolated` therefore vendors
what a slave imports (``components``, ``fmu_src/*_support.py``) into a package
named ``pumacosim_<model>_<digest>`` (the digest covers the model name and
every shipped source) and rewrites the slave's absolute imports of those
modules to that package; the slave script itself is shipped as
``<script>_<digest>.py``. Identical sources give the identical name, so two
copies of one FMU share their (identical) modules, and nothing an FMU ships
can shadow another FMU's helpers or the host's packages.
"""

from __future__ import annotations

import ast
import fnmatch
import hashlib
import logging
import re
import shutil
import sys
import zipfile
from pathlib import Path
from typing import Iterable, Mapping
from xml.etree import ElementTree as ET

from pythonfmu.builder import FmuBuilder

from puma_cosim import components, fmu_src
from puma_cosim.components import extension_check
from puma_cosim.building import BuildError, model_code
from puma_cosim.building.model_code import MODEL_CODE, add_extensions
from puma_cosim.building.shim import install_shim
from puma_cosim.files import remove_stale, temporary, temporary_folder
from puma_cosim.master import fmi_rules

logger = logging.getLogger(__name__)

FMU_SOURCES = Path(fmu_src.__file__).resolve().parent      # where the package is installed
COMPONENTS = Path(components.__file__).resolve().parent

#: model name -> slave script in fmu_src/
FMUS = {
    "PumaPlant": "puma_plant.py",
    "FuzzyController": "fuzzy_controller.py",
    "PDController": "pd_controller.py",
    "CircleTrajectory": "circle_trajectory.py",
}

#: unit name -> SI base-unit exponents (FMI 2.0 BaseUnit attributes)
UNITS = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "1/rad": {"rad": -1},
    "s/rad": {"s": 1, "rad": -1},
    "A": {"A": 1},
    "kg": {"kg": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "V/(rad.s)": {"kg": 1, "m": 2, "s": -4, "A": -1, "rad": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
}


#: model -> variable -> (min, max), None for no bound: ranges the slave scripts cannot
#: declare themselves (pythonfmu's Integer writes no min/max) or that they leave open.
#: No variable has a physical upper bound independent of other parameters (scale <= scale_max
#: is a relation, joint limits are off, docs/model.md), so no max is declared.
RANGES: dict[str, dict[str, tuple[float | None, float | None]]] = {
    "PumaPlant": {"substeps": (1, None)},
    "FuzzyController": {f"scale[{k}]": (0.0, None) for k in (1, 2, 3)},
    "CircleTrajectory": {"radius": (0.0, None), "dist_duration": (0.0, None)},
}


DEFAULT_EXPERIMENT = {"startTime": "0", "stopTime": "2", "stepSize": "0.0001"}
"""Every FMU's DefaultExperiment: the paper's 2 s at its 0.1 ms communication step, where
the plant's RK4 is stable with its default substeps; a tool that runs an FMU alone with
its defaults takes these (fmpy.simulate_fmu with no options: tests/fmus/test_fmi3.py)."""


def _bound(value: float, kind: str) -> str:
    return str(int(value)) if kind == "Integer" else f"{value:.16g}"


def complete_model_description(xml: bytes,
                               ranges: Mapping[str, tuple[float | None, float | None]] = {}
                               ) -> bytes:
    """Add UnitDefinitions, the DefaultExperiment, ModelStructure/InitialUnknowns and
    ``ranges`` to ``xml``.

    ``ranges`` maps a variable name to ``(min, max)``; a bound the variable already
    declares is kept.
    """
    root = ET.fromstring(xml)
    variables = root.find("ModelVariables").findall("ScalarVariable")
    unknown_names = set(ranges) - {sv.get("name") for sv in variables}
    if unknown_names:
        raise BuildError(f"ranges for variables the model description does not have: "
                         f"{sorted(unknown_names)}")
    for sv in variables:
        if sv.get("name") in ranges:
            typed = sv[0]
            for attribute, value in zip(("min", "max"), ranges[sv.get("name")]):
                if value is not None and typed.get(attribute) is None:
                    typed.set(attribute, _bound(value, typed.tag))
    used = sorted({real.get("unit") for sv in variables
                   if (real := sv.find("Real")) is not None and real.get("unit")})
    unknown = [u for u in used if u not in UNITS]
    if unknown:
        raise BuildError(f"units without a definition in cosim/building/builder.py (UNITS): "
                         f"{unknown}")
    if used and root.find("UnitDefinitions") is None:
        units = ET.Element("UnitDefinitions")
        for name in used:
            ET.SubElement(ET.SubElement(units, "Unit", name=name), "BaseUnit",
                          {k: str(v) for k, v in UNITS[name].items()})
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, units)

    if root.find("DefaultExperiment") is None:     # FMI 2.0.5 2.2.5: before ModelVariables
        root.insert(list(root).index(root.find("ModelVariables")),
                    ET.Element("DefaultExperiment", DEFAULT_EXPERIMENT))
    structure = root.find("ModelStructure")
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    outputs = [str(k + 1) for k, sv in enumerate(variables) if sv.get("causality") == "output"]
    if outputs:
        initial = ET.SubElement(structure, "InitialUnknowns")
        for index in outputs:
            ET.SubElement(initial, "Unknown", index=index)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


FMI_RULES = Path(fmi_rules.__file__).resolve()
"""The FMI calling rules: the master follows them, the slaves' runtime enforces them."""


def helper_sources() -> list[Path]:
    """What the slaves import besides pythonfmu: ``components/``, ``fmu_src/*_support.py``
    and the FMI calling rules (``fmi_rules``)."""
    return [COMPONENTS, *sorted(FMU_SOURCES.glob("*_support.py")), FMI_RULES]


BUILD_OUTPUTS = ("__pycache__", "*.pyc", "*.c", "*.so", "__cython__", extension_check.RECORD)
"""What an install leaves beside the sources (bytecode, the compiled model code and its C):
never shipped nor digested; an FMU gets its compiled model code from :func:`add_extensions`."""


def _is_build_output(path: Path) -> bool:
    return any(fnmatch.fnmatch(part, pattern) for part in path.parts for pattern in BUILD_OUTPUTS)


def _source_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    return sorted(p for p in path.rglob("*") if p.is_file()
                  and not _is_build_output(p.relative_to(path)))


def vendor_package_name(model: str, script: Path, helpers: Iterable[Path]) -> str:
    """``pumacosim_<model>_<digest>``: the digest covers the model name and every shipped file."""
    digest = hashlib.sha256(model.encode())
    for top in [script, *helpers]:
        for path in _source_files(top):
            digest.update(str(path.relative_to(top.parent)).encode() + b"\0")
            digest.update(path.read_bytes() + b"\0")
    return f"pumacosim_{re.sub(r'[^0-9a-z_]', '_', model.lower())}_{digest.hexdigest()[:12]}"


def rewrite_imports(source: str, names: Iterable[str], package: str, filename: str = "<source>") -> str:
    """``source`` with its absolute imports of the modules ``names`` moved into ``package``.

    ``from X[.sub] import ...`` becomes ``from package.X[.sub] import ...`` and
    ``import X [as y]`` becomes ``from package import X [as y]``; ``import X.sub``
    without ``as`` (which binds the name ``X``) is rejected: write a from-import.
    """
    names = set(names)
    lines = source.splitlines(keepends=True)
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] in names:
            i = node.lineno - 1
            new, n = re.subn(rf"^(\s*from\s+){re.escape(node.module)}\b",
                             rf"\g<1>{package}.{node.module}", lines[i])
            if n != 1:
                raise BuildError(f"{filename}:{node.lineno}: cannot rewrite this import")
            lines[i] = new
        elif isinstance(node, ast.Import) and any(a.name.split(".")[0] in names for a in node.names):
            alias = node.names[0]
            if len(node.names) != 1 or ("." in alias.name and alias.asname is None):
                raise BuildError(f"{filename}:{node.lineno}: write 'from {alias.name.split('.')[0]} "
                                 "import ...' (one module per import) for a vendored module")
            head, _, tail = alias.name.rpartition(".")
            target = f"from {package}{'.' + head if head else ''} import {tail}" + (
                f" as {alias.asname}" if alias.asname else "")
            i = node.lineno - 1
            indent = lines[i][:len(lines[i]) - len(lines[i].lstrip())]
            if node.end_lineno != node.lineno:
                raise BuildError(f"{filename}:{node.lineno}: cannot rewrite this import")
            lines[i] = indent + target + "\n"
    rewritten = "".join(lines)
    for node in ast.walk(ast.parse(rewritten, filename)):   # nothing left behind
        mods = ([node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
        left = [m for m in mods if m.split(".")[0] in names]
        if left:
            raise BuildError(f"{filename}:{node.lineno}: the import of {', '.join(left)} was "
                             f"not moved into {package}")
    return rewritten


def stage_isolated(script: Path, helpers: Iterable[Path], model: str, tmp: Path
                   ) -> tuple[Path, Path]:
    """Stage ``script`` and ``helpers`` (module files or package folders) in ``tmp``.

    The helpers go into the package :func:`vendor_package_name` and every absolute
    import of them (in the script and in the helpers) is rewritten to it; the script
    is written as ``<stem>_<digest>.py``. Returns ``(staged script, package folder)``.
    """
    script, helpers = Path(script), [Path(h) for h in helpers]
    package = vendor_package_name(model, script, helpers)
    names = [h.stem if h.is_file() else h.name for h in helpers]
    root = Path(tmp) / package
    root.mkdir(parents=True)
    (root / "__init__.py").write_text(
        f'"""Helpers of the {model} FMU, vendored by puma_cosim.building.builder under a unique name."""\n')
    for helper in helpers:
        if helper.is_dir():
            shutil.copytree(helper, root / helper.name,
                            ignore=shutil.ignore_patterns(*BUILD_OUTPUTS))
        else:
            shutil.copy2(helper, root / helper.name)
    for module in root.rglob("*.py"):
        module.write_text(rewrite_imports(module.read_text(encoding="utf-8"), names, package,
                                          str(module)), encoding="utf-8")
    staged = Path(tmp) / f"{script.stem}_{package.rsplit('_', 1)[1]}.py"
    staged.write_text(rewrite_imports(script.read_text(encoding="utf-8"), names, package,
                                      str(script)), encoding="utf-8")
    return staged, root


def build_isolated_fmu(script: Path, helpers: Iterable[Path], model: str, dest: Path,
                       model_code: str = "compiled", **options) -> Path:
    """Build ``script`` with pythonfmu, its ``helpers`` vendored (:func:`stage_isolated`).

    pythonfmu imports the slave in this process while building and leaves it (and the
    staging folder) in ``sys.modules``/``sys.path``; both are removed again, so an FMU
    loaded later in this process imports its own shipped copy. ``model_code``
    ``"compiled"``: the vendored ``components`` get their compiled modules
    (:mod:`puma_cosim.building.model_code`; plain Python, with one warning, where that
    cannot be done here). Modules of that name
    already loaded (from an FMU of the same sources run in this process, whose folder
    may be gone) are dropped before building; their users keep the module objects.
    """
    def forget(script_module: str, package_name: str) -> None:
        for name in list(sys.modules):
            if name in (script_module, package_name) or name.startswith(package_name + "."):
                del sys.modules[name]

    with temporary("pumacosim-build") as tmp:
        staged, package = stage_isolated(script, helpers, model, Path(tmp))
        if model_code == "compiled" and (package / "components").is_dir():
            add_extensions(package / "components")
        path_before = list(sys.path)
        forget(staged.stem, package.name)
        try:
            fmu = FmuBuilder.build_FMU(staged, dest=dest, project_files=[package], **options)
        finally:
            sys.path[:] = path_before
            forget(staged.stem, package.name)
    return Path(fmu)


def _finish_fmu(fmu: Path, model: str) -> None:
    """Complete the model description, ship pythonfmu without its eager builder import,
    and add the bytecode of every shipped module."""
    with zipfile.ZipFile(fmu) as src:
        entries = [(info, src.read(info)) for info in src.infolist()]
    for k, (info, data) in enumerate(entries):
        if info.filename == "modelDescription.xml":
            entries[k] = (info, complete_model_description(data, RANGES.get(model, {})))
        elif info.filename == "resources/pythonfmu/__init__.py":
            entries[k] = (info, runtime_pythonfmu_init(data))
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as dst:
        for info, data in entries:
            dst.writestr(info, data)
        for name, pyc in bytecode(entries):
            dst.writestr(name, pyc)


_EAGER_BUILDER = b"from .builder import FmuBuilder\n"
_LAZY_BUILDER = b'''

def __getattr__(name):  # puma-cosim: the FMU builder is imported when asked for, not here
    if name == "FmuBuilder":
        from .builder import FmuBuilder
        return FmuBuilder
    raise AttributeError(f"module 'pythonfmu' has no attribute {name!r}")
'''


def runtime_pythonfmu_init(source: bytes) -> bytes:
    """pythonfmu's ``__init__.py`` as an FMU ships it: the same names, the builder loaded
    on first use. The builder's imports (argparse, logging, xml.dom, ...) cost 20-35 ms
    in a fresh process, and a slave never needs it. Unchanged if the line is not there."""
    if _EAGER_BUILDER not in source:
        return source
    return source.replace(_EAGER_BUILDER, b"") + _LAZY_BUILDER


def bytecode(entries) -> list[tuple[str, bytes]]:
    """``(archive name, checked-hash .pyc)`` for each ``resources/**.py`` in ``entries``.

    An FMU is extracted to a fresh folder for every run, where Python would compile
    every module again (about 25 ms for a slave with ``components``). Hash-based pycs
    (PEP 552) are valid wherever the source is unchanged, whatever the file times.
    """
    import importlib.util
    import py_compile

    out = []
    with temporary("pumacosim-pyc") as tmp:
        for info, data in entries:
            name = info.filename
            if not (name.startswith("resources/") and name.endswith(".py")):
                continue
            source = Path(tmp, name)
            source.parent.mkdir(parents=True, exist_ok=True)
            source.write_bytes(data)
            cached = Path(importlib.util.cache_from_source(str(source)))
            py_compile.compile(str(source), cfile=str(cached), dfile=name, doraise=True,
                               invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
            out.append((cached.relative_to(tmp).as_posix(), cached.read_bytes()))
    return out


FMI_VERSIONS = (2, 3)
"""The FMI versions the FMUs are built as (2: the default)."""


def build_fmu(model: str, out_dir: Path, native: bool = True, python: str = "stdlib",
              fmi_version: int = 2, model_code: str = "compiled") -> Path:
    """Build one FMU of :data:`FMUS` into ``out_dir``; returns its path. ``native=False``
    keeps pythonfmu's own Linux binary instead of the project's layer (for comparisons);
    ``python``: what of the stdlib the FMU carries (``stdlib``, ``traced``: install_shim);
    ``fmi_version`` 3: an FMI 3.0 Co-Simulation FMU (the same slave, through the layer's
    FMI 3.0 functions; it needs the layer, so a C compiler); ``model_code``: the hot
    modules of ``components`` compiled (default) or ``"python"`` (sources only)."""
    if model_code not in MODEL_CODE:
        raise BuildError(f"model code {model_code!r}: choose one of {', '.join(MODEL_CODE)}")
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"FMI version {fmi_version!r}: the FMUs are built as FMI 2.0 or 3.0")
    if fmi_version == 3 and not (native and shutil.which("cc")):
        raise BuildError("FMI 3.0 FMUs need the project's native layer: a C compiler 'cc' on PATH "
                         "(install gcc, e.g. 'apt-get install gcc')")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = build_isolated_fmu(
        FMU_SOURCES / FMUS[model], helper_sources(), model, out_dir / f"{model}.fmu",
        model_code=model_code, needsExecutionTool=False, canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    _finish_fmu(Path(fmu), model)
    if native and shutil.which("cc"):
        install_shim(fmu, python=python, fmi_version=fmi_version)
    elif native:
        logger.warning("no C compiler 'cc' on PATH: %s.fmu keeps pythonfmu's binary and "
                       "loads only in Python hosts (docs/native-hosts.md)", model)
    return Path(fmu)


def build_all(out_dir: Path, models: list[str] | None = None, native: bool = True,
              python: str = "stdlib", fmi_version: int = 2,
              model_code: str = "compiled") -> dict[str, Path]:
    """Build the FMUs named in ``models`` (default: every one whose source exists)."""
    names = models or [m for m, script in FMUS.items() if (FMU_SOURCES / script).exists()]
    return {name: build_fmu(name, out_dir, native, python, fmi_version, model_code)
            for name in names}


def source_digest() -> str:
    """A digest of everything an FMU is built from (sources, pythonfmu's version and the
    Python the FMUs carry)."""
    import hashlib

    import pythonfmu

    digest = hashlib.sha256(f"{pythonfmu.__version__} {sys.version} {sys.base_prefix} "
                            f"{model_code.compiler_version()}".encode())
    here = Path(__file__).resolve().parent
    roots = {"components": COMPONENTS, "fmu_src": FMU_SOURCES, "building": here,
             "master": FMI_RULES.parent}
    files = [*_source_files(COMPONENTS), *FMU_SOURCES.glob("*.py"),
             *(here / "native").rglob("*.[ch]"), FMI_RULES, *here.glob("*.py")]
    labelled = sorted((f"{name}/{path.relative_to(root).as_posix()}", path) for path in files
                      for name, root in roots.items() if path.is_relative_to(root))
    for label, path in labelled:     # the same digest in a checkout and an installed wheel
        digest.update(label.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cached_fmus_folder(cache_dir: Path | None = None, fmi_version: int = 2) -> Path:
    """Where :func:`cached_fmus` keeps the FMUs of the current sources: ``fmus-<digest>``
    (FMI 2.0) or ``fmus3-<digest>`` (FMI 3.0) in :func:`puma_cosim.cache.root` or
    ``cache_dir``."""
    from puma_cosim import cache

    root = Path(cache_dir) if cache_dir else cache.root()
    return root / f"fmus{'' if fmi_version == 2 else fmi_version}-{source_digest()}"


def fmus_built(folder: Path) -> bool:
    """Whether ``folder`` holds every FMU of :data:`FMUS` (a finished build)."""
    return all((Path(folder) / f"{model}.fmu").is_file() for model in FMUS)


def cached_fmus(cache_dir: Path | None = None, fmi_version: int = 2) -> Path:
    """The folder of FMUs built from the current sources, building them on first use.

    The cache lives in :func:`puma_cosim.cache.root` (or ``cache_dir``), one sub-folder
    per :func:`source_digest` (and FMI version: ``fmus-*`` 2.0, ``fmus3-*`` 3.0), so an
    edited source never runs stale.
    """
    folder = cached_fmus_folder(cache_dir, fmi_version)
    root = folder.parent
    remove_stale(root, "building")                  # builds killed before they finished
    if fmus_built(folder):
        return folder
    try:
        root.mkdir(parents=True, exist_ok=True)
        staging = temporary_folder("building", root)
    except OSError as error:
        raise BuildError(f"cannot write the FMU cache {root}: {error.strerror or error}; "
                         "set PUMA_COSIM_CACHE to a writable folder") from None
    try:
        build_all(staging, fmi_version=fmi_version)
        staging.rename(folder)
    except OSError:
        shutil.rmtree(staging, ignore_errors=True)
        if not folder.is_dir():
            raise
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return folder
