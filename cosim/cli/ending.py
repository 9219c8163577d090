"""How a ``puma-cosim`` process ends: at once, once Python's own exit handlers have run.

Imported first by the command line, this module's exit handler is the last of them to
run (``atexit`` runs them in reverse order). Where :func:`end` gave the process its exit
code, the handler flushes the standard streams and ends the process there (``os._exit``),
without the C exit handlers and library destructors that would follow. Those include the
destructors of the FMU libraries still loaded, which belong to the FMUs: pythonfmu's
binary (0.7.0 here), for one, resets its interpreter state after its own static destructor
freed it, which corrupts the heap and aborts a run that went well
(``free(): corrupted unsorted chunks``). Everything Python cleans up at exit (temporary
folders, child processes, the handlers of ``atexit`` and ``weakref.finalize``) still
happens; Python's final teardown of its modules, which this command line has no use for,
does not.
"""
import atexit
import os
import sys

_code: list[int] = []


def end(code: int) -> None:
    """End the process with ``code`` (raises SystemExit, as ``sys.exit`` does)."""
    _code.append(code)
    sys.exit(code)


def _at_last() -> None:
    if not _code:                 # not ended by end(): the interpreter ends as usual
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):   # closed or replaced
            pass
    os._exit(_code[-1])


atexit.register(_at_last)
