"""Every error class of puma-cosim: its bases, the first its root, and its module.

==========================  ===========================  ============================================  ===========================
class                       bases, the root first        raised when                                   module, in ``puma_cosim``
==========================  ===========================  ============================================  ===========================
``CosimError``              Exception                    (the root of the ``cosim`` package)           ``errors``
``SspError``                CosimError, ValueError       a system file cannot be read or written       ``master.ssp``
``FmuFileError``            CosimError                   an FMU file is missing or unreadable          ``master.fmi``
``ModelDescriptionError``   CosimError, ValueError       a model description cannot be read            ``master.model_description``
``LibraryError``            CosimError, OSError          an FMU binary is missing or lacks a function  ``master.fmi_library``
``FmuProcessError``         CosimError                   ``$PUMA_COSIM_FMU_PROCESS`` is unknown        ``master.fmu_process``
``SimulationError``         CosimError                   the system or the run settings are unusable   ``master.run_result``
``FmiCallError``            CosimError                   an FMI call answered Discard or worse         ``master.fmi``
``RecordingError``          CosimError                   a results file cannot be written              ``master.recorders``
``BuildError``              CosimError, RuntimeError     an FMU or the shim cannot be built            ``building``
``ModelCodeUnavailable``    BuildError                   no Cython or C compiler for the model code    ``building.model_code``
``SweepError``              CosimError, ValueError       a sweep's spec is unusable                    ``study.sweep``
``ReferenceSolutionError``  CosimError                   the monolithic reference cannot be computed   ``study.reference``
``LockError``               CosimError                   an output folder is in use by another run     ``cli.locking``
``UsageError``              CosimError                   bad input on the command line                 ``cli.common``
``ModelError``              Exception                    (the root of the model library)               ``components.errors``
``NonFiniteError``          ModelError, ArithmeticError  a plant state or input is not finite          ``components.plant``
``WorkspaceError``          ModelError, ValueError       a position the arm cannot reach               ``components.kinematics``
==========================  ===========================  ============================================  ===========================

The model library ``components`` stands below ``cosim`` and knows nothing of it (it
travels inside the FMUs): its errors derive from its own root,
``components.errors.ModelError``. ``tests/test_architecture.py`` checks that this table
names every exception class the package defines, with its bases and module.
"""


class CosimError(Exception):
    """Root of the errors of the ``cosim`` package."""


def one_line(text: str) -> str:
    """``text`` on one line: line breaks (e.g. taken from a file or a name) shown as
    ``\\r`` and ``\\n``."""
    return str(text).replace("\r", "\\r").replace("\n", "\\n")
