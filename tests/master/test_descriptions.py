"""Model descriptions validated once per content (puma_cosim.master.descriptions)."""
import shutil
import zipfile

import pytest

from puma_cosim.master import descriptions


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(descriptions, "_passed", None)      # a fresh process
    return tmp_path / "cache"


def validations(monkeypatch) -> list:
    """The FMUs fmpy is asked to validate, from now on."""
    asked = []
    validate = descriptions.validate

    def counting(fmu):
        asked.append(fmu)
        validate(fmu)

    monkeypatch.setattr(descriptions, "validate", counting)
    return asked


def test_a_description_that_passed_is_not_validated_again(cache, tiny_fmus, monkeypatch):
    asked = validations(monkeypatch)
    first = descriptions.read(tiny_fmus["Affine"])
    monkeypatch.setattr(descriptions, "_passed", None)      # the next process
    again = descriptions.read(tiny_fmus["Affine"])
    assert asked == [tiny_fmus["Affine"]]
    assert [(v.name, v.valueReference, v.start) for v in again.modelVariables] == [
        (v.name, v.valueReference, v.start) for v in first.modelVariables]
    assert (cache / descriptions.PASSED).read_text().count("\n") == 1


def test_a_changed_description_is_validated_and_an_invalid_one_every_time(cache, tiny_fmus,
                                                                          tmp_path, monkeypatch):
    descriptions.read(tiny_fmus["Affine"])
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(tiny_fmus["Affine"]) as src, zipfile.ZipFile(broken, "w") as out:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b"<ModelVariables>", b"<ModelVariables><Bogus/>")
            out.writestr(info, data)
    asked = validations(monkeypatch)
    for _ in range(2):
        with pytest.raises(Exception, match="Bogus"):
            descriptions.read(broken)
    assert asked == [broken, broken]
    assert (cache / descriptions.PASSED).read_text().count("\n") == 1


def test_without_a_writable_cache_every_read_validates(tmp_path, tiny_fmus, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(blocked / "cache"))
    monkeypatch.setattr(descriptions, "_passed", None)
    asked = validations(monkeypatch)
    descriptions.read(tiny_fmus["Counter"])
    monkeypatch.setattr(descriptions, "_passed", None)
    descriptions.read(tiny_fmus["Counter"])
    assert asked == [tiny_fmus["Counter"]] * 2


def test_the_file_of_digests_is_cut_back_to_its_last_entries(cache, monkeypatch):
    monkeypatch.setattr(descriptions, "KEEP", 3)
    for k in range(7):
        descriptions._remember(f"{k:032x}")
    kept = (cache / descriptions.PASSED).read_text().split()
    assert kept == [f"{k:032x}" for k in range(4, 7)]
