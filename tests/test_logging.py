"""One logging story: the library's messages (the FMUs' log, the master's reports,
build notices, the CLI's warnings) go to the ``logging`` logger ``puma_cosim`` and its
children, never to stderr directly, so a library user routes or silences them; the CLI
prints them as it always has (tests/cli)."""
import logging

from puma_cosim.building import builder
from puma_cosim.master import Connection, RunStatus, Simulation, System


def faulty_run(tiny_fmus, **params):
    """src (Counter) -> f (Faulty: discards the step from 0.5 s, with a log message)."""
    system = System({"src": tiny_fmus["Counter"], "f": tiny_fmus["Faulty"]},
                    (Connection("src", "y", "f", "u"),), {"f": params})
    return Simulation(system, 0.1, 1.0).run()       # the default log: logging


def test_the_library_has_a_null_handler_and_nothing_else():
    handlers = logging.getLogger("puma_cosim").handlers
    assert [type(h) for h in handlers] == [logging.NullHandler]


def test_a_library_user_captures_the_fmus_and_the_masters_messages(tiny_fmus, caplog):
    with caplog.at_level(logging.INFO, logger="puma_cosim"):
        result = faulty_run(tiny_fmus, discard_at=0.5)
    assert result.status is RunStatus.ENDED
    fmu = [r for r in caplog.records if r.name == "puma_cosim.fmu"]
    assert [(r.levelname, r.getMessage(), r.instance, r.status, r.category) for r in fmu] == [
        ("WARNING", "f: cannot step from t=0.5", "f", "DISCARD", "logStatusDiscard")]
    master = [r for r in caplog.records if r.name == "puma_cosim.master"]
    assert master == []      # the end is the run's result (status OK: DEBUG)
    with caplog.at_level(logging.DEBUG, logger="puma_cosim"):
        caplog.clear()
        faulty_run(tiny_fmus, discard_at=0.5)
    assert any(r.name == "puma_cosim.master" and r.levelname == "DEBUG"
               and r.getMessage().startswith("master: instance 'f' ended the simulation")
               for r in caplog.records)


def test_a_library_user_silences_the_fmus_by_level(tiny_fmus, caplog):
    caplog.set_level(logging.INFO, logger="puma_cosim")
    caplog.set_level(logging.ERROR, logger="puma_cosim.fmu")
    faulty_run(tiny_fmus, discard_at=0.5)
    assert not [r for r in caplog.records if r.name.startswith("puma_cosim")]


def test_a_library_user_captures_and_silences_build_notices(monkeypatch, tmp_path, caplog):
    """Without a C compiler an FMU keeps pythonfmu's binary, and the build says so."""
    monkeypatch.setattr(builder.shutil, "which", lambda name: None)
    monkeypatch.setattr(builder, "build_isolated_fmu", lambda *a, **k: tmp_path / "X.fmu")
    monkeypatch.setattr(builder, "_finish_fmu", lambda fmu, model: None)
    with caplog.at_level(logging.WARNING, logger="puma_cosim"):
        builder.build_fmu("PumaPlant", tmp_path)
    [record] = caplog.records
    assert (record.name, record.levelname) == ("puma_cosim.building.builder", "WARNING")
    assert record.getMessage().startswith("no C compiler 'cc' on PATH: PumaPlant.fmu keeps ")
    caplog.clear()
    with caplog.at_level(logging.ERROR, logger="puma_cosim.building"):
        builder.build_fmu("PumaPlant", tmp_path)
    assert caplog.records == []
