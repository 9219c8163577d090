"""Shared fixtures: tiny pythonfmu FMUs built once per test session."""
from pathlib import Path

import pytest

from fmu_driver import Instance

TINY = Path(__file__).parent / "tiny_fmus"


@pytest.fixture(scope="session")
def tiny_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{"Counter" | "Affine" | "Faulty": path to the built .fmu}`` (sources in tests/tiny_fmus)."""
    from pythonfmu.builder import FmuBuilder

    dest = tmp_path_factory.mktemp("tiny_fmus")
    return {script.stem.capitalize(): FmuBuilder.build_FMU(script, dest=dest)
            for script in sorted(TINY.glob("*.py"))}


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory) -> dict[str, Path]:
    """The project's four FMUs, built once per session by ``cosim.building.builder.build_all``."""
    from cosim.building.builder import build_all

    return build_all(tmp_path_factory.mktemp("project_fmus"))


@pytest.fixture
def instance(project_fmus):
    """A factory ``instance(model, start_values=None)`` of initialized instances."""
    made: list[Instance] = []

    def make(model: str, start_values=None, initialize=True) -> Instance:
        inst = Instance(project_fmus[model], name=f"{model.lower()}{len(made)}")
        made.append(inst)
        return inst.start(start_values) if initialize else inst

    yield make
    for inst in made:
        try:
            inst.close()
        except Exception:
            pass
