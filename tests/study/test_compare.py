"""puma_cosim.study.compare and ``puma-cosim compare``: the short version writes the tables."""

import json

import matplotlib.pyplot as plt
import numpy as np

from puma_cosim import cli
from puma_cosim.study import compare


def test_compare_quick_writes_tables(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = cli.main(["compare", "--quick", "--stop", "0.05", "--out", str(out)])
    assert code == 0
    data = json.loads((out / "compare.json").read_text())
    rows = {(r["scenario"], r["variant"]): r for r in data["runs"]}
    assert set(rows) == {(s, v) for s in ("paper-a", "paper-b")
                         for v in ("fuzzy", "extended", "pd")}
    assert all(r["status"] == "ok" and r["rms_error_m"] > 0 for r in rows.values())
    # every row is judged by its voltages, from every step (0.05 s: 500 steps)
    assert all(r["voltage_verdict"] in ("calm", "settling", "limit cycle")
               and len(r["voltage_step_rms_V"]) == 3 for r in rows.values())
    assert all(r["recovery_s"] is None for r in rows.values() if r["scenario"] == "paper-b")
    text = (out / "tables.md").read_text()
    assert "## scenario-a" in text and "PD (designed gains)" in text
    assert "n/a (the run ends before the pulse)" in text
    assert (out / "paper-a_task_error.png").is_file()
    assert (out / "paper-a_voltages.png").is_file() and (out / "paper-b_voltages.png").is_file()
    assert (out / "paper-a-fuzzy" / "results.csv").is_file()
    assert (out / "paper-b-extended" / "results.csv").is_file()    # named as run names it
    for name in ("paper-a_task_error", "paper-a_path", "paper-b_scaling", "paper-b_voltages"):
        assert plt.imread(out / f"{name}.png").shape[1] >= 840, name  # 7 in and more at 120 dpi


def test_unknown_variant_is_a_usage_error(tmp_path, capsys):
    assert cli.main(["compare", "--quick", "--variants", "nope", "--out", str(tmp_path)]) == 2


def test_replace_blocks_only_touches_the_marked_text():
    doc = "a\n<!-- BEGIN compare:x -->\nold\n<!-- END compare:x -->\nb\n"
    new = compare.replace_blocks(doc, {"x": "| t |", "y": "ignored"})
    assert new == "a\n<!-- BEGIN compare:x -->\n| t |\n<!-- END compare:x -->\nb\n"


def test_recovery_time():
    t = np.arange(0, 2.0005, 1e-3)
    data = np.zeros(len(t), dtype=[(n, "f8") for n in
                                   ["time"] + [f"plant.pos[{k}]" for k in (1, 2, 3)]
                                   + [f"trajectory.pos_ref[{k}]" for k in (1, 2, 3)]])
    data["time"] = t
    data["plant.pos[1]"] = np.where((t > 1.2) & (t < 1.45), 2e-3, 1e-4)
    assert abs(compare.recovery_time(data, 1.3) - 0.15) < 1.5e-3
    data["plant.pos[1]"] = 1e-4
    assert compare.recovery_time(data, 1.3) == 0.0
