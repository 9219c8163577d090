"""The scenarios' FMU cache of the CLI tests: built once per session, before any test, so
that no test's output holds the line that says they are being built."""
import pytest


@pytest.fixture(scope="session")
def scenario_cache(tmp_path_factory):
    """The cache folder (for ``PUMA_COSIM_CACHE``) with the scenarios' FMUs built."""
    from puma_cosim.building.builder import cached_fmus

    folder = tmp_path_factory.getbasetemp() / "cache"
    cached_fmus(folder)
    return folder
