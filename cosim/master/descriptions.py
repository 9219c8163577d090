"""An FMU's model description, checked against the FMI schema once per content.

fmpy's ``read_model_description`` validates ``modelDescription.xml`` (and an FMI 3.0
``sources/buildDescription.xml``) against the schema of its FMI version (FMI 2.0.5
section 2.2, FMI 3.0.2 section 2.4) and then checks it further; the schema is loaded anew
for every file: 10-25 ms of each FMU a run loads, and importing fmpy takes 85 ms more.
The outcome depends only on those files' bytes and fmpy's code, so, like the extracted
FMUs, it is kept in the cache: the digests of the descriptions that passed
(:data:`PASSED`, one per line). A description seen to pass before is not validated
again, and fmpy is then not imported at all; the master reads every description itself
(:mod:`puma_cosim.master.model_description`). Descriptions that fail are not kept: they
fail, and say why, every time. Where the cache cannot be read or written, every file is
validated.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import zipfile
from pathlib import Path

from puma_cosim import cache
from puma_cosim.master import model_description
from puma_cosim.master.model_description import ModelDescription

PASSED = "model-descriptions-passed.txt"
"""The cache's file of the descriptions that passed fmpy's validation."""
VALIDATED = ("modelDescription.xml", "sources/buildDescription.xml")
"""The members fmpy validates (the second: FMI 3.0.2 section 2.5.1.3, FMI 3.0 only)."""
KEEP = 4096
"""Digests kept in :data:`PASSED`; beyond twice as many, the older are dropped."""

_passed: set[str] | None = None   # this process's reading of PASSED and what it added


def read(fmu: str | Path) -> ModelDescription:
    """The model description of the FMU archive ``fmu``, validated by fmpy unless this
    content passed before; what fmpy raises for a file that does not."""
    digest = hashlib.sha256(_validator())
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
        texts = {member: archive.read(member) for member in VALIDATED if member in names}
    for member, text in texts.items():
        digest.update(f"\0{member}\0".encode() + text)
    digest = digest.hexdigest()[:32]
    passed = _known()
    if digest not in passed:
        validate(fmu)
        passed.add(digest)
        _remember(digest)
    return model_description.parse(texts[VALIDATED[0]])


def validate(fmu: str | Path) -> None:
    """fmpy's validation of ``fmu``'s description (its exception if it fails)."""
    from fmpy import read_model_description

    read_model_description(str(fmu), validate=True)


@functools.cache
def _validator() -> bytes:
    """What identifies fmpy's validation: the bytes of the modules that validate (found,
    not imported)."""
    folder = Path(importlib.util.find_spec("fmpy").origin).parent
    return b"".join(hashlib.sha256((folder / name).read_bytes()).digest()
                    for name in ("__init__.py", "model_description.py", "validation.py"))


def _known() -> set[str]:
    global _passed
    if _passed is None:
        try:
            _passed = set((cache.root() / PASSED).read_text().split())
        except (OSError, ValueError):
            _passed = set()
    return _passed


def _remember(digest: str) -> None:
    """Append ``digest`` to :data:`PASSED` (one short write: processes appending at once do
    not mix their lines); the file cut back to its last :data:`KEEP` lines when it grows
    beyond twice as many."""
    path = cache.root() / PASSED
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            os.write(fd, f"{digest}\n".encode())
            size = os.fstat(fd).st_size
        finally:
            os.close(fd)
        if size > 2 * KEEP * (len(digest) + 1):
            from puma_cosim.files import write_atomic

            lines = path.read_text().split()
            write_atomic(path, "".join(f"{line}\n" for line in lines[-KEEP:]))
    except OSError:
        pass
