"""Shared fixtures: tiny pythonfmu FMUs built once per test session."""
from pathlib import Path

import pytest

TINY = Path(__file__).parent / "tiny_fmus"


@pytest.fixture(scope="session")
def tiny_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{"Counter" | "Affine" | "Faulty": path to the built .fmu}`` (sources in tests/tiny_fmus)."""
    from pythonfmu.builder import FmuBuilder

    dest = tmp_path_factory.mktemp("tiny_fmus")
    return {script.stem.capitalize(): FmuBuilder.build_FMU(script, dest=dest)
            for script in sorted(TINY.glob("*.py"))}
