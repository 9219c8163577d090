"""The cache of extracted FMUs (puma_cosim.master.extractions): one folder per content."""
from __future__ import annotations

import os
import zipfile
from pathlib import Path

import pytest

from puma_cosim.master import extractions


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(root))
    return root


def archive(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return path


class Extractor:
    """``extract(fmu, folder)`` that counts its calls."""

    def __init__(self):
        self.calls = 0

    def __call__(self, fmu: str, folder: str) -> str:
        self.calls += 1
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder, [n for n in z.namelist() if keep(n)])
        return folder


def keep(name: str) -> bool:
    return not name.startswith("documentation/")


def extracted(fmu: Path, tag: str, extract) -> tuple[str, bool]:
    """The cache's folder of ``fmu`` with the members ``keep`` keeps, as the master asks."""
    with zipfile.ZipFile(fmu) as z:
        name = extractions.name(z, keep, tag)
    return extractions.extracted(fmu, name, extract)


MEMBERS = {"modelDescription.xml": b"<fmi/>", "resources/a.py": b"x = 1\n",
           "documentation/index.html": b"<p/>"}


def test_one_folder_per_content_extracted_once(cache, tmp_path):
    fmu = archive(tmp_path / "a.fmu", MEMBERS)
    extract = Extractor()
    first, cached = extracted(fmu, "t", extract)
    again, cached_again = extracted(fmu, "t", extract)
    assert cached and cached_again and first == again and extract.calls == 1
    assert Path(first).parent == cache
    assert (Path(first) / "resources/a.py").read_bytes() == b"x = 1\n"
    assert not (Path(first) / "documentation").exists()
    assert [p.name for p in cache.iterdir()] == [Path(first).name], "no temporary left"


def test_a_changed_member_or_choice_is_another_folder(cache, tmp_path):
    extract = Extractor()
    base, _ = extracted(archive(tmp_path / "a.fmu", MEMBERS), "t", extract)
    changed = archive(tmp_path / "b.fmu", {**MEMBERS, "resources/a.py": b"x = 2\n"})
    other, _ = extracted(changed, "t", extract)
    tagged, _ = extracted(tmp_path / "a.fmu", "u", extract)
    assert len({base, other, tagged}) == 3 and extract.calls == 3
    assert (Path(other) / "resources/a.py").read_bytes() == b"x = 2\n"
    docs_only = archive(tmp_path / "c.fmu", {**MEMBERS, "documentation/index.html": b"<b/>"})
    assert extracted(docs_only, "t", extract)[0] == base, \
        "members left out do not count"


def test_an_unwritable_cache_extracts_into_a_temporary_folder(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path / "file" / "cache"))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", None)
    folder, cached = extracted(archive(tmp_path / "a.fmu", MEMBERS), "t", Extractor())
    assert not cached and Path(folder).parent == tmp_path / "tmp"
    assert (Path(folder) / "resources/a.py").is_file()


def test_a_failed_extraction_leaves_nothing(cache, tmp_path):
    def broken(fmu, folder):
        (Path(folder) / "half").write_text("")
        raise zipfile.BadZipFile("truncated")

    with pytest.raises(zipfile.BadZipFile):
        extracted(archive(tmp_path / "a.fmu", MEMBERS), "t", broken)
    assert list(cache.iterdir()) == []


def test_another_process_extracting_at_once_wins_the_rename(cache, tmp_path):
    """The folder appears while this process extracts: its own copy goes, the other's
    is used."""
    fmu = archive(tmp_path / "a.fmu", MEMBERS)
    name = extractions.name(zipfile.ZipFile(fmu), keep, "t")

    def racing(path, folder):
        Extractor()(path, str(cache / name))          # the other process, first
        return Extractor()(path, folder)

    folder, cached = extracted(fmu, "t", racing)
    assert cached and Path(folder) == cache / name
    assert sorted(p.name for p in cache.iterdir()) == [name]


def test_the_least_recently_used_beyond_keep_are_removed(cache):
    cache.mkdir()
    for k in range(5):
        folder = cache / f"{extractions.PREFIX}{k}"
        folder.mkdir()
        os.utime(folder, (1000.0 + k, 1000.0 + k))
    (cache / "fmus-other").mkdir()                    # not an extraction: kept
    extractions.prune(cache, keep=2)
    assert sorted(p.name for p in cache.iterdir()) == ["fmu-3", "fmu-4", "fmus-other"]
