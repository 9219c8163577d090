"""Sweeps: the spec gives the right runs; a few runs on a local Dask cluster, one failing."""
import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from puma_cosim.study import sweep


def test_grid_and_monte_carlo_cross_and_are_reproducible():
    grid = sweep.parse_pairs(["controller.rate=0,5,20", "controller.d3=0.15,0.21"], "--grid")
    uniform = sweep.parse_pairs(["controller.a2=0.2,0.45"], "--uniform", 2)
    runs = sweep.make_runs("paper-b", grid=grid, uniform=uniform, samples=4, seed=3,
                           fixed={"plant.substeps": 2})
    assert len(runs) == 3 * 2 * 4 and [r.index for r in runs] == list(range(24))
    assert {(r.overrides["controller.rate"], r.overrides["controller.d3"]) for r in runs} == \
        {(a, b) for a in (0.0, 5.0, 20.0) for b in (0.15, 0.21)}
    assert all(0.2 <= r.overrides["controller.a2"] <= 0.45 for r in runs)
    assert all(r.overrides["plant.substeps"] == 2 for r in runs)
    again = sweep.make_runs("paper-b", grid=grid, uniform=uniform, samples=4, seed=3)
    assert [r.varied for r in again] == [r.varied for r in runs]
    step_grid = sweep.make_runs("paper-a", grid={"step": [1e-4, 1e-3]})
    assert [r.step for r in step_grid] == [1e-4, 1e-3] and step_grid[0].overrides == {}


@pytest.mark.parametrize("kwargs, message", [
    ({"uniform": {"controller.a2": [0.2, 0.4]}}, "--monte-carlo"),
    ({"samples": 3}, "--uniform"),
    ({"samples": 2, "uniform": {"controller.a2": [0.5, 0.4]}}, "above"),
    ({"grid": {"controller.a2": [1.0]}, "samples": 2, "uniform": {"controller.a2": [0, 1]}},
     "both"),
])
def test_bad_specs_are_refused(kwargs, message):
    with pytest.raises(sweep.SweepError, match=message):
        sweep.make_runs("paper-a", **kwargs)


def test_bad_pairs_are_refused():
    for items in (["rate=1,2"], ["controller.rate"], ["controller.rate=a,b"]):
        with pytest.raises(sweep.SweepError):
            sweep.parse_pairs(items, "--grid")
    for text in ("1,,2", "1,2,", ",1", ""):
        with pytest.raises(sweep.SweepError, match=f"--grid 'controller.rate={text}': an empty "
                           r"value \(two commas, or one at an end\)"):
            sweep.parse_pairs([f"controller.rate={text}"], "--grid")
    with pytest.raises(sweep.SweepError, match="2 values"):
        sweep.parse_pairs(["controller.a2=1,2,3"], "--uniform", 2)


def test_sweep_on_a_local_cluster_records_a_failed_run_and_goes_on(project_fmus, tmp_path):
    fmu_dir = Path(project_fmus["PumaPlant"]).parent
    runs = sweep.make_runs("paper-a", stop=0.02, grid={"controller.mf_width": [1, 0, 2]})
    rows = sweep.execute(runs, fmu_dir, workers=2)
    assert [r["index"] for r in rows] == [0, 1, 2]
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]      # refused at initialization
    assert "universe half-widths" in rows[1]["message"]
    assert rows[0]["steps"] == 200 and rows[0]["rms_error_m"] > 0
    path = sweep.write_csv(rows, tmp_path / "sweep.csv")
    with open(path) as f:
        table = list(csv.DictReader(f))
    assert [t["status"] for t in table] == ["ok", "error", "ok"]
    assert float(table[2]["param:controller.mf_width"]) == 2
    # the chattering columns, from every step (0.02 s: the window is its second half)
    assert table[0]["voltage_verdict"] in ("calm", "settling", "limit cycle")
    assert all(float(table[0][f"voltage_step_rms_V[{k}]"]) >= 0 for k in (1, 2, 3))
    assert sweep.error_figure(rows, tmp_path / "e.png").is_file()


def test_a_run_whose_worker_dies_is_recorded_and_the_sweep_goes_on(project_fmus, monkeypatch):
    """A worker killed under its run: that run is recorded with Dask's KilledWorker (no
    retry: allowed-failures 0), the others run on the worker's successor. The results
    come without Future.result, whose Client.sync an interrupt can break with a traceback
    (distributed 2026.11's cancel callback, a NameError)."""
    import dask
    import distributed

    def not_here(*args, **kwargs):
        raise AssertionError("Future.result called")

    monkeypatch.setattr(distributed.Future, "result", not_here)

    fmu_dir = Path(project_fmus["PumaPlant"]).parent
    runs = sweep.make_runs("paper-a", stop=0.01, grid={"controller.rate": [0, 5, 7]})
    runs[0] = dataclasses.replace(runs[0], stop=60.0)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}), \
            sweep.dask_client(workers=1) as client:
        (pid,) = client.run(os.getpid).values()

        def kill_once_running():
            deadline = time.monotonic() + 60
            while not any(client.processing().values()) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.5)
            os.kill(pid, signal.SIGKILL)

        killer = threading.Thread(target=kill_once_running, daemon=True)
        killer.start()
        rows, stopped_by = sweep.gather(client, runs, fmu_dir)
        killer.join(timeout=60)
    assert stopped_by is None
    assert [(r["index"], r["status"]) for r in rows] == [(0, "exception"), (1, "ok"), (2, "ok")]
    assert rows[0]["message"].startswith("KilledWorker: ")
    assert rows[0]["param:controller.rate"] == 0 and rows[2]["steps"] == 100
    assert rows[1]["worker_pid"] != pid


