"""A command imports only what it uses: matplotlib only to draw figures, dask only in
``sweep``, python-control only in the designs, fmpy only to validate a model description
not seen to pass before, the other commands' arguments not at all (docs/performance.md,
start-up)."""
import json
import subprocess
import sys

import pytest

HEAVY = ("matplotlib", "PIL", "dask", "distributed", "control", "scipy", "fmpy", "attrs",
         "importlib.metadata", "puma_cosim.study.plots", "puma_cosim.study.compare",
         "puma_cosim.study.compared", "puma_cosim.study.sweep_spec")
"""Also the modules only other commands' arguments need (cli.common.Commands)."""

PROBE = """\
import json, sys
{before}
from puma_cosim.cli import main
code = main({argv!r})
print(json.dumps([code, sorted(sys.modules)]))
"""


def imported(argv: list[str], env: dict, before: str = "") -> set[str]:
    """The modules loaded by ``puma-cosim ARGV`` in a fresh interpreter (its exit code
    0), with ``before`` run first."""
    proc = subprocess.run([sys.executable, "-c", PROBE.format(before=before, argv=argv)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    code, modules = json.loads(proc.stdout.splitlines()[-1])
    assert code == 0, proc.stderr
    return set(modules)


def heavy(modules: set[str]) -> list[str]:
    return sorted(m for m in modules if any(m == h or m.startswith(h + ".") for h in HEAVY))


@pytest.fixture
def env(scenario_cache, monkeypatch):
    """The scenarios' cache, their FMUs' descriptions known to pass validation."""
    import os

    from puma_cosim.building.builder import cached_fmus
    from puma_cosim.master import descriptions

    monkeypatch.setenv("PUMA_COSIM_CACHE", str(scenario_cache))
    monkeypatch.setattr(descriptions, "_passed", None)
    for fmu in cached_fmus(scenario_cache).glob("*.fmu"):
        descriptions.read(fmu)
    return dict(os.environ)


@pytest.mark.parametrize("args", [["--no-figures"], ["--stop", "1e-4"]],
                         ids=["no-figures", "one-step"])
def test_a_run_without_figures_imports_no_plotting_sweep_or_design_library(args, env,
                                                                            tmp_path):
    stop = [] if "--stop" in args else ["--stop", "0.01"]
    modules = imported(["run", "paper-a", *stop, *args, "--out", str(tmp_path / "o")], env)
    assert "puma_cosim.master" in modules          # it did run
    assert heavy(modules) == []


def test_validate_imports_no_plotting_sweep_or_design_library(built_ssp, env):
    assert heavy(imported(["validate", str(built_ssp)], env)) == []


def test_the_check_can_fail(env, tmp_path):
    """An eager import of the figures' module on the run path is caught."""
    modules = imported(["run", "paper-a", "--stop", "1e-4", "--out", str(tmp_path / "o")],
                       env, before="import puma_cosim.study.plots")
    assert "matplotlib" in heavy(modules) and "puma_cosim.study.plots" in heavy(modules)


@pytest.fixture(scope="module")
def built_ssp(tmp_path_factory, scenario_cache):
    """paper-a.ssp over the scenarios' cached FMUs."""
    from puma_cosim.building.builder import cached_fmus
    from puma_cosim.master.ssp import write_ssp
    from puma_cosim.study import scenarios

    folder = cached_fmus(scenario_cache)
    out = tmp_path_factory.mktemp("ssp") / "paper-a.ssp"
    return write_ssp(scenarios.system(scenarios.scenario("paper-a"), folder), out)
