"""FMU building: the project's pythonfmu slaves as complete, isolated FMI 2.0 FMUs.

* ``builder``: build, vendor, complete the model description, cache;
* ``shim``: the native layer that makes the FMUs load in any host;
* ``bundle``: the Python each FMU carries, made from the running interpreter;
* ``glibc_floor``: lowering the glibc symbol versions its binaries need.
"""
from puma_cosim.errors import CosimError


class BuildError(CosimError, RuntimeError):
    """An FMU or its native layer cannot be built here (no compiler, a failed compile, no
    shared libpython)."""
