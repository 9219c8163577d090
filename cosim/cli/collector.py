"""The garbage collector kept out of the command line's start-up.

Importing modules (numpy, the master, the FMUs' own Python) makes many objects and
no garbage; the collector's runs meanwhile would traverse them all again and again, and
so would every later run of it. :func:`paused` turns it off for such a block and then
freezes what exists out of it (``gc.freeze``: the permanent generation).
"""
import contextlib
import gc


@contextlib.contextmanager
def paused():
    """The collector off in the block; what exists then frozen, the collector as before."""
    collecting = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if collecting:
            gc.enable()
