"""The root of the errors of the model library (it knows nothing of ``cosim``, which has
its own root, ``cosim.errors.CosimError``: the library travels inside the FMUs alone)."""


class ModelError(Exception):
    """Root of the errors of ``components``."""