def test_cli_sweep_writes_csv_summary_and_figure(tmp_path, monkeypatch, capsys):
    from puma_cosim import cli

    code = cli.main(["sweep", "paper-a", "--stop", "0.01", "--grid", "controller.rate=0,5",
                     "--workers", "1", "--out", str(tmp_path)])
    assert code == 0
    assert (tmp_path / "sweep.csv").is_file() and (tmp_path / "sweep.json").is_file()
    assert (tmp_path / "error_distribution.png").is_file()
    spread = json.loads((tmp_path / "sweep.json").read_text())["steady_state_max_error_m"]
    assert spread["median"] == pytest.approx((spread["min"] + spread["max"]) / 2, rel=1e-15)
    capsys.readouterr()
    # another spec into the same folder: refused, nothing touched; --force replaces it
    before = (tmp_path / "sweep.csv").read_bytes()
    again = ["sweep", "paper-a", "--stop", "0.01", "--grid", "controller.rate=0,5,7",
             "--workers", "1", "--out", str(tmp_path)]
    assert cli.main(again) == cli.EXIT_USAGE
    assert capsys.readouterr().err == (
        f"puma-cosim: error: --out {tmp_path} holds the results of another configuration "
        "(grid: ['controller.rate=0,5'] instead of ['controller.rate=0,5,7']); choose another "
        "--out, or --force to replace them\n")
    assert (tmp_path / "sweep.csv").read_bytes() == before
    assert cli.main(again + ["--force"]) == 0
    assert json.loads((tmp_path / "sweep.json").read_text())["runs"] == 3
    monkeypatch.chdir(tmp_path)
    assert cli.main(["sweep", "paper-a", "--monte-carlo", "2"]) == cli.EXIT_USAGE
    assert not (tmp_path / "results").exists()      # refused before anything is written


def test_the_local_cluster_prints_none_of_distributeds_errors(capfd):
    """An error distributed logs in a worker process (as its heartbeat does when the
    scheduler has just closed under an interrupted sweep) reaches no console: the sweep
    reports every run itself. Its critical messages still do."""
    import logging

    with sweep.dask_client(workers=1) as client:
        client.submit(lambda: logging.getLogger("distributed.worker").error(
            "an error of the worker's"), pure=False).result()
        client.submit(lambda: logging.getLogger("distributed.worker").critical(
            "a critical message of the worker's"), pure=False).result()
    err = capfd.readouterr().err
    assert "an error of the worker's" not in err
    assert "a critical message of the worker's" in err


@pytest.mark.parametrize("signum, code, group", [(signal.SIGINT, 130, True),
                                                 (signal.SIGTERM, 143, False)])
def test_an_interrupted_sweep_writes_the_finished_runs(tmp_path, signum, code, group):
    """Ctrl-C on a terminal reaches the whole process group (the workers too: they ignore
    it), a SIGTERM of a batch scheduler the sweep's process: the runs not finished are
    recorded as interrupted, the finished ones kept, and a line says so."""
    out = tmp_path / "s"
    proc = subprocess.Popen(
        [sys.executable, "-m", "puma_cosim.cli", "sweep", "paper-a", "--stop", "0.3",
         "--grid", "controller.rate=0,1,2,3,4,5,6,7", "--workers", "2", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))   # as on a terminal
    seen = []
    while not seen or " 2/8 runs" not in seen[-1]:
        seen.append(proc.stderr.readline())
        assert seen[-1], seen
    (os.killpg if group else os.kill)(proc.pid, signum)
    _, rest = proc.communicate(timeout=120)
    assert proc.returncode == code, rest
    name = signal.Signals(signum).name
    with open(out / "sweep.csv") as f:
        table = list(csv.DictReader(f))
    finished = [t for t in table if t["status"] != "interrupted"]
    assert len(table) == 8 and 2 <= len(finished) < 8
    assert all(t["status"] == "ok" and float(t["rms_error_m"]) > 0 for t in finished)
    assert all(t["message"] == f"interrupted by {name} before it finished"
               for t in table if t["status"] == "interrupted")
    summary = json.loads((out / "sweep.json").read_text())
    assert (summary["runs"], summary["ok"], summary["interrupted"], summary["stopped_by"]) == \
        (8, len(finished), 8 - len(finished), name)
    lines = rest.splitlines()
    assert f"{name}: stopping the sweep after {len(finished)} of 8 runs; writing them" in lines
    assert lines[-1] == (f"interrupted by {name} after {len(finished)} of 8 runs "
                         f"({len(finished)} ok), the other {8 - len(finished)} marked "
                         f"interrupted; results so far in {out / 'sweep.csv'}, "
                         f"{out / 'sweep.json'}")
    assert "Traceback" not in rest and not (out / ".lock").exists()
