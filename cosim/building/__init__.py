"""FMU building: the project's pythonfmu slaves as complete, isolated FMI 2.0 FMUs.

* ``builder``: build, vendor, complete the model description, cache;
* ``shim``: the native layer that makes the FMUs load in any host.
"""
