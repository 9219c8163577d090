"""puma-cosim: FMI 2.0 and 3.0 co-simulation of task-space fuzzy control of a PUMA 560 arm.

Installed as ``puma_cosim`` (this folder), with ``puma_cosim.components`` (the model
library) and ``puma_cosim.fmu_src`` (the FMUs' slave scripts); docs/architecture.md.

Its messages (the FMUs' log, build notices, warnings) go to the ``logging`` logger
``puma_cosim`` and its children, which have no handler but a NullHandler: an application
routes or silences them as it configures ``logging`` (docs/user-guide.md, "Messages").
"""
import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())


def __getattr__(name: str):
    """``__version__``, read from the installed metadata when first asked for
    (importlib.metadata is not imported by a command that does not need it)."""
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        value = version("puma-cosim")
    except PackageNotFoundError:      # run from a checkout that was never installed
        value = "unknown"
    globals()["__version__"] = value
    return value
