"""The plain C FMI 2.0 hosts of the tests, compiled against the standard FMI 2.0 headers."""
import os
import subprocess
import sys
from pathlib import Path

from puma_cosim.building.shim import FMI2_HEADERS, FMI3_HEADERS

HERE = Path(__file__).parent


def compile_c_host(name: str, exe: Path, *flags: str) -> Path:
    """``tests/c_host/<name>.c`` compiled with gcc into ``exe``; no fused multiply-add, so
    the hosts' arithmetic matches Python's bit for bit."""
    subprocess.run(["gcc", "-O2", "-ffp-contract=off", "-Wall", *flags, "-I", str(FMI2_HEADERS),
                    "-I", str(FMI3_HEADERS),
                    "-o", str(exe), str(HERE / f"{name}.c"), "-ldl"], check=True)
    return exe


def clean_env() -> dict[str, str]:
    """The environment minus every hint of Python or of this venv (for a C host)."""
    drop = {"PYTHONPATH", "PYTHONHOME", "LD_PRELOAD", "LD_LIBRARY_PATH", "VIRTUAL_ENV"}
    env = {k: v for k, v in os.environ.items() if k not in drop}
    prefix = os.path.realpath(sys.prefix)
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "/usr/bin:/bin").split(os.pathsep)
                                  if p and not os.path.realpath(p).startswith(prefix))
    return env


def python_installations() -> list[str]:
    """Every Python installation on this machine: folders and loose files (libpython, python3*)."""
    import glob

    found = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    for pattern in ("/root/.pyenv", "/usr/lib/python3*", "/usr/local/lib/python3*", "/opt/python*",
                    "/usr/lib/x86_64-linux-gnu/libpython*", "/usr/bin/python*", "/usr/local/bin/python*"):
        found.update(os.path.realpath(p) for p in glob.glob(pattern))
    top = sorted(found)
    return [p for p in top if os.path.exists(p) and not any(p.startswith(q + "/") for q in top)]


def without_python(argv: list[str]) -> list[str]:
    """``argv`` run in a mount namespace where every Python installation is hidden (a tmpfs
    over each folder, /dev/null over each file): needs root and ``unshare``."""
    hide = []
    for path in python_installations():
        kind = "-t tmpfs tmpfs" if os.path.isdir(path) else "--bind /dev/null"
        hide.append(f"mount {kind} '{path}'")
    script = " && ".join([*hide, 'exec "$@"'])
    return ["unshare", "-m", "--propagation", "private", "sh", "-c", script, "sh", *argv]


def can_hide_python() -> bool:
    """Whether :func:`without_python` works here (root, unshare, mount)."""
    import shutil

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    probe = subprocess.run(without_python(["true"]), capture_output=True)
    return probe.returncode == 0
