"""Cython's pure-Python-mode names, for a Python without Cython.

The compiled modules of ``components`` (:data:`COMPILED`) are plain Python that
Cython compiles ahead of time (``puma-cosim build --model-code compiled``, and the
package's own build). Each starts with::

    try:
        import cython
    except ImportError:
        from . import cython_shim as cython

so that the same source runs where Cython is not installed (an FMU's carried Python,
``--model-code python``): the decorators return the function unchanged and the type
names are Python's own. ``compiled`` is False here; Cython makes it True at compile
time and drops the branches written for plain Python.
"""

compiled = False

double = float
bint = bool
int = int          # noqa: A001  (Cython's C int; a Python int here)
Py_ssize_t = int


def cfunc(function):
    """``@cython.cfunc``: a C function when compiled; unchanged here."""
    return function


def ccall(function):
    """``@cython.ccall``: a C method callable from Python too when compiled; unchanged here."""
    return function


def declare(kind=None, visibility=None):
    """``cython.declare(type, visibility=...)``: a typed attribute of an extension type
    when compiled; here the type's zero value (None for an object) as the class's default."""
    return kind() if kind in (float, bool, int) else None


def inline(function):
    """``@cython.inline``: inlined by the C compiler when compiled; unchanged here."""
    return function


def cclass(cls):
    """``@cython.cclass``: an extension type when compiled; unchanged here."""
    return cls

