"""``puma-cosim``, the command line (docs/user-guide.md).

OpenBLAS runs on one thread unless ``OPENBLAS_NUM_THREADS`` says otherwise: the command
line's matrices are 3x3 to 20x20, where BLAS threads only cost their start (50-70 ms of
importing numpy here) and, in a sweep's workers, oversubscribe the cores.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # before numpy is imported

from puma_cosim.cli.common import EXIT_USAGE  # noqa: E402
from puma_cosim.cli.main import console, main, make_parser  # noqa: E402

__all__ = ["EXIT_USAGE", "console", "main", "make_parser"]
