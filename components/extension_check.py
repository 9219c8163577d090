"""Compiled model code runs only while it matches its source.

The compiled modules (``<name>.cpython-*.so`` beside ``<name>.py``,
docs/performance.md) are listed in :data:`RECORD` with the SHA-256 of the source
each was compiled from. A module whose source has changed since (an edited
checkout), or that the record does not list, is imported from its source instead,
with one warning: a stale extension never runs.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import sys
import warnings
from pathlib import Path

RECORD = "compiled_sources.json"
"""``{module: sha256 of its source}``, written beside the extensions when they are built."""


def source_digest(path: Path) -> str:
    """SHA-256 of a source file, as the record holds it."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def stale_modules(folder: Path) -> list[str]:
    """The modules of ``folder`` with an extension that does not match its source."""
    folder = Path(folder)
    names = sorted({p.name.split(".", 1)[0] for p in folder.glob("*.cpython-*.so")})
    if not names:
        return []
    record = folder / RECORD
    known = json.loads(record.read_text(encoding="utf-8")) if record.is_file() else {}
    return [name for name in names if (folder / f"{name}.py").is_file()
            and known.get(name) != source_digest(folder / f"{name}.py")]


class _SourceFirst:
    """A finder that imports the named modules from their sources."""

    def __init__(self, sources: dict[str, Path]):
        self.sources = sources

    def find_spec(self, fullname, path=None, target=None):
        source = self.sources.get(fullname)
        return None if source is None else importlib.util.spec_from_file_location(
            fullname, source)


def prefer_fresh_sources(package: str, folder: Path) -> list[str]:
    """Import every stale module of ``package`` (in ``folder``) from its source; returns them."""
    stale = stale_modules(folder)
    if stale:
        warnings.warn(f"the compiled {', '.join(stale)} of {package} do not match their "
                      "sources: running the sources as plain Python (reinstall, e.g. "
                      "'pip install -e .', to compile them again)", stacklevel=3)
        sys.meta_path.insert(0, _SourceFirst({f"{package}.{name}": Path(folder) / f"{name}.py"
                                              for name in stale}))
    return stale
