"""The figures' blanks kept between runs, in puma-cosim's cache (:func:`puma_cosim.cache.root`).

A blank (:class:`puma_cosim.study.plots.Blanks`) is a figure before its data: its axes,
their labels and spare ticks. Making one costs a drawing process 0.05-0.15 s, most of it
matplotlib's ticks; unpickled it costs a tenth of that. Each kind's blank is kept as
``figure-blanks/<kind>-<key>.pickle``, made as a blank of no run (no span, no title), so
any run can take it. The key names what a blank depends on: the versions of Python,
matplotlib and numpy, the source of :mod:`puma_cosim.study.plots`, and matplotlib's
settings (``rcParams``, which a ``matplotlibrc`` changes). A blank of another key is
never read, and is removed when its kind is next kept. A file that cannot be read, or
that names a class outside matplotlib, numpy, the figures' module and the few builtins
their pickles use, counts as missing.
"""
from __future__ import annotations

import hashlib
import io
import pickle
import sys
from pathlib import Path

from puma_cosim import cache
from puma_cosim.files import write_atomic

FOLDER = "figure-blanks"
"""The folder in puma-cosim's cache that holds the blanks."""

_MODULES = ("matplotlib", "mpl_toolkits", "numpy", "puma_cosim.study.plots")
_BUILTINS = {("builtins", "getattr"), ("builtins", "object"), ("collections", "OrderedDict"),
             ("functools", "partial"), ("copyreg", "_reconstructor")}


class _Unpickler(pickle.Unpickler):
    """Unpickles only the classes a blank is made of (module docstring)."""

    def find_class(self, module: str, name: str):
        if (module, name) in _BUILTINS or any(
                module == m or module.startswith(m + ".") for m in _MODULES):
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"a blank names {module}.{name}")


def key() -> str:
    """What a blank depends on (module docstring), as a digest."""
    import matplotlib as mpl
    import numpy as np

    from puma_cosim.study import plots

    settings = sorted((k, v) for k, v in dict.items(mpl.rcParams) if k != "backend")
    parts = (sys.implementation.cache_tag, mpl.__version__, np.__version__,
             hashlib.sha256(Path(plots.__file__).read_bytes()).hexdigest(), repr(settings))
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:24]


class BlankStore:
    """The blanks kept in ``folder`` (default: :data:`FOLDER` in the cache) for this
    process's matplotlib settings, as they are when it is made."""

    def __init__(self, folder: str | Path | None = None):
        self.folder = Path(folder) if folder is not None else cache.root() / FOLDER
        self.key = key()

    def path(self, kind: str) -> Path:
        """The file of the blank of ``kind`` for this key."""
        return self.folder / f"{kind}-{self.key}.pickle"

    def take(self, kind: str):
        """The kept blank of ``kind`` (its figure without a canvas: matplotlib pickles
        none), or None if there is none that can be read."""
        try:
            return _Unpickler(io.BytesIO(self.path(kind).read_bytes())).load()
        except Exception:             # none, unreadable, or not made of a blank's classes
            return None

    def keep(self, kind: str, blank) -> None:
        """Keep ``blank`` (not yet drawn on) as the blank of ``kind``, in place of any
        other; what cannot be kept (a folder that cannot be written) is not."""
        try:
            data = pickle.dumps(blank, protocol=pickle.HIGHEST_PROTOCOL)
            self.folder.mkdir(parents=True, exist_ok=True)
            write_atomic(self.path(kind), data)
            for other in self.folder.glob(f"{kind}-*.pickle"):
                if other != self.path(kind):
                    other.unlink(missing_ok=True)
        except Exception:
            pass
