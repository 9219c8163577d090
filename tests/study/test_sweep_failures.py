"""A sweep where some runs fail (issue 8, case 8): the others finish; the failed runs
are listed in sweep.csv with their status and error message.

Uses the public functions of ``puma_cosim.study.sweep`` run by run (``run_one``, as each Dask worker
does), so no cluster is started here; tests/study/test_sweep.py runs ``execute`` on a local
cluster with one failing run.
"""
import csv
import json
from pathlib import Path

from puma_cosim.study import sweep


def test_failed_runs_do_not_stop_the_others_and_are_listed_with_their_errors(
        project_fmus, tmp_path):
    fmu_dir = Path(project_fmus["PumaPlant"]).parent
    runs = sweep.make_runs("paper-a", stop=0.005, step=1e-4,
                           grid={"plant.La[1]": [4.8e-3, 1e-300, 4.8e-3],
                                 "controller.mf_width": [1.0, 0.0]})
    runs.append(sweep.Run(len(runs), "paper-a", "fuzzy", "calm", "jacobi", 1e-4, 0.005,
                          {"plant.no_such_parameter": 1.0}, {"case": 7}))
    rows = [sweep.run_one(run, str(fmu_dir)) for run in runs]
    by_status = {}
    for row in rows:
        by_status.setdefault(row["status"], []).append(row)
    # every run produced a row; the healthy ones (La = 4.8 mH, mf_width = 1) finished
    assert len(rows) == len(runs) == 7
    ok = by_status["ok"]
    assert [r["index"] for r in ok] == [0, 4] and all(r["steps"] == 50 for r in ok)
    assert all(r["rms_error_m"] > 0 for r in ok)
    failed = [r for r in rows if r["status"] != "ok"]
    assert {r["status"] for r in failed} == {"error", "exception"}
    for row in failed:
        assert row["message"], row
    assert any("universe half-widths must be finite and > 0, got 0.0" in r["message"]
               for r in failed)      # refused at initialization, in the FMU's own words
    assert any("plant.no_such_parameter" in r["message"] for r in failed)
    assert any("non-finite" in r["message"] and "t = 0.0" in r["message"] for r in failed)

    path = sweep.write_csv(rows, tmp_path / "sweep.csv")
    with open(path) as f:
        table = list(csv.DictReader(f))
    assert [t["status"] for t in table] == [r["status"] for r in rows]
    assert all(t["message"] == r["message"] for t, r in zip(table, rows))


def test_a_sweep_refuses_an_out_folder_in_use(tmp_path, capsys):
    import os

    from puma_cosim import cli
    from puma_cosim.cli.locking import OutLock

    with OutLock(tmp_path / "busy"):
        code = cli.main(["sweep", "paper-a", "--grid", "controller.rate=0,5",
                         "--out", str(tmp_path / "busy")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"is in use by another run (PID {os.getpid()}" in err[0]
    assert not (tmp_path / "busy" / "sweep.csv").exists()


def test_a_sweep_checks_every_runs_values_before_it_starts(tmp_path, capsys):
    """Names, types and the FMUs' declared ranges: one line, exit 2, nothing written."""
    from puma_cosim import cli

    out = tmp_path / "s"
    for grid, words in (("controller.rat=1,2", "instance 'controller' has no variable 'rat' "
                                               "(did you mean 'rate'?)"),
                        ("plant.substeps=1,0", "run 1 (plant.substeps=0.0): override for "
                                               "plant.substeps: 0 is below its minimum 1")):
        assert cli.main(["sweep", "paper-a", "--grid", grid, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
        assert not out.exists()


def test_a_sweep_of_an_ssp_file(project_fmus, tmp_path, capsys):
    from puma_cosim import cli
    from puma_cosim.study import scenarios
    from puma_cosim.master.ssp import write_ssp

    ssp = write_ssp(scenarios.system(scenarios.scenario("paper-a"),
                                     Path(project_fmus["PumaPlant"]).parent), tmp_path / "a.ssp")
    out = tmp_path / "sweep"
    assert cli.main(["sweep", str(ssp), "--stop", "0.005", "--grid", "controller.rate=0,5",
                     "--workers", "1", "--out", str(out)]) == 0
    with open(out / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert json.loads((out / "sweep.json").read_text())["scenario"] == "a.ssp"
    assert cli.main(["sweep", str(ssp), "--controller", "pd"]) == 2
