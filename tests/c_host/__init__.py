"""The plain C FMI 2.0 hosts of the tests, compiled against the standard FMI 2.0 headers."""
import os
import subprocess
import sys
from pathlib import Path

from puma_cosim.building.shim import FMI2_HEADERS

HERE = Path(__file__).parent


def compile_c_host(name: str, exe: Path, *flags: str) -> Path:
    """``tests/c_host/<name>.c`` compiled with gcc into ``exe``; no fused multiply-add, so
    the hosts' arithmetic matches Python's bit for bit."""
    subprocess.run(["gcc", "-O2", "-ffp-contract=off", "-Wall", *flags, "-I", str(FMI2_HEADERS),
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
