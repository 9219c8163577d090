"""``puma-cosim run`` says which fuzzy set it took: the one derived for its step and
algorithm, in the closing line and in summary.json."""
import json

import pytest

from puma_cosim import cli
from puma_cosim.study import set_table


@pytest.fixture(autouse=True)
def fmu_cache(scenario_cache, monkeypatch):
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(scenario_cache))


@pytest.mark.parametrize("step, algorithm, table_step, words", [
    ("1e-3", "gauss-seidel", 1e-3, "derived for h = 1 ms under gauss-seidel"),
    ("4e-4", "jacobi", 5e-4, "derived for h = 0.5 ms under jacobi, the table's next larger "
                             "step"),
])
def test_the_run_names_the_set_it_took(tmp_path, capsys, step, algorithm, table_step, words):
    out = tmp_path / "run"
    code = cli.main(["run", "paper-a", "--variant", "extended", "--step", step,
                     "--algorithm", algorithm, "--stop", "0.02", "--no-figures",
                     "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    sets = set_table.lookup(table_step, algorithm).sets
    assert summary["variant"] == "extended" and summary["variant_basis"] == words
    assert summary["variant_values"] == sets.values("extended")
    printed = capsys.readouterr().out
    bounds = ", ".join(f"{b:g}" for b in sets.extended_scale_max)
    assert f"fuzzy set: extended, {words} (scale_max {bounds}; rate " in printed


def test_a_fixed_set_says_nothing_of_a_step(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", "paper-a", "--variant", "calm-1ms", "--stop", "0.01",
                     "--no-figures", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["variant_basis"] is None and summary["variant_values"]["scale_max[1]"] == 29.2
    assert "fuzzy set:" not in capsys.readouterr().out


def test_design_fuzzy_derives_the_sets_of_one_step(tmp_path, capsys):
    from puma_cosim.study import set_table

    out = tmp_path / "design"
    assert cli.main(["design-fuzzy", "--step", "2e-3", "--algorithm", "gauss-seidel",
                     "--out", str(out)]) == 0
    written = json.loads((out / "sets-gauss-seidel-h0.002.json").read_text())
    shipped = set_table.lookup(2e-3, "gauss-seidel").sets
    assert tuple(written["calm_scale_max"]) == shipped.calm_scale_max
    assert "| 2 ms | gauss-seidel | 33 |" in capsys.readouterr().out
    assert cli.main(["design-fuzzy", "--step", "5e-3", "--out", str(out)]) == 2
    assert "no set keeps 6 dB and 30 deg at h = 0.005 s under jacobi" in capsys.readouterr().err
