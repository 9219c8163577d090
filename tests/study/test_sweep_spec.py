"""``puma-cosim sweep --spec``: a Monte Carlo of the plant's parameters described by a
file, reproducible, through the real FMUs on a Dask cluster (a reduced version of the
shipped ``monte-carlo`` spec)."""
import csv
import json
from pathlib import Path

import pytest

from puma_cosim import cli
from puma_cosim.study import reference, sweep, sweep_spec

SHIPPED = sweep_spec.BUILTIN["monte-carlo"]


def reduced(tmp_path: Path, **changes) -> Path:
    """The shipped spec with fewer draws, one spread, a short run and two controllers."""
    text = SHIPPED.read_text()
    text = text.split("[[controllers]]")[0]
    values = {"samples": "3", "stop": "0.04", "step": "1e-3", "spreads": "[0.5]",
              "scenarios": '["paper-b"]', **changes}
    lines = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        lines.append(f"{key} = {values[key]}" if key in values else line)
    lines += ['[[controllers]]', 'name = "calm"', 'controller = "fuzzy"', 'variant = "calm"',
              '[[controllers]]', 'name = "pd"', 'controller = "pd"']
    path = tmp_path / "mc.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_shipped_spec_is_the_issues_monte_carlo():
    spec = sweep_spec.load("monte-carlo")
    assert spec.samples == 200 and spec.spreads == (0.5, 0.2)
    assert spec.scenarios == ("paper-a", "paper-b")
    assert [(c.name, c.controller, c.variant) for c in spec.cases] == [
        ("calm", "fuzzy", "calm"), ("extended", "fuzzy", "extended"), ("pd", "pd", "calm"),
        ("tuned", "fuzzy", "tuned")]
    assert set(spec.relative) == {f"plant.{n}" for n in (
        "mass", "Ixx", "Iyy", "Izz", "Ra", "La", "Jm", "Bm", "Km", "Kb", "gear")}


def test_the_draws_are_within_the_spread_paired_and_reproducible(project_fmus):
    fmu_dir = Path(project_fmus["PumaPlant"]).parent
    spec = sweep_spec.load("monte-carlo")
    nominal = sweep_spec.nominal(spec, fmu_dir)
    assert nominal["plant.mass[2]"] == 17.4 and nominal["plant.gear[1]"] == 62.55
    assert "plant.mass[1]" not in nominal          # zero: stays zero
    assert len(nominal) == 42
    runs = sweep_spec.plan(spec, fmu_dir)
    assert len(runs) == 2 * 2 * 4 * 200
    for r in runs[::97]:
        for name, value in r.varied.items():
            assert abs(value / nominal[name] - 1.0) <= r.labels["spread"] + 1e-12
    # the same plant for every controller and scenario; the 20 % plant the 50 % one scaled
    first = [r for r in runs if r.labels["draw"] == 7]
    assert len({tuple(r.varied.items()) for r in first if r.labels["spread"] == 0.5}) == 1
    wide, narrow = (next(r for r in first if r.labels["spread"] == s) for s in (0.5, 0.2))
    for name in nominal:
        assert (narrow.varied[name] / nominal[name] - 1) == pytest.approx(
            0.4 * (wide.varied[name] / nominal[name] - 1), abs=1e-12)
    assert [r.varied for r in sweep_spec.plan(spec, fmu_dir)] == [r.varied for r in runs]


@pytest.mark.parametrize("change, words", [
    ({"spreads": "[1.5]"}, "spreads must be fractions in (0, 1)"),
    ({"samples": "0"}, "samples must be a whole number >= 1"),
    ({"scenarios": '["paper-c"]'}, "scenarios must list built-in scenarios"),
    ({"seed": '"x"'}, "seed must be a whole number"),
])
def test_a_bad_spec_is_one_line_and_exit_2(tmp_path, capsys, change, words):
    path = reduced(tmp_path, **change)
    assert cli.main(["sweep", "--spec", str(path), "--out", str(tmp_path / "o")]) == 2
    # one line (beside the notice of a first build of the FMUs, if this run made them)
    err = [line for line in capsys.readouterr().err.splitlines()
           if "building the FMUs" not in line]
    assert len(err) == 1 and words in err[0]
    assert not (tmp_path / "o").exists()


def test_spec_and_other_options_exclude_each_other(tmp_path, capsys):
    assert cli.main(["sweep", "paper-a", "--spec", "monte-carlo"]) == 2
    assert cli.main(["sweep", "--spec", "monte-carlo", "--grid", "controller.rate=1,2"]) == 2
    assert cli.main(["sweep", "--spec", "nope"]) == 2
    err = capsys.readouterr().err
    assert "--spec describes the whole sweep: give no SCENARIO" in err
    assert "give no --grid" in err
    assert "--spec nope: no such file, and not a built-in spec (monte-carlo)" in err


def test_a_reduced_monte_carlo_runs_the_fmus_on_dask(tmp_path, capsys):
    out = tmp_path / "mc"
    code = cli.main(["sweep", "--spec", str(reduced(tmp_path)), "--workers", "2",
                     "--out", str(out)])
    assert code == 0
    with open(out / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and {r["case"] for r in rows} == {"calm", "pd"}
    assert all(r["status"] == "ok" and r["steps"] == "40" for r in rows)
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["runs"] == 6 and summary["failed"] == 0
    assert [(g["case"], g["runs"]) for g in summary["groups"]] == [("calm", 3), ("pd", 3)]
    assert (out / "cdf_50.png").stat().st_size > 1000
    text = (out / "summary.md").read_text()
    assert "| +-50 % | B | calm | 3 (0) |" in text
    assert "| +-50 % | pd | 3/3 | 3 |" in text       # the plants: feasible, PD loop stable
    assert len(summary["plants"]) == 3
    # a row is the FMUs' run of the drawn plant: the in-process loop of its values agrees
    row = rows[1]
    drawn = {k.removeprefix("param:"): float(v) for k, v in row.items()
             if k.startswith("param:")}
    lp = reference.loop("paper-b", "fuzzy", drawn, "calm", 1e-3, "jacobi")
    from puma_cosim.study import metrics
    m = metrics.tracking_metrics(reference.simulate(lp, 1e-3, stop=0.04, interval=1))
    assert float(row["steady_state_max_error_m"]) == pytest.approx(
        m["steady_state_max_error_m"], rel=1e-9)
    nominal = metrics.tracking_metrics(reference.simulate(
        reference.loop("paper-b", "fuzzy", None, "calm", 1e-3), 1e-3, stop=0.04, interval=1))
    assert m["steady_state_max_error_m"] != pytest.approx(nominal["steady_state_max_error_m"],
                                                          rel=1e-6)   # the draw mattered
    # the same spec again into the same folder: the same rows
    assert cli.main(["sweep", "--spec", str(reduced(tmp_path)), "--workers", "1",
                     "--out", str(out)]) == 0
    with open(out / "sweep.csv") as f:
        again = list(csv.DictReader(f))
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("wall_time_s", "worker_pid")}
                        for r in rs]   # noqa: E731
    assert strip(again) == strip(rows)
