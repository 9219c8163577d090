"""Nothing is left in the temporary folder: after a run, a validation, a failed FMU load
or a signal; and folders of processes that died (SIGKILL) are removed by the next run.

Each CLI process gets its own empty ``TMPDIR`` and is checked to leave it empty.
"""
import os
import signal
import subprocess
import sys
import time
import zipfile

import pytest

from puma_cosim.building.builder import cached_fmus
from puma_cosim.files import remove_stale, temporary_folder
from puma_cosim.master.ssp import Connection, System, write_ssp

CLI = [sys.executable, "-m", "puma_cosim.cli"]
DEAD_PID = 2 ** 22 + 12345          # above the kernel's pid_max: never a live process


@pytest.fixture(scope="module")
def chain_ssp(tiny_fmus, tmp_path_factory):
    system = System({"src": tiny_fmus["Counter"], "a1": tiny_fmus["Affine"]},
                    (Connection("src", "y", "a1", "u"),))
    return write_ssp(system, tmp_path_factory.mktemp("ssp") / "chain.ssp")


@pytest.fixture
def tmpdir_env(tmp_path):
    folder = tmp_path / "TMP"
    folder.mkdir()
    return folder, {**os.environ, "TMPDIR": str(folder)}


def cli(args, env, **kwargs):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          env=env, timeout=120, **kwargs)


@pytest.mark.parametrize("command", ["run", "validate"])
def test_run_and_validate_of_an_ssp_leave_nothing(chain_ssp, tmpdir_env, tmp_path, command):
    tmp, env = tmpdir_env
    args = [command, chain_ssp]
    if command == "run":
        args += ["--step", "0.1", "--stop", "1", "--no-figures", "--out", tmp_path / "o"]
    proc = cli(args, env)
    assert proc.returncode == 0, proc.stderr
    assert list(tmp.iterdir()) == []


def test_a_failed_fmu_load_leaves_nothing(tiny_fmus, tmpdir_env, tmp_path):
    """An FMU whose binary is not a shared library: the run fails, its folders go."""
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(tiny_fmus["Affine"]) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(item, b"not an ELF file" if item.filename.startswith("binaries/linux64/")
                          else data)
    ssp = write_ssp(System({"a": broken}), tmp_path / "broken.ssp")
    tmp, env = tmpdir_env
    proc = cli(["run", ssp, "--step", "0.1", "--stop", "1", "--no-figures",
                "--out", tmp_path / "o"], env)
    assert proc.returncode == 2 and "cannot load the FMU" in proc.stderr, proc.stderr
    assert list(tmp.iterdir()) == []


def test_sigterm_mid_run_leaves_nothing(chain_ssp, tmpdir_env, tmp_path):
    """With no cache to write (a file where it would be), the SSP's and the FMUs' folders
    are temporary ones: there while the run runs, gone after its SIGTERM."""
    tmp, env = tmpdir_env
    (tmp_path / "file").write_text("")
    env = {**env, "PUMA_COSIM_CACHE": str(tmp_path / "file" / "cache")}
    out = tmp_path / "o"
    proc = subprocess.Popen(CLI + ["run", str(chain_ssp), "--step", "1e-3", "--stop", "1e5",
                                   "--no-figures", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 30
    while not (out / "results.csv").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert list(tmp.iterdir()), "the run's folders exist while it runs"
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=30)
    assert proc.returncode == 143
    assert list(tmp.iterdir()) == []


def test_folders_of_dead_processes_are_removed_by_the_next_run(chain_ssp, tmpdir_env, tmp_path):
    tmp, env = tmpdir_env
    dead = [tmp / f"pumacosim-{kind}-{DEAD_PID}-x" for kind in ("ssp", "fmu")]
    alive = tmp / f"pumacosim-fmu-{os.getpid()}-x"        # this test process: alive
    for folder in (*dead, alive):
        (folder / "resources").mkdir(parents=True)
    proc = cli(["run", chain_ssp, "--step", "0.1", "--stop", "1", "--no-figures",
                "--out", tmp_path / "o"], env)
    assert proc.returncode == 0, proc.stderr
    assert list(tmp.iterdir()) == [alive]


def test_remove_stale_keeps_other_names_and_live_owners(tmp_path):
    keep = [tmp_path / "pumacosim-fmu-notapid-x", tmp_path / "other-1-x",
            temporary_folder("pumacosim-fmu", tmp_path)]
    for folder in keep[:2]:
        folder.mkdir()
    (tmp_path / f"pumacosim-fmu-{DEAD_PID}-y").mkdir()
    remove_stale(tmp_path, "pumacosim-fmu")
    assert sorted(tmp_path.iterdir()) == sorted(keep)


def test_a_build_killed_in_the_cache_is_tidied_away(scenario_cache):
    """cached_fmus on a cache with a dead build's staging folder (SIGKILL mid-build)."""
    cache = scenario_cache
    folder = cached_fmus(cache)
    stale = cache / f"building-{DEAD_PID}-abc"
    stale.mkdir()
    assert cached_fmus(cache) == folder and not stale.exists()
