"""The FMUs where the host's Python is another version: each instance's slave runs in a child
process with the FMU's own Python, every call forwarded (native/child_client.c).

The same host script (fmi_driver.py, on fmpy) runs under this interpreter in-process, under
this interpreter with ``PUMA_COSIM_FMU_PROCESS=child``, and under fmpy of the other Python
versions on this machine: values (as hex), statuses and messages must be equal.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

DRIVER = Path(__file__).with_name("fmi_driver.py")
H = 1e-3

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the linux64 layer")


def drive(python: str, action: str, child: bool = False, **args) -> dict:
    env = {**os.environ, "PUMA_COSIM_FMU_PROCESS": "child" if child else "auto"}
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([python, str(DRIVER), action, json.dumps(args)], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _other_pythons() -> list[Path]:
    """Interpreters of other CPython 3 versions (>= 3.9: fmpy's floor), newest first."""
    found = {}
    pyenv = Path(os.environ.get("PYENV_ROOT") or Path.home() / ".pyenv")
    for pattern in (f"{pyenv}/versions/3.*/bin/python3", "/usr/bin/python3.*", "/usr/local/bin/python3.*"):
        for exe in sorted(Path("/").glob(pattern.lstrip("/"))):
            proc = subprocess.run([str(exe), "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                                  capture_output=True, text=True)
            version = proc.stdout.strip()
            if proc.returncode == 0 and version != "%d.%d" % sys.version_info[:2] and \
                    tuple(map(int, version.split("."))) >= (3, 9):
                found.setdefault(version, exe)
    return [found[v] for v in sorted(found, key=lambda v: tuple(map(int, v.split("."))), reverse=True)]


@pytest.fixture(scope="session")
def other_fmpy() -> list[str]:
    """fmpy under up to two other Python versions (a venv each, kept in the cache folder)."""
    import fmpy

    from puma_cosim import cache

    made = []
    for exe in _other_pythons()[:2]:
        venv = cache.root() / "hosts" / f"fmpy-{exe.parent.parent.name}-{fmpy.__version__}"
        python = venv / "bin" / "python"
        if not python.exists():     # said once: pytest shows no output of a passing test
            print(f"\nbuilding fmpy {fmpy.__version__} for {exe} into {venv} (once, about 210 MB)",
                  file=sys.__stderr__, flush=True)
            subprocess.run([str(exe), "-m", "venv", "--clear", str(venv)], capture_output=True)
            pip = subprocess.run([str(python), "-m", "pip", "install", "-q", f"fmpy=={fmpy.__version__}"],
                                 capture_output=True, text=True) if python.exists() else None
            if pip is None or pip.returncode != 0:
                shutil.rmtree(venv, ignore_errors=True)
                continue
        made.append(str(python))
    if not made:
        pytest.skip("no other Python version (>= 3.9) with fmpy on this machine: nothing to host the FMUs")
    return made


def _system(project_fmus) -> list:
    return [[str(project_fmus["PumaPlant"]), "plant1"], [str(project_fmus["PumaPlant"]), "plant2"],
            [str(project_fmus["FuzzyController"]), "fuzzy"], [str(project_fmus["CircleTrajectory"]), "circle"]]


@pytest.fixture(scope="module")
def in_process(project_fmus) -> dict:
    out = drive(sys.executable, "run", instances=_system(project_fmus), steps=6, h=H, nan_at=4)
    assert out.pop("children") == 0
    return out


def test_other_python_versions_get_the_same_values(other_fmpy, project_fmus, in_process):
    for python in other_fmpy:
        out = drive(python, "run", instances=_system(project_fmus), steps=6, h=H, nan_at=4)
        assert out.pop("children") == 4, python       # one child per instance
        assert out == in_process, python


def test_child_process_in_this_python_gives_the_same_values(project_fmus, in_process):
    out = drive(sys.executable, "run", child=True, instances=_system(project_fmus), steps=6, h=H, nan_at=4)
    assert out.pop("children") == 4
    assert out == in_process
    assert "input v[1] is nan" in " ".join(out["messages"]) and "status 3" in out["error"]


def test_states_through_the_child_process(project_fmus):
    fmu = str(project_fmus["PumaPlant"])
    here, child = drive(sys.executable, "states", fmu=fmu, h=H), drive(sys.executable, "states", child=True,
                                                                         fmu=fmu, h=H)
    assert child == here
    assert child["direct"] == child["restored"] == child["deserialized"]


def test_a_killed_child_is_fatal_with_a_message(project_fmus):
    out = drive(sys.executable, "kill-child", child=True, fmu=str(project_fmus["PumaPlant"]), h=H)
    assert "status 4" in out["error"]                 # fmi2Fatal
    text = " ".join(out["messages"])
    assert f"the slave process (pid {out['pid']}" in text and "killed by signal 9" in text


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")   # a zombie has ended
    except FileNotFoundError:
        return True


def _all_gone(pids: list[int], within: float = 5.0) -> bool:
    """Whether every process of ``pids`` ends within ``within`` seconds."""
    deadline = time.monotonic() + within
    while not all(map(_gone, pids)) and time.monotonic() < deadline:
        time.sleep(0.02)
    return all(map(_gone, pids))


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_host_leaves_no_child(project_fmus, how):
    env = {**os.environ, "PUMA_COSIM_FMU_PROCESS": "child"}
    args = json.dumps({"fmu": str(project_fmus["PumaPlant"]), "h": H})
    host = subprocess.Popen([sys.executable, str(DRIVER), "hang", args], stdout=subprocess.PIPE, text=True,
                            env=env)
    try:
        started = json.loads(host.stdout.readline())
        assert len(started["children"]) == 1 and not _gone(started["children"][0])
    finally:
        host.send_signal(how)
        host.wait(timeout=10)
    assert _all_gone(started["children"])


def _line_within(stream, seconds: float) -> str:
    """The next line of ``stream``, or "" if none comes within ``seconds``."""
    import selectors

    with selectors.DefaultSelector() as selector:
        selector.register(stream, selectors.EVENT_READ)
        return stream.readline() if selector.select(seconds) else ""


def test_ctrl_c_is_for_the_host_not_its_children(project_fmus):
    """SIGINT to the host's process group (a Ctrl-C): the host goes on stepping its slave."""
    env = {**os.environ, "PUMA_COSIM_FMU_PROCESS": "child"}
    args = json.dumps({"fmu": str(project_fmus["PumaPlant"]), "h": H})
    host = subprocess.Popen([sys.executable, str(DRIVER), "hang", args], stdout=subprocess.PIPE, text=True,
                            env=env, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:  # SIG_DFL: a shell's background job starts with SIGINT ignored, and Python keeps that
        started = json.loads(host.stdout.readline())
        time.sleep(0.2)
        os.killpg(host.pid, signal.SIGINT)
        after = json.loads(_line_within(host.stdout, 60))
        assert host.wait(timeout=10) == 0
    finally:
        if host.poll() is None:
            host.kill()
    assert after["after_interrupt"] and all(float.fromhex(x) == float.fromhex(x) for x in after["after_interrupt"])
    assert _all_gone(started["children"])


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_this_master_with_every_slave_in_a_child_gives_the_same_rows(tmp_path, algorithm):
    """Scenario A through puma-cosim run, in-process and with the slaves in children."""
    rows = {}
    for place in ("auto", "child"):
        out = tmp_path / place
        proc = subprocess.run([sys.executable, "-m", "puma_cosim.cli", "run", "paper-a", "--stop", "0.05",
                               "--algorithm", algorithm, "--no-figures", "--out", str(out)],
                              capture_output=True, text=True, timeout=300,
                              env={**os.environ, "PUMA_COSIM_FMU_PROCESS": place})
        assert proc.returncode == 0, proc.stderr
        rows[place] = (out / "results.csv").read_text()
    assert rows["child"] == rows["auto"] and rows["auto"].count("\n") > 40
