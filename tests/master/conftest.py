"""The master's fixtures: the Modelica Reference FMUs (FMI 3.0), built once per session
from the sources vendored in tests/reference_fmus."""
import importlib.util
from pathlib import Path

import pytest

REFERENCE = Path(__file__).resolve().parents[1] / "reference_fmus"


def _builder():
    spec = importlib.util.spec_from_file_location("reference_fmus_build", REFERENCE / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def reference_build():
    """tests/reference_fmus/build.py as a module (``build_fmu``, ``description_only``)."""
    build = _builder()
    if build.compiler() is None:
        pytest.skip("no C compiler")
    return build


@pytest.fixture(scope="session")
def reference_fmus(reference_build, tmp_path_factory) -> dict[str, Path]:
    """``{model: path to its .fmu}`` of every vendored Reference FMU, one gcc call each."""
    dest = tmp_path_factory.mktemp("reference_fmus")
    return {model: reference_build.build_fmu(model, dest) for model in reference_build.MODELS}
