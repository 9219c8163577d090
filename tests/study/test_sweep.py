"""Sweeps: the spec gives the right runs; a few runs on a local Dask cluster, one failing."""
import csv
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


def test_cli_sweep_writes_csv_summary_and_figure(tmp_path, monkeypatch, capsys):
    from puma_cosim import cli

    code = cli.main(["sweep", "paper-a", "--stop", "0.01", "--grid", "controller.rate=0,5",
                     "--workers", "1", "--out", str(tmp_path)])
    assert code == 0
    assert (tmp_path / "sweep.csv").is_file() and (tmp_path / "sweep.json").is_file()
    assert (tmp_path / "error_distribution.png").is_file()
    monkeypatch.chdir(tmp_path)
    assert cli.main(["sweep", "paper-a", "--monte-carlo", "2"]) == cli.EXIT_USAGE
    assert not (tmp_path / "results").exists()      # refused before anything is written
