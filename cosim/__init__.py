"""puma-cosim: FMI 2.0 co-simulation of task-space fuzzy control of a PUMA 560 arm.

Installed as ``puma_cosim`` (this folder), with ``puma_cosim.components`` (the model
library) and ``puma_cosim.fmu_src`` (the FMUs' slave scripts); docs/architecture.md.
"""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("puma-cosim")
except PackageNotFoundError:      # run from a checkout that was never installed
    __version__ = "unknown"
