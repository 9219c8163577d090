"""``puma-cosim``, the command line (docs/user-guide.md).

OpenBLAS runs on one thread unless ``OPENBLAS_NUM_THREADS`` says otherwise: the command
line's matrices are 3x3 to 20x20, where BLAS threads only cost their start (50-70 ms of
importing numpy here) and, in a sweep's workers, oversubscribe the cores.

The garbage collector is off while the command line's modules are imported (numpy,
the master), and what they made is then frozen out of it
(:func:`puma_cosim.cli.collector.paused`; 2 % of a one-step run's instructions).
"""
import os

from puma_cosim.cli import ending  # noqa: F401  (first: its exit handler runs last)
from puma_cosim.cli import collector

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # before numpy is imported

with collector.paused():
    from puma_cosim.cli.common import EXIT_USAGE
    from puma_cosim.cli.main import console, main, make_parser

__all__ = ["EXIT_USAGE", "console", "main", "make_parser"]
