"""Extracted FMUs kept between runs: ``<cache>/fmu-<digest>/``, one folder per FMU content.

An FMU is a zip archive; a run needs its binary and its resources on disk
(FMI 2.0.5 section 2.3, FMI 3.0.2 section 2.5.1: the importer extracts the archive and
passes the resources folder to the instance). Extracting the three FMUs of a scenario
takes 50-60 ms, and the Python modules a slave imports from its resources are compiled
again in every fresh folder. So, as libcosim's persistent file cache does, a folder is
extracted once per FMU content and reused: its name is a digest of the members kept
(name, CRC-32 and size from the archive's central directory) and of which were kept
(``tag``), so a rebuilt FMU gets a new folder and an unchanged one its old one.

A folder is extracted under a temporary name in the cache and renamed into place, so
a folder of that name is complete; two processes extracting at once both finish and
one rename wins. The least recently used folders beyond :data:`KEEP` are removed. The
resources are read only (FMI 3.0.2 section 2.5.1.4); a slave's bytecode cache is
written beside its modules, as Python does. Where the cache cannot be written, the FMU
is extracted into a temporary folder for this run (``cached`` False).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Callable

from puma_cosim import cache
from puma_cosim.files import remove_stale, temporary_folder

KEEP = 32
"""Extracted FMUs kept in the cache (the least recently used beyond are removed)."""
PREFIX = "fmu-"
TEMPORARY = "pumacosim-fmu"
"""The prefix of the folders extracted into (``<prefix>-<pid>-<random>``), in the cache
until renamed, in the system's temporary folder where there is no cache."""


def extract(fmu: str, folder: str, include: Callable[[str], bool]) -> str:
    """Extract the members of the archive ``fmu`` that ``include`` keeps into ``folder``;
    an archive with a member named with a backslash, a drive or an absolute path is
    refused, as fmpy refuses it (the ZIP format's names: relative, forward slashes,
    APPNOTE section 4.4.17)."""
    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
        for member in names:
            if "\\" in member or ":" in member or member.startswith("/"):
                raise ValueError(f"{fmu}: illegal path {member!r} (a relative path with "
                                 "forward slashes is required)")
        archive.extractall(folder, members=[m for m in names if include(m)])
    return folder


def name(archive: zipfile.ZipFile, include: Callable[[str], bool], tag: str) -> str:
    """The folder name of the members of ``archive`` that ``include`` keeps: a digest of
    their names, CRC-32s and sizes and of ``tag``."""
    h = hashlib.sha256(tag.encode())
    for info in archive.infolist():
        if include(info.filename):
            h.update(f"\0{info.filename}\0{info.CRC:08x}\0{info.file_size}".encode())
    return PREFIX + h.hexdigest()[:20]


def extracted(fmu: str | Path, name: str, extract: Callable[[str, str], str]
              ) -> tuple[str, bool]:
    """The folder ``name`` (:func:`name`) of the cache, ``fmu`` extracted into it by
    ``extract(fmu, folder)`` if it is not there yet, and True; or, where the cache cannot
    be written, a temporary folder the caller removes, and False."""
    remove_stale(tempfile.gettempdir(), TEMPORARY)   # of dead runs with no cache
    root = cache.root()
    folder = root / name
    if folder.is_dir():
        try:
            os.utime(folder)              # recently used
        except OSError:
            pass
        return str(folder), True
    try:
        root.mkdir(parents=True, exist_ok=True)
        fresh = temporary_folder(TEMPORARY, root)
    except OSError:
        return _temporary(fmu, extract), False
    try:
        extract(str(fmu), str(fresh))
        os.rename(fresh, folder)
    except OSError:
        shutil.rmtree(fresh, ignore_errors=True)
        if not folder.is_dir():           # not another process's rename: cannot write
            return _temporary(fmu, extract), False
    except BaseException:
        shutil.rmtree(fresh, ignore_errors=True)
        raise
    prune(root)
    return str(folder), True


def _temporary(fmu, extract) -> str:
    folder = temporary_folder(TEMPORARY)
    try:
        return extract(str(fmu), str(folder))
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise


def prune(root: Path, keep: int = KEEP) -> None:
    """Remove the least recently used extracted FMUs beyond ``keep``."""
    try:
        folders = [(p.stat().st_mtime, p) for p in root.glob(PREFIX + "*") if p.is_dir()]
    except OSError:
        return
    for _, folder in sorted(folders, reverse=True)[keep:]:
        shutil.rmtree(folder, ignore_errors=True)
