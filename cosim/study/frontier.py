"""What the paper's 0.2 mm costs: the calm frontier, steady-state error against the
phase margin kept.

For each step of ``step_sets.FRONTIER_STEPS`` (0.1 ms, 1 ms) and each phase margin of
``FRONTIER_MARGINS`` (30, 20, 10, 5 deg) the calm set is derived as the scenarios' is
(``step_sets.derive`` under Jacobi: A2/A1, one bound per joint, the growth rate), but
keeping only that phase margin (the gain margin as it comes, the loop stable); both
scenarios then run in process (``reference.simulate``, the FMU runs' samples bit for
bit) for 2 s, every step measured: the steady-state maximum error beside the
voltages' step-to-step RMS change and verdict. The edge case: one bound of 650 for
every joint at 0.1 ms (A2/A1 = 33 ms, the calm-1ms set's), where joint 3's loop keeps
0.1 dB and 0 deg. ``puma-cosim frontier`` writes the table and the figure (and with
``--docs`` docs/reproduction.md's block and docs/figures/reproduction/frontier.png).
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from puma_cosim.study import metrics, reference, scenarios, step_sets

EDGE_BOUND = 650.0          # 1/rad, one bound for every joint
EDGE_STEP = 1e-4            # s
EDGE_RATIO = scenarios.DESIGN_RATIO


def _run(scenario: str, values: dict, h: float) -> dict:
    """One 2 s run of the calm-1ms set with ``values`` on top, at ``h`` under Jacobi."""
    overrides = {f"controller.{k}": v for k, v in values.items()}
    lp = reference.loop(scenario, "fuzzy", overrides, "calm-1ms", h, "jacobi")
    m = metrics.tracking_metrics(reference.simulate(lp, step=h, interval=1))
    return {"ss_max_m": m["steady_state_max_error_m"], "step_V": max(m["voltage_step_rms_V"]),
            "verdict": m["voltage_verdict"], "peak_V": m["peak_voltage_V"]}


def point(sets: step_sets.StepSets, label: str) -> dict:
    """The runs and margins of one frontier point."""
    values = sets.values("calm")
    margins = step_sets.margins_at(sets.calm_scale_max, sets.A2_ratio, sets.step_s)
    return {"label": label, "step_s": sets.step_s, "phase_margin_kept_deg":
            sets.phase_margin_deg, "A2_ratio": sets.A2_ratio,
            "scale_max": list(sets.calm_scale_max), "rate": sets.calm_rate,
            "margins": [list(m) for m in margins],
            "a": _run("paper-a", values, sets.step_s), "b": _run("paper-b", values, sets.step_s)}


def edge() -> dict:
    """The edge case: one bound of :data:`EDGE_BOUND` at :data:`EDGE_STEP`."""
    bounds = (EDGE_BOUND,) * 3
    rate = step_sets.growth_rate(bounds)
    values = {"A2_ratio": EDGE_RATIO, "rate": rate,
              **{f"scale_max[{k}]": EDGE_BOUND for k in (1, 2, 3)}}
    margins = step_sets.margins_at(bounds, EDGE_RATIO, EDGE_STEP)
    return {"label": f"edge: one bound {EDGE_BOUND:g}", "step_s": EDGE_STEP,
            "phase_margin_kept_deg": min(p for _, p in margins), "A2_ratio": EDGE_RATIO,
            "scale_max": list(bounds), "rate": rate, "margins": [list(m) for m in margins],
            "a": _run("paper-a", values, EDGE_STEP), "b": _run("paper-b", values, EDGE_STEP)}


def frontier(log=None) -> list[dict]:
    """Every point of the frontier, then the edge case."""
    rows = []
    for sets in step_sets.frontier():
        if log:
            log(f"frontier: h = {sets.step_s:g} s, phase margin {sets.phase_margin_deg:g} deg")
        rows.append(point(sets, f"{sets.phase_margin_deg:g} deg"))
    if log:
        log("frontier: the edge case")
    rows.append(edge())
    return rows


def table(rows: list[dict]) -> str:
    """The frontier as Markdown: margins kept and reached, bounds, error and chattering."""
    mm = lambda x: metrics.millimetres(1e3 * x)   # noqa: E731
    lines = ["| h | phase margin kept | A2/A1 [ms] | scale_max[1..3] | rate [1/s] | margins "
             "reached, joint 1; 2; 3 (dB / deg) | A: steady-state max [mm] | A: voltages | "
             "B: steady-state max [mm] | B: voltages |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        margins = "; ".join(f"{g:.1f} / {p:.0f}" for g, p in r["margins"])
        kept = (f"{r['phase_margin_kept_deg']:g} deg" if not r["label"].startswith("edge")
                else f"{r['label']} (reaches {r['phase_margin_kept_deg']:.1f} deg)")
        lines.append(
            f"| {r['step_s'] * 1e3:g} ms | {kept} | {r['A2_ratio'] * 1e3:g} | "
            + ", ".join(f"{b:.3g}" for b in r["scale_max"]) + f" | {r['rate']:g} | {margins} | "
            f"{mm(r['a']['ss_max_m'])} | {r['a']['verdict']} ({r['a']['step_V']:.2g} V) | "
            f"{mm(r['b']['ss_max_m'])} | {r['b']['verdict']} ({r['b']['step_V']:.2g} V) |")
    return "\n".join(lines)


def figure(rows: list[dict], path: Path, dpi: int = 100) -> Path:
    """Steady-state max error against the phase margin kept, A and B, per step; filled
    markers calm, open ones not; the edge case and the paper's 0.2 mm."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True, layout="constrained")
    steps = sorted({r["step_s"] for r in rows if not r["label"].startswith("edge")})
    for ax, key, title in zip(axes, ("a", "b"), ("scenario A", "scenario B")):
        for i, h in enumerate(steps):
            mine = [r for r in rows if r["step_s"] == h and not r["label"].startswith("edge")]
            pm = [r["phase_margin_kept_deg"] for r in mine]
            err = [1e3 * r[key]["ss_max_m"] for r in mine]
            ax.plot(pm, err, color=f"C{i}", lw=1, label=f"h = {h * 1e3:g} ms")
            for p, e, r in zip(pm, err, mine):
                calm = r[key]["verdict"] == "calm"
                ax.plot(p, e, "o", color=f"C{i}", mfc=f"C{i}" if calm else "none")
        for r in rows:
            if r["label"].startswith("edge"):
                calm = r[key]["verdict"] == "calm"
                ax.plot(max(r["phase_margin_kept_deg"], 0.2), 1e3 * r[key]["ss_max_m"], "D",
                        color="C3", mfc="C3" if calm else "none",
                        label=f"{r['label']}, 0.1 ms")
        ax.axhline(0.2, color="k", ls=":", lw=0.8, label="0.2 mm (paper)")
        ax.set(yscale="log", title=title, xlabel="phase margin kept [deg]")
        ax.invert_xaxis()
    axes[0].set_ylabel("steady-state max error [mm]")
    axes[1].legend(fontsize=8)
    fig.suptitle("the calm frontier: error against the phase margin kept (Jacobi; filled: "
                 "calm voltages)", fontsize=9)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def run(out: Path, docs: bool = False, log=None) -> dict:
    """Compute, write ``out/frontier.json``, ``frontier.md``, ``frontier.png``; with
    ``docs`` the block ``frontier`` of docs/reproduction.md and its figure."""
    from puma_cosim.study import compare

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = frontier(log)
    text = table(rows)
    (out / "frontier.json").write_text(json.dumps(rows, indent=2) + "\n")
    (out / "frontier.md").write_text(text + "\n")
    png = figure(rows, out / "frontier.png")
    if docs:
        compare.DOC_FIGURES.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(png, compare.DOC_FIGURES / png.name)
        compare.DOC.write_text(compare.replace_blocks(compare.DOC.read_text(),
                                                      {"frontier": text}))
    return {"rows": rows, "table": text, "figure": str(png)}
