"""puma-cosim: FMI 2.0 co-simulation of task-space fuzzy control of a PUMA 560 arm.

Installed as ``puma_cosim`` (this folder), with ``puma_cosim.components`` (the model
library) and ``puma_cosim.fmu_src`` (the FMUs' slave scripts); docs/architecture.md.

Its messages (the FMUs' log, build notices, warnings) go to the ``logging`` logger
``puma_cosim`` and its children, which have no handler but a NullHandler: an application
routes or silences them as it configures ``logging`` (docs/user-guide.md, "Messages").
"""
import logging
from importlib.metadata import PackageNotFoundError, version

logging.getLogger(__name__).addHandler(logging.NullHandler())

try:
    __version__ = version("puma-cosim")
except PackageNotFoundError:      # run from a checkout that was never installed
    __version__ = "unknown"
