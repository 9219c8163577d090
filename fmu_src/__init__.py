"""The slave scripts of the project's FMUs, one per FMU, and what they share.

Installed as ``puma_cosim.fmu_src`` for ``puma_cosim.building.builder`` to read; never
imported in a host: a slave imports what its FMU ships beside it (``components``,
``slave_support``, ``fmi_rules``), under the FMU's own package name.
"""
