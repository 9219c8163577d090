"""Compiled model code runs only while it matches its source.

The compiled modules (``<name>.cpython-*.so`` beside ``<name>.py``,
docs/performance.md) are listed in :data:`RECORD` with a fingerprint of the source
each was compiled from (its length and CRC-32: zlib is in every FMU's Python, and
hashlib, without OpenSSL, may not be). A module whose source has changed since (an edited
checkout), or that the record does not list, is imported from its source instead,
with one warning: a stale extension never runs. ``PUMA_COSIM_MODEL_CODE=python`` in the
environment runs every source, without a warning (to compare, or to debug in Python).
"""

from __future__ import annotations

import importlib.util
import json
import os
import sys
import warnings
import zlib
from pathlib import Path

RECORD = "compiled_sources.json"
"""``{module: fingerprint of its source}``, written beside the extensions when they are built."""

SWITCH = "PUMA_COSIM_MODEL_CODE"
"""The environment variable that, set to ``python``, runs every source."""


def source_digest(path: Path) -> str:
    """The fingerprint of a source file the record holds: ``<length>-<CRC-32>``."""
    data = Path(path).read_bytes()
    return f"{len(data)}-{zlib.crc32(data):08x}"


def compiled_modules(folder: Path) -> list[str]:
    """The modules of ``folder`` that have an extension beside them."""
    return sorted({p.name.split(".", 1)[0] for p in Path(folder).glob("*.cpython-*.so")})


def write_record(folder: Path, names, sources: Path | None = None) -> Path:
    """Write :data:`RECORD` into ``folder`` for the modules ``names``, from their sources
    in ``sources`` (default ``folder``); returns its path."""
    sources = Path(sources or folder)
    record = {name: source_digest(sources / f"{name}.py") for name in names}
    path = Path(folder) / RECORD
    path.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return path


def stale_modules(folder: Path) -> list[str]:
    """The modules of ``folder`` with an extension that does not match its source."""
    folder = Path(folder)
    names = compiled_modules(folder)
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
    if os.environ.get(SWITCH) == "python":
        stale = compiled_modules(folder)
    else:
        stale = stale_modules(folder)
        if stale:
            warnings.warn(f"the compiled {', '.join(stale)} of {package} do not match their "
                          "sources: running the sources as plain Python (reinstall, e.g. "
                          "'pip install -e .', to compile them again)", stacklevel=3)
    if stale:
        sys.meta_path.insert(0, _SourceFirst({f"{package}.{name}": Path(folder) / f"{name}.py"
                                              for name in stale}))
    return stale
