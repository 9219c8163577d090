"""Build the project's FMUs from ``fmu_src/`` with pythonfmu, and complete them.

pythonfmu writes a model description without units and with an incomplete
``ModelStructure``; :func:`complete_model_description` adds the
``UnitDefinitions`` for every unit the variables use and the
``InitialUnknowns`` (every output). Each FMU carries the ``components``
package and ``slave_support`` in its resources.
"""

from __future__ import annotations

import shutil
import tempfile
import warnings
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from pythonfmu.builder import FmuBuilder

from .native_shim import install_shim

ROOT = Path(__file__).resolve().parent.parent
FMU_SOURCES = ROOT / "fmu_src"
COMPONENTS = ROOT / "components"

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
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
}


def complete_model_description(xml: bytes) -> bytes:
    """Add UnitDefinitions and ModelStructure/InitialUnknowns to ``xml``."""
    root = ET.fromstring(xml)
    variables = root.find("ModelVariables").findall("ScalarVariable")
    used = sorted({real.get("unit") for sv in variables
                   if (real := sv.find("Real")) is not None and real.get("unit")})
    unknown = [u for u in used if u not in UNITS]
    if unknown:
        raise ValueError(f"units without a definition in cosim/build.py: {unknown}")
    if used and root.find("UnitDefinitions") is None:
        units = ET.Element("UnitDefinitions")
        for name in used:
            ET.SubElement(ET.SubElement(units, "Unit", name=name), "BaseUnit",
                          {k: str(v) for k, v in UNITS[name].items()})
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, units)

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


def _stage(tmp: Path) -> list[Path]:
    """Copy what a slave imports (components, fmu_src/*_support.py) into ``tmp``."""
    staged = [Path(shutil.copytree(COMPONENTS, tmp / "components",
                                   ignore=shutil.ignore_patterns("__pycache__", "*.pyc")))]
    for support in sorted(FMU_SOURCES.glob("*_support.py")):
        staged.append(Path(shutil.copy2(support, tmp / support.name)))
    return staged


def _rewrite_model_description(fmu: Path) -> None:
    with zipfile.ZipFile(fmu) as src:
        entries = [(info, src.read(info)) for info in src.infolist()]
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as dst:
        for info, data in entries:
            if info.filename == "modelDescription.xml":
                data = complete_model_description(data)
            dst.writestr(info, data)


def build_fmu(model: str, out_dir: Path) -> Path:
    """Build one FMU of :data:`FMUS` into ``out_dir``; returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="puma_cosim_build_") as tmp:
        staged = _stage(Path(tmp))
        fmu = FmuBuilder.build_FMU(
            FMU_SOURCES / FMUS[model], dest=out_dir / f"{model}.fmu", project_files=staged,
            needsExecutionTool=False, canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    _rewrite_model_description(Path(fmu))
    if shutil.which("cc"):
        install_shim(fmu)
    else:
        warnings.warn(f"no C compiler 'cc' on PATH: {model}.fmu is built without the native "
                      "shim and loads only in Python hosts (docs/native-hosts.md)")
    return Path(fmu)


def build_all(out_dir: Path, models: list[str] | None = None) -> dict[str, Path]:
    """Build the FMUs named in ``models`` (default: every one whose source exists)."""
    names = models or [m for m, script in FMUS.items() if (FMU_SOURCES / script).exists()]
    return {name: build_fmu(name, out_dir) for name in names}


def source_digest() -> str:
    """A digest of everything an FMU is built from (sources and pythonfmu version)."""
    import hashlib

    import pythonfmu

    digest = hashlib.sha256(pythonfmu.__version__.encode())
    for path in sorted([*COMPONENTS.rglob("*.py"), *COMPONENTS.rglob("*.json"),
                        *FMU_SOURCES.glob("*.py"), *(ROOT / "cosim" / "native").glob("*.c"),
                        Path(__file__), ROOT / "cosim" / "native_shim.py"]):
        digest.update(str(path.relative_to(ROOT)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cached_fmus(cache_dir: Path | None = None) -> Path:
    """The folder of FMUs built from the current sources, building them on first use.

    The cache lives in ``$PUMA_COSIM_CACHE`` (default ``~/.cache/puma-cosim``),
    one sub-folder per :func:`source_digest`, so an edited source never runs stale.
    """
    import os

    root = Path(cache_dir or os.environ.get("PUMA_COSIM_CACHE")
                or Path.home() / ".cache" / "puma-cosim")
    folder = root / f"fmus-{source_digest()}"
    if not all((folder / f"{model}.fmu").is_file() for model in FMUS):
        root.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix="building-", dir=root))
        build_all(staging)
        try:
            staging.rename(folder)
        except OSError:          # built meanwhile by another process: use theirs
            shutil.rmtree(staging, ignore_errors=True)
    return folder
