"""A ``puma-cosim`` process ends once Python's exit handlers have run, without the C exit
handlers and library destructors after them (puma_cosim.cli.ending): those of FMU
libraries still loaded belong to the FMUs (pythonfmu's binary corrupts the heap there)."""
import shutil
import subprocess
import sys

import pytest

from puma_cosim.master.ssp import Connection, System, write_ssp

PROBE = r"""
#include <unistd.h>
__attribute__((destructor)) static void bye(void) { write(2, "C destructor ran\n", 17); }
"""
SCRIPT = """
import atexit, sys
from puma_cosim.cli import console, main
atexit.register(lambda: print("python exit handler ran", file=sys.stderr))
sys.argv = ["puma-cosim", "run", {ssp!r}, "--step", "0.1", "--stop", "0.5", "--no-figures",
            "--out", {out!r}]
console() if {console} else sys.exit(main())
"""


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler for the probe")
@pytest.mark.parametrize("through_console", [True, False])
def test_the_process_ends_after_pythons_exit_handlers_and_before_the_c_ones(
        tiny_fmus, tmp_path, through_console):
    (tmp_path / "probe.c").write_text(PROBE)
    probe = tmp_path / "probe.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-o", probe, tmp_path / "probe.c"], check=True)
    ssp = write_ssp(System({"src": tiny_fmus["Counter"], "a1": tiny_fmus["Affine"]},
                           (Connection("src", "y", "a1", "u"),)), tmp_path / "chain.ssp")
    code = SCRIPT.format(ssp=str(ssp), out=str(tmp_path / "out"), console=through_console)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**__import__("os").environ, "LD_PRELOAD": str(probe)},
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "python exit handler ran" in proc.stderr
    assert (tmp_path / "out" / "results.csv").is_file()
    # the probe's destructor: skipped after console(), run after a plain exit
    assert ("C destructor ran" in proc.stderr) is not through_console, proc.stderr
