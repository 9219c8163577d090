"""The root of every error puma-cosim's ``cosim`` package raises.

===========================  ============================================  ==================
class                        raised when                                   module
===========================  ============================================  ==================
``CosimError``               (the root)                                    ``puma_cosim.errors``
``SspError``                 a system file cannot be read or written       ``puma_cosim.master.ssp``
``FmuFileError``             an FMU file is missing or unreadable          ``puma_cosim.master.fmi``
``SimulationError``          the system or the run settings are unusable   ``puma_cosim.master.execution``
``FmiCallError``             an FMI call answered Discard or worse         ``puma_cosim.master.fmi``
``BuildError``               an FMU or the shim cannot be built            ``puma_cosim.building``
``SweepError``               a sweep's spec is unusable                    ``puma_cosim.study.sweep``
``ReferenceSolutionError``   the monolithic reference cannot be computed   ``puma_cosim.study.reference``
``LockError``                an output folder is in use by another run     ``puma_cosim.cli.locking``
``UsageError``               bad input on the command line                 ``puma_cosim.cli.common``
===========================  ============================================  ==================

The model library ``components`` stands below ``cosim`` and knows nothing of it (it
travels inside the FMUs): its errors derive from ``components.errors.ModelError``.
"""


class CosimError(Exception):
    """Root of the errors of the ``cosim`` package."""


def one_line(text: str) -> str:
    """``text`` on one line: line breaks (e.g. taken from a file or a name) shown as
    ``\\r`` and ``\\n``."""
    return str(text).replace("\r", "\\r").replace("\n", "\\n")
