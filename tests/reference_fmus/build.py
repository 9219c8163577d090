"""Build the vendored Modelica Reference FMUs (FMI 3.0 Co-Simulation) with gcc.

As the Reference FMUs' CMakeLists.txt does for ``FMI_VERSION=3``: one shared library per
model from ``<Model>/model.c``, ``src/fmi3Functions.c`` and ``src/cosimulation.c``,
compiled as CMake's default (empty) build type does, without optimization, with
``-DFMI_VERSION=3 -DDISABLE_PREFIX`` (the FMI functions without a model
prefix), ``-fvisibility=hidden`` (only the ``FMI3_Export`` functions are visible), the
warnings as errors and ``-static-libgcc``, with ``include/`` and the model's folder on
the include path; zipped with ``<Model>/FMI3.xml`` as ``modelDescription.xml`` and the
library as ``binaries/x86_64-linux/<Model>.so`` (FMI 3.0.2 section 2.5.1.4), and for
``Resource`` its ``resources/y.txt``.

    python tests/reference_fmus/build.py OUT_FOLDER [MODEL ...]
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

SOURCE = Path(__file__).resolve().parent
MODELS = ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Stair", "StateSpace",
          "VanDerPol")
"""The models with a ``model.c`` here (``Clocks`` has only its model description)."""
PLATFORM = "x86_64-linux"
CFLAGS = ("-shared", "-fPIC", "-DFMI_VERSION=3", "-DDISABLE_PREFIX",
          "-fvisibility=hidden", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
          "-static-libgcc")


def compiler() -> str | None:
    """gcc (or cc) on the PATH, if any."""
    return shutil.which("gcc") or shutil.which("cc")


def build_fmu(model: str, dest: Path) -> Path:
    """``dest/<model>.fmu``, compiled from the vendored sources (one compiler call)."""
    work = dest / f"{model}.build"
    library = work / "binaries" / PLATFORM / f"{model}.so"
    library.parent.mkdir(parents=True, exist_ok=True)
    folder = SOURCE / model
    proc = subprocess.run(
        [compiler(), *CFLAGS, "-I", str(SOURCE / "include"), "-I", str(folder),
         "-o", str(library), str(folder / "model.c"), str(SOURCE / "src" / "fmi3Functions.c"),
         str(SOURCE / "src" / "cosimulation.c"), "-lm"],
        capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"compiling the Reference FMU {model} failed:\n{proc.stderr}")
    fmu = dest / f"{model}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(folder / "FMI3.xml", "modelDescription.xml")
        archive.write(library, f"binaries/{PLATFORM}/{model}.so")
        for resource in sorted(folder.glob("*.txt")):
            archive.write(resource, f"resources/{resource.name}")
    shutil.rmtree(work)
    return fmu


def description_only(model: str, dest: Path, edit=None) -> Path:
    """``dest/<model>.fmu`` holding only the model description (``edit(text)`` applied):
    enough for what the master refuses before it loads a binary."""
    text = (SOURCE / model / "FMI3.xml").read_text()
    fmu = dest / f"{model}.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", edit(text) if edit else text)
    return fmu


if __name__ == "__main__":
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    for name in sys.argv[2:] or MODELS:
        print(build_fmu(name, out))
