"""Whole files or none: every file puma-cosim writes for later reading is written here.

A file is written to ``NAME.part`` in its own folder and renamed over ``NAME`` in one
``os.replace``: a reader (or a crash) never sees half a file, and when writing fails the
``.part`` file is removed and the previous ``NAME`` is left as it was.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """``with replacing(path) as part:`` write ``part``; on success it becomes ``path``."""
    path = Path(path)
    part = path.with_name(path.name + ".part")
    try:
        yield part
        os.replace(part, path)
    except BaseException:
        part.unlink(missing_ok=True)
        raise


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` whole (module docstring)."""
    with replacing(path) as part:
        part.write_bytes(data.encode() if isinstance(data, str) else data)
    return Path(path)
