"""The installed wheel, outside the checkout: what users get.

The wheel is built from this checkout, installed alone into a folder (its dependencies
are this environment's), and run from another folder with only that install on the
path: it must build the FMUs from the installed package and run scenario A, and it must
install nothing but ``puma_cosim`` at the top level.
"""
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the wheel, the folder it is installed in)."""
    tmp = tmp_path_factory.mktemp("wheel")
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                            str(ROOT), "-w", str(tmp / "dist")], capture_output=True, text=True,
                           timeout=600)
    if build.returncode != 0:
        pytest.fail(f"pip wheel failed: {build.stderr[-2000:]}")
    wheel = next((tmp / "dist").glob("puma_cosim-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target",
                    str(tmp / "site"), str(wheel)], check=True, capture_output=True, timeout=300)
    return wheel, tmp / "site"


def test_the_wheel_installs_one_namespace_with_its_data(installed):
    wheel, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"puma_cosim", "-".join(wheel.name.split("-")[:2])
                                                + ".dist-info"}
    for data in ("puma_cosim/components/rules/paper_table2.json",
                 "puma_cosim/study/data/fuzzy_sets.json",
                 "puma_cosim/building/native/fmi2_api.c",
                 "puma_cosim/building/native/fmi2/fmi2Functions.h",
                 "puma_cosim/master/native/exchange.c", "puma_cosim/master/native/rows.c",
                 "puma_cosim/master/native/ryu/d2s.c", "puma_cosim/fmu_src/puma_plant.py"):
        assert data in names, data
    compiled = [n for n in names if n.startswith("puma_cosim/components/") and n.endswith(".so")]
    if compiled:                    # the model code, where this machine could compile it
        assert "puma_cosim/components/compiled_sources.json" in names
        assert not [n for n in names if n.startswith("puma_cosim/components/") and n.endswith(".c")]


def test_the_installed_package_builds_the_fmus_and_runs_scenario_a(installed, tmp_path):
    _, site = installed
    env = {**os.environ, "PYTHONPATH": str(site), "PUMA_COSIM_CACHE": str(tmp_path / "cache")}

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "puma_cosim.cli", *args], cwd=tmp_path,
                              env=env, capture_output=True, text=True, timeout=600)

    where = subprocess.run([sys.executable, "-c", "import puma_cosim; print(puma_cosim.__file__)"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, check=True)
    assert where.stdout.strip().startswith(str(site))      # not the checkout
    kernel = subprocess.run([sys.executable, "-c", "from puma_cosim.components import plant_kernel;"
                             " print(plant_kernel.__file__)"], cwd=tmp_path, env=env,
                            capture_output=True, text=True, check=True)
    compiled = list((site / "puma_cosim" / "components").glob("plant_kernel.*.so"))
    assert kernel.stdout.strip() == str(compiled[0] if compiled else
                                        site / "puma_cosim" / "components" / "plant_kernel.py")
    assert "do not match" not in kernel.stderr
    built = cli("build", "--out", "fmus")
    assert built.returncode == 0, built.stderr
    assert {"PumaPlant.fmu", "paper-a.ssp"} <= {p.name for p in (tmp_path / "fmus").iterdir()}
    run = cli("run", "paper-a", "--stop", "0.05", "--no-figures")
    assert run.returncode == 0, run.stderr
    summary = json.loads((tmp_path / "results" / "paper-a-t0.05" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["steps"] == 500
    assert cli("--version").stdout.startswith("puma-cosim ")
