"""Files and folders puma-cosim writes: whole files or none, and temporary folders that
do not outlive their process.

A file is written to ``NAME.part`` in its own folder and renamed over ``NAME`` in one
``os.replace``: a reader (or a crash) never sees half a file, and when writing fails the
``.part`` file is removed and the previous ``NAME`` is left as it was.

A temporary folder is named ``<prefix>-<pid>-<random>``: its owner removes it when done
(on success, error and the signals the CLI handles), and a folder whose process has died
(killed with SIGKILL, say) is removed by the next :func:`temporary_folder` of its prefix.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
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


def temporary_folder(prefix: str, parent: str | Path | None = None) -> Path:
    """A new folder ``<prefix>-<pid>-<random>`` in ``parent`` (default: the system's
    temporary folder), after removing the folders of ``prefix`` left by dead processes."""
    parent = Path(parent) if parent is not None else Path(tempfile.gettempdir())
    remove_stale(parent, prefix)
    return Path(tempfile.mkdtemp(prefix=f"{prefix}-{os.getpid()}-", dir=parent))


@contextlib.contextmanager
def temporary(prefix: str, parent: str | Path | None = None) -> Iterator[Path]:
    """``with temporary(prefix) as folder:`` a :func:`temporary_folder`, removed after."""
    folder = temporary_folder(prefix, parent)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def remove_stale(parent: str | Path, prefix: str) -> None:
    """Remove the ``<prefix>-<pid>-*`` folders in ``parent`` whose process is gone."""
    if sys.platform == "win32":      # os.kill(pid, 0) would terminate the process there
        return
    for folder in Path(parent).glob(f"{prefix}-*-*"):
        pid = folder.name[len(prefix) + 1:].split("-", 1)[0]
        if pid.isdigit() and not _alive(int(pid)) and folder.is_dir():
            shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:         # someone else's process
        return True
    return True
