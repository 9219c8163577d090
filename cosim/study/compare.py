"""``puma-cosim compare``: the reproduction of the paper's section 5, with tables and figures.

What it runs:

1. **Scenarios A and B** through the real FMUs (``puma_cosim.master``), one co-simulation per
   controller variant (:data:`VARIANTS`): the adaptive fuzzy controller with the calm
   default set, the extended controller beyond the paper, the paper-literal and the
   former tuned (chattering) sets, the fuzzy controller with fixed scaling factors, and
   the designed PD. Per run, from every step (``puma_cosim.study.metrics``): RMS, maximum and
   steady-state task-space error, the RMS voltage change per step and its verdict
   (calm, settling, limit cycle), peak voltage, electric energy, and in B the recovery
   time after the pulse (last time after the pulse's end with an error above 1 mm);
   the run's figures (the paper's Figs. 7-15) in a subfolder, and the voltages of every
   step (the paper's voltage figures) for A and B.
2. **Convergence** against the monolithic reference (``puma_cosim.study.reference.monolithic``): the
   largest wrist-centre distance over the 1 ms samples, for h = 1e-3 ... 5e-5 s, Jacobi and
   Gauss-Seidel, FMU co-simulations of the fixed controllers, with the observed orders.
3. **Study** (in process, ``puma_cosim.study.reference.simulate``, identical samples to the FMU path):
   one-at-a-time variations of the calm and the extended sets in A and B.
4. **Calm study** (``puma_cosim.study.calm_study``): the scan behind the trade-off figure of error
   against chattering, and the sensitivity to the time grid and the algorithm.
5. **Designs**: the fuzzy sets' derivation (``puma_cosim.study.fuzzy_design``) and the PD design
   (``puma_cosim.study.pd_design``).

Writes ``OUT/compare.json``, ``OUT/tables.md``, comparison figures ``OUT/*.png`` and the
runs under ``OUT/<scenario>-<variant>/``. With ``docs=True`` it also rewrites the tables
between the ``<!-- BEGIN compare:KEY -->`` / ``<!-- END compare:KEY -->`` markers of
docs/reproduction.md and the figures in docs/figures/reproduction/.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import time
from pathlib import Path

import numpy as np

from puma_cosim.components.scaling import PAPER_THRESHOLD

from puma_cosim.study import metrics, scenarios
from puma_cosim.study.columns import task_space_error
from puma_cosim.study.compared import QUICK_STOP, QUICK_VARIANTS, VARIANTS, Variant

logger = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "reproduction.md"
DOC_FIGURES = ROOT / "docs" / "figures" / "reproduction"
RECOVERY_LEVEL = metrics.RECOVERY_LEVEL   # m, the goal's "back under 1 mm"
PULSE_END = 1.3                # s, the end of scenario B's pulse
CONVERGENCE_STEPS = (1e-3, 5e-4, 2e-4, 1e-4, 5e-5)
CONVERGENCE_VARIANT = "calm-1ms"   # fuzzy-fixed: one A2/A1 at every step (not per step)
VOLTAGE_FIGURE = ("fuzzy", "extended", "tuned")   # the paper's voltage figures
ERROR_FLOOR = 1e-9             # m: the error figures' floor, far below any run's error
DPI = 120                      # the comparison figures: 840 px at 7 in


# --------------------------------------------------------------------------- FMU runs
_FMU_DIR: list[Path] = []


def fmu_dir() -> Path:
    """The built FMUs, resolved once per process (a concurrent edit of the sources must
    not rebuild them in the middle of a comparison)."""
    from puma_cosim.building.builder import cached_fmus

    if not _FMU_DIR:
        _FMU_DIR.append(cached_fmus())
    return _FMU_DIR[0]


def run_fmus(scenario: str, controller: str, variant: str, step: float, stop: float,
             algorithm: str = "jacobi", out: Path | None = None,
             interval_s: float = 1e-3) -> tuple[np.ndarray, dict]:
    """One co-simulation of a built-in scenario through the FMUs: (the samples every
    ``interval_s``, run facts with the every-step ``metrics`` and ``envelope``, the
    voltages' every-step range between samples).

    With ``out`` the samples are also written to ``out/results.csv``.
    """
    from puma_cosim.master import Simulation
    from puma_cosim.master.recorders import MemoryRecorder, Recorder, StepEnvelope, interval_for

    spec = scenarios.scenario(scenario, controller, variant, step, algorithm)
    system = scenarios.system(spec, fmu_dir())
    interval = interval_for(step, interval_s)
    memory = MemoryRecorder(interval=interval)
    tracking = metrics.TrackingMetrics()
    envelope = StepEnvelope([f"controller.v[{k}]" for k in (1, 2, 3)], interval)
    sim = Simulation(system, step=step, stop=stop, algorithm=algorithm, log=_quiet)
    sim.observers += (memory, tracking, envelope)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        sim.observers += (Recorder(out / "results.csv", interval=interval),)
    started = time.perf_counter()
    try:
        result = sim.run()
    finally:
        sim.close()
    facts = {"status": str(result.status), "message": result.message,
             "time_reached_s": sim.time, "wall_time_s": time.perf_counter() - started,
             "metrics": tracking.result(), "envelope": envelope}
    return memory.table(), facts


def _quiet(instance, status, category, message) -> None:
    """The log callback of the study's runs: messages of status ERROR and worse only (not
    the feedback-cycle notes), to ``logging`` (:func:`puma_cosim.master.fmi.log_message`)."""
    from puma_cosim.master.fmi import log_message

    if status not in ("OK", "WARNING"):
        log_message(instance, status, category, message)


def recovery_time(data: np.ndarray, pulse_end: float, level: float = RECOVERY_LEVEL) -> float:
    """Time after ``pulse_end`` [s] until the task error stays below ``level`` [m]
    (0 if it never exceeds it after the pulse, inf if it is still above at the end)."""
    err = task_space_error(data)
    t = data["time"]
    above = (t >= pulse_end - 1e-12) & (err > level)
    last = t[above].max() if above.any() else None
    return _recovery(last, pulse_end, float(t[-1]))


def _recovery(last_above: float | None, pulse_end: float, end: float) -> float | None:
    """Recovery time from the last time the error was above the level (None: the run
    ended before the pulse did)."""
    if end < pulse_end:
        return None
    if last_above is None or last_above < pulse_end:
        return 0.0
    return math.inf if last_above >= end - 1e-12 else float(last_above - pulse_end)


def _row(facts: dict, scenario: str, variant: Variant) -> dict:
    m = facts["metrics"]
    row = {"scenario": scenario, "variant": variant.key, "label": variant.label,
           **{k: m.get(k) for k in ("rms_error_m", "max_error_m", "steady_state_max_error_m",
                                    "steady_state_rms_error_m", "peak_voltage_V",
                                    "electric_energy_J", "voltage_step_rms_V",
                                    "voltage_verdict", "steady_state_window_s")},
           "status": facts["status"], "time_reached_s": facts["time_reached_s"]}
    if scenario == "paper-b":
        row["recovery_s"] = _recovery(m.get("last_error_above_1mm_s"), PULSE_END,
                                      facts["time_reached_s"])
    row["scaling"] = m.get("scaling", {}) if variant.controller == "fuzzy" else {}
    return row


# --------------------------------------------------------------------------- convergence
def convergence(steps=CONVERGENCE_STEPS, controllers=("pd", "fuzzy-fixed"),
                scenario: str = "paper-a", stop: float | None = None,
                rtol: float = 1e-10, atol: float = 1e-12) -> dict:
    """Co-simulation error against the monolithic reference as a function of h."""
    from puma_cosim.study import reference

    out = {}
    for ctrl in controllers:    # the same controller at every step: the fixed calm-1ms T
        lp = reference.loop(scenario, ctrl, variant=CONVERGENCE_VARIANT)
        t0 = time.perf_counter()
        ref = reference.monolithic(lp, stop=stop, rtol=rtol, atol=atol)
        entry = {"reference_wall_s": time.perf_counter() - t0, "reference_nfev": ref.nfev}
        for alg in reference.ALGORITHMS:
            errs = []
            for h in steps:
                data, facts = run_fmus(scenario, ctrl, CONVERGENCE_VARIANT, h,
                                       stop or lp.stop, alg)
                ok = facts["status"] == "ok" and np.all(np.isfinite(
                    data["plant.pos[1]"]))
                errs.append(reference.cosim_error(data, ref)["max_m"] if ok else math.inf)
            finite = [(h, e) for h, e in zip(steps, errs) if math.isfinite(e)]
            local, slope = (reference.observed_orders(*zip(*finite))
                            if len(finite) > 1 else ([], math.nan))
            entry[alg] = {"steps": list(steps), "max_error_m": errs, "local_orders": local,
                          "order": slope}
        out[ctrl] = entry
    return out


# --------------------------------------------------------------------------- study
def _paper_thresholds() -> dict:
    return {f"controller.threshold[{k + 1}]": t for k, t in enumerate(PAPER_THRESHOLD)}


STUDY = (
    # (label, parameter set, overrides, step, algorithm)
    ("calm (default)", "calm", {}, 1e-4, "jacobi"),
    ("calm, Gauss-Seidel", "calm", {}, 1e-4, "gauss-seidel"),
    ("calm, h = 1 ms", "calm", {}, 1e-3, "jacobi"),
    ("calm, h = 1 ms, Gauss-Seidel", "calm", {}, 1e-3, "gauss-seidel"),
    ("calm, A2/A1 = 1 s (the paper's A1 = A2)", "calm", {"controller.A2_ratio": 1.0},
     1e-4, "jacobi"),
    ("calm, A2/A1 = 1 s, h = 1 ms", "calm", {"controller.A2_ratio": 1.0}, 1e-3, "jacobi"),
    ("calm-1ms (the former default: one bound for 1 ms)", "calm-1ms", {}, 1e-4, "jacobi"),
    ("calm-1ms, h = 1 ms", "calm-1ms", {}, 1e-3, "jacobi"),
    ("calm-1ms, bound x 2 (margins not kept at 1 ms)", "calm-1ms",
     {"controller.scale_max": 2 * scenarios.DESIGN_SCALE_MAX}, 1e-3, "jacobi"),
    ("calm, the paper's thresholds", "calm", _paper_thresholds(), 1e-4, "jacobi"),
    ("extended (beyond the paper)", "extended", {}, 1e-4, "jacobi"),
    ("extended, h = 1 ms", "extended", {}, 1e-3, "jacobi"),
    ("extended, h = 1 ms, Gauss-Seidel", "extended", {}, 1e-3, "gauss-seidel"),
    ("extended, feed-forward only", "extended", {"controller.integral": False}, 1e-4,
     "jacobi"),
    ("extended, integral only", "extended", {"controller.feedforward": False}, 1e-4,
     "jacobi"),
    ("extended, Ki x 3", "extended",
     {f"controller.Ki[{k + 1}]": 3 * ki for k, ki in enumerate(scenarios.DESIGN_KI)},
     1e-4, "jacobi"),
    ("extended with A1 = A2 (A2/A1 = 1 s)", "extended", {"controller.A2_ratio": 1.0},
     1e-4, "jacobi"),
    ("tuned (the former default)", "tuned", {}, 1e-4, "jacobi"),
    ("paper-literal", "paper-literal", {}, 1e-4, "jacobi"),
    ("paper-literal, h = 1 ms", "paper-literal", {}, 1e-3, "jacobi"),
    ("paper-literal, paper model back-EMF Kb/r^2", "paper-literal",
     {f"plant.Kb[{k + 1}]": 0.19 / r ** 2 for k, r in enumerate((62.55, 107.81, 53.15))},
     1e-4, "jacobi"),
)


def study(stop: float | None = None) -> list[dict]:
    """In-process variations of the sets in A and B, every step measured."""
    from puma_cosim.study import reference

    rows = []
    for label, variant, overrides, h, alg in STUDY:
        row = {"label": label, "variant": variant, "step_s": h, "algorithm": alg}
        for scen in ("paper-a", "paper-b"):
            data = reference.simulate(reference.loop(scen, "fuzzy", overrides, variant, h, alg),
                                      step=h, algorithm=alg, stop=stop, interval=1)
            m = metrics.tracking_metrics(data)
            key = scen[-1]
            row[f"{key}_ss_mm"] = 1e3 * m["steady_state_max_error_m"]
            row[f"{key}_step_V"] = max(m["voltage_step_rms_V"])
            row[f"{key}_verdict"] = m["voltage_verdict"]
            if scen == "paper-b":
                row["b_recovery_s"] = _recovery(m["last_error_above_1mm_s"], PULSE_END,
                                                float(data["time"][-1]))
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- tables
def _mm(x):
    return "-" if x is None else metrics.millimetres(1e3 * x)


def _verdict(r: dict) -> str:
    steps = r.get("voltage_step_rms_V")
    if not steps:
        return "-"
    return f"{r['voltage_verdict']} ({max(steps):.2g} V)"


def _seconds(x: float | None) -> str:
    return "n/a (the run ends before the pulse)" if x is None else (
        "not within the run" if math.isinf(x) else f"{x:.3f}")


def results_table(rows: list[dict], scenario: str) -> str:
    """The runs of ``scenario`` as a Markdown table, the voltages' verdict first."""
    b = scenario == "paper-b"
    lines = ["| controller | voltages (largest RMS change per step) | steady-state max [mm] "
             "| steady-state RMS [mm] | RMS error [mm] | max error [mm] | peak voltage [V] "
             "| electric energy [J] |" + (" recovery after the pulse [s] |" if b else ""),
             "|---|---|---|---|---|---|---|---|" + ("---|" if b else "")]
    for r in rows:
        if r["scenario"] != scenario:
            continue
        cells = [r["label"], _verdict(r), _mm(r["steady_state_max_error_m"]),
                 _mm(r["steady_state_rms_error_m"]), _mm(r["rms_error_m"]),
                 _mm(r["max_error_m"]), f"{r['peak_voltage_V']:.4g}",
                 f"{r['electric_energy_J']:.4g}"]
        if b:
            cells.append(_seconds(r["recovery_s"]))
        if r["status"] != "ok":
            cells[0] += f" (stopped: {r['status']} at {r['time_reached_s']:.4f} s)"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def scaling_table(rows: list[dict]) -> str:
    """The scaling factors of the fuzzy runs (largest, first growth, resets, final)."""
    lines = ["| scenario | controller | joint | largest A | first growth [s] | resets "
             "| A at the end |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        for j, s in (r.get("scaling") or {}).items():
            fg = "never" if s["first_growth_s"] is None else f"{s['first_growth_s']:.3f}"
            lines.append(f"| {r['scenario'][-1].upper()} | {r['label']} | {j[-1]} | "
                         f"{s['max']:.1f} | {fg} | {s['resets']} | {s['final']:.1f} |")
    return "\n".join(lines)


def convergence_table(conv: dict) -> str:
    """The errors against the monolithic reference per step, with the orders."""
    steps = None
    lines = []
    for ctrl, entry in conv.items():
        for alg in ("jacobi", "gauss-seidel"):
            e = entry[alg]
            if steps is None:
                steps = e["steps"]
                lines = ["| controller | algorithm | " + " | ".join(
                    f"h = {h:g} s" for h in steps) + " | local orders | fitted order |",
                    "|---|---|" + "---|" * (len(steps) + 2)]
            cells = ["diverged" if not math.isfinite(x) else f"{1e3 * x:.4g} mm"
                     for x in e["max_error_m"]]
            lines.append(f"| {ctrl} | {alg} | " + " | ".join(cells) + " | "
                         + ", ".join(f"{o:.2f}" for o in e["local_orders"])
                         + f" | {e['order']:.2f} |")
    return "\n".join(lines)


def study_table(rows: list[dict]) -> str:
    """The study's rows as a Markdown table."""
    lines = ["| run | h [s] | algorithm | A: voltages | A: steady-state max [mm] "
             "| B: voltages | B: steady-state max [mm] | B: recovery [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['step_s']:g} | {r['algorithm']} | "
                     f"{r['a_verdict']} ({r['a_step_V']:.2g} V) | "
                     f"{metrics.millimetres(r['a_ss_mm'])} | "
                     f"{r['b_verdict']} ({r['b_step_V']:.2g} V) | "
                     f"{metrics.millimetres(r['b_ss_mm'])} | "
                     f"{_seconds(r['b_recovery_s'])} |")
    return "\n".join(lines)


def variants_table() -> str:
    """Every parameter set of the scenarios, chattering ones marked."""
    lines = ["| set | what | parameters on top of the FMU's defaults (the paper's values) "
             "|", "|---|---|---|"]
    for name, ps in scenarios.VARIANTS.items():
        values, basis = ps.for_run(scenarios.DEFAULT_STEP, "jacobi")
        text = ", ".join(f"{k} = {v:.5g}" if not isinstance(v, bool) else f"{k} = {v}"
                         for k, v in values.items())
        if basis:
            text = (f"for the run's step and algorithm (the table of step-aware sets below); "
                    f"{basis}: {text}")
        text = text or (
            "none: A0 = 10, Ku = 5, w = 1, thresholds 7.9858e-4, 3.7101e-4, "
            "9.3099e-4 rad, rate 5 1/s, bound 30, A1 = A2")
        default = " (default)" if name == scenarios.DEFAULT_VARIANT else ""
        lines.append(f"| `{name}`{default}{' **chattering ' + ps.chatters + '**' if ps.chatters else ''}"
                     f" | {ps.description} | {text} |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- figures
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def comparison_figures(runs: dict, out: Path, dpi: int = DPI) -> list[Path]:
    """Task error of every variant, scaling factors of the adaptive runs, paths, pulse."""
    from puma_cosim.study.plots import error_semilogy, floor_note, path_axes, plain_log_labels

    plt = _plt()
    written = []
    for scen in ("paper-a", "paper-b"):
        keyed = {k: d for (s, k), d in runs.items() if s == scen}
        if not keyed:
            continue
        fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        floored = False
        for k, d in keyed.items():
            floored |= error_semilogy(ax, d["time"], task_space_error(d), lw=1,
                                      label=k)
        if floored:
            floor_note(ax)
        ax.axhline(0.2, color="k", ls=":", lw=0.8, label="0.2 mm (paper)")
        if scen == "paper-b":
            ax.axvspan(1.2, 1.3, color="C7", alpha=0.25, label="5 mm pulse on x (Fig. 12)")
        ax.set(xlabel="time [s]", ylabel="task-space error [mm]",
               title=f"{scen}: task-space error (paper Fig. {8 if scen == 'paper-a' else 14})")
        fig.legend(loc="outside right upper", fontsize=8)
        written.append(_save(fig, out / f"{scen}_task_error.png", dpi))

        first = next(iter(keyed.values()))
        drawn = {k: _positions(keyed[k], "plant.pos") for k in ("fuzzy", "extended",
                                                                "paper-literal") if k in keyed}
        if drawn:
            fig, (plane, height) = plt.subplots(1, 2, figsize=(10, 4.6), layout="constrained",
                                                width_ratios=(1, 1.15))
            path_axes(plane, height, first["time"], _positions(first, "trajectory.pos_ref"),
                      drawn)
            fig.suptitle(f"{scen}: wrist centre path (Fig. {7 if scen == 'paper-a' else 13})")
            written.append(_save(fig, out / f"{scen}_path.png", dpi))

        scaled = "extended" if "extended" in keyed else "fuzzy"
        if scaled in keyed:
            d = keyed[scaled]
            fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True, layout="constrained")
            for j, ax in zip((1, 2, 3), axes):
                ax.plot(d["time"], np.abs(d[f"controller.dq_err[{j}]"]), "C0", lw=0.8)
                ax.set_yscale("log")
                plain_log_labels(ax.yaxis)
                ax.set_ylabel(f"|dq{j}| [rad]", color="C0")
                ax.tick_params(axis="y", which="both", colors="C0")
                right = ax.twinx()
                right.plot(d["time"], d[f"controller.scale[{j}]"], "C3", lw=1)
                right.set_ylabel("A [1/rad]", color="C3")
                right.tick_params(axis="y", colors="C3")
            axes[0].set_title(f"{scen}: scaling factors A and joint errors |dq|, {scaled} "
                              f"({'Figs. 9-11' if scen == 'paper-a' else 'Fig. 15'})")
            axes[-1].set_xlabel("time [s]")
            written.append(_save(fig, out / f"{scen}_scaling.png", dpi))
    return written


def _positions(data: np.ndarray, name: str) -> np.ndarray:
    """The columns ``name[1..3]`` of ``data`` as rows of x, y, z."""
    return np.column_stack([data[f"{name}[{k}]"] for k in (1, 2, 3)])


def _save(fig, path: Path, dpi: int = DPI) -> Path:
    plt = _plt()
    try:
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def voltage_figures(envelopes: dict, runs: dict, out: Path, step: float,
                    dpi: int = DPI) -> list[Path]:
    """The paper's voltage figures: per scenario, the voltages of the calm, extended and
    chattering sets, each step's range shaded between the 1 ms samples."""
    from puma_cosim.study.plots import voltage_axes

    plt = _plt()
    written = []
    for scen in ("paper-a", "paper-b"):
        keys = [k for k in VOLTAGE_FIGURE if (scen, k) in envelopes]
        if not keys:
            continue
        fig, axes = plt.subplots(len(keys), 1, figsize=(7, 2.4 * len(keys) + 0.6),
                                 sharex=True, squeeze=False)
        for ax, key in zip(axes[:, 0], keys):
            d = runs[(scen, key)]
            voltage_axes(ax, d["time"], {k: d[f"controller.v[{k}]"] for k in (1, 2, 3)},
                         envelopes[(scen, key)].table())
            label = next(v.label for v in VARIANTS if v.key == key)
            ax.set(ylabel="voltage [V]", title=label)
            if scen == "paper-b":
                ax.axvspan(1.2, 1.3, color="0.85", zorder=0)
        axes[-1, 0].set_xlabel("time [s]")
        fig.suptitle(f"{scen}: motor voltages, every step (h = {step:g} s, Jacobi)",
                     fontsize=10)
        fig.tight_layout()
        written.append(_save(fig, out / f"{scen}_voltages.png", dpi))
    return written


def convergence_figure(conv: dict, out: Path, dpi: int = DPI) -> Path:
    """Error against the monolithic reference over h, log-log."""
    from puma_cosim.study.plots import plain_log_labels

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.4), layout="constrained")
    for i, (ctrl, entry) in enumerate(conv.items()):
        for alg, ls in (("jacobi", "-"), ("gauss-seidel", "--")):
            e = entry[alg]
            hs = [h for h, x in zip(e["steps"], e["max_error_m"]) if math.isfinite(x)]
            xs = [x for x in e["max_error_m"] if math.isfinite(x)]
            ax.loglog(hs, np.array(xs) * 1e3, ls, marker="o", ms=3, color=f"C{i}",
                      label=f"{ctrl} {alg} (order {e['order']:.2f})")
    hs = np.array(CONVERGENCE_STEPS)
    ax.loglog(hs, hs / hs[0] * 10, "k:", lw=0.8, label="slope 1")
    plain_log_labels(ax.xaxis)
    plain_log_labels(ax.yaxis)
    ax.set(xlabel="communication step h [s]", ylabel="max |pos - reference| [mm]",
           title="co-simulation against the monolithic reference (scenario A)")
    ax.legend(fontsize=8)
    return _save(fig, out / "convergence.png", dpi)


# --------------------------------------------------------------------------- docs
def replace_blocks(text: str, blocks: dict[str, str]) -> str:
    """Replace the text between ``<!-- BEGIN compare:KEY -->`` and ``<!-- END compare:KEY -->``."""
    for key, body in blocks.items():
        begin, end = f"<!-- BEGIN compare:{key} -->", f"<!-- END compare:{key} -->"
        i, j = text.find(begin), text.find(end)
        if i < 0 or j < i:
            continue
        text = text[:i + len(begin)] + "\n" + body.rstrip() + "\n" + text[j:]
    return text


# --------------------------------------------------------------------------- main
def compare(out: Path = Path("results/compare"), quick: bool = False, stop: float | None = None,
            step: float | None = None, variants=None, docs: bool = False,
            log=None) -> dict:
    """Run everything (module docstring); returns the data written to compare.json.
    ``log(text)`` says what is running (default: the logger ``puma_cosim.study.compare``,
    level INFO)."""
    from puma_cosim.study import calm_study, fuzzy_design, pd_design, plots, set_table, step_sets

    log = log or logger.info
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    step = step or scenarios.DEFAULT_STEP
    stop = stop or (QUICK_STOP if quick else scenarios.STOP_TIME)
    keys = variants or (QUICK_VARIANTS if quick else tuple(v.key for v in VARIANTS))
    chosen = [v for v in VARIANTS if v.key in keys]
    if len(chosen) != len(keys):
        unknown = set(keys) - {v.key for v in VARIANTS}
        raise KeyError(f"unknown variant(s) {sorted(unknown)}; "
                       f"one of {', '.join(v.key for v in VARIANTS)}")
    rows, runs, envelopes = [], {}, {}
    for scen in ("paper-a", "paper-b"):
        log(f"Scenario {scen[-1].upper()}:")
        for v in chosen:
            sub = out / f"{scen}-{v.key}"
            log(f"  co-simulating {scen} with {v.label} (h = {step:g} s, {stop:g} s)")
            data, facts = run_fmus(scen, v.controller, v.params, step, stop, out=sub)
            plots.write_figures(data, sub, f"{scen}, {v.label}", envelope=facts["envelope"])
            runs[(scen, v.key)], envelopes[(scen, v.key)] = data, facts["envelope"]
            rows.append(_row(facts, scen, v))
    result = {"step_s": step, "stop_s": stop, "quick": quick, "runs": rows,
              "variants": {k: v.__dict__ for k, v in scenarios.VARIANTS.items()}}
    tables = {"variants": variants_table(), "scenario-a": results_table(rows, "paper-a"),
              "scenario-b": results_table(rows, "paper-b"), "scaling": scaling_table(rows)}
    figures = comparison_figures(runs, out) + voltage_figures(envelopes, runs, out, step)
    text, designs = pd_design.run(out / "pd-design", figures=not quick)
    tables["pd-design"] = text.split("\n", 2)[2].strip()
    result["pd_design"] = [{"joint": d.joint, "Kp": d.Kp, "Kd": d.Kd,
                            "continuous": d.continuous, "sampled": d.sampled,
                            "kmax": d.kmax} for d in designs]
    if not quick:
        log("fuzzy sets: the derivation from the linear joint models")
        fd = fuzzy_design.design()
        tables["fuzzy-design"] = fuzzy_design.report(fd)
        tables["step-sets"] = step_sets.report(set_table.table())
        result["fuzzy_design"] = {**fd.rounded(), "exact": {
            "A2_ratio": fd.ratio, "scale_max": fd.scale_max, "Ki": fd.Ki,
            "threshold": fd.thresholds}}
        figures += [out / "pd-design" / n for n in
                    ("pd_bode.png", "pd_step.png", "pd_gain_limit.png")]
        log("convergence against the monolithic reference")
        conv = convergence()
        result["convergence"] = conv
        tables["convergence"] = convergence_table(conv)
        figures.append(convergence_figure(conv, out))
        log("parameter study (in process)")
        st = study()
        result["study"] = st
        tables["study"] = study_table(st)
        log("calm study: the scan of error against chattering (in process)")
        scanned = calm_study.scan()
        result["scan"] = scanned
        tables["scan"] = calm_study.scan_summary(scanned)
        figures.append(calm_study.tradeoff_figure(scanned, out / "tradeoff.png"))
        log("calm study: sensitivity to the time grid and the algorithm (in process)")
        sens = calm_study.sensitivity()
        result["sensitivity"] = sens
        tables["sensitivity"] = calm_study.sensitivity_table(sens)
    md = ["# puma-cosim compare", "", f"h = {step:g} s, stop {stop:g} s, Jacobi", ""]
    for key, body in tables.items():
        md += [f"## {key}", "", body, ""]
    (out / "tables.md").write_text("\n".join(md))
    (out / "compare.json").write_text(json.dumps(result, indent=2, default=_json) + "\n")
    if docs:
        if quick:
            raise ValueError("--docs needs the full comparison (not --quick)")
        DOC_FIGURES.mkdir(parents=True, exist_ok=True)
        for path in figures:
            shutil.copyfile(path, DOC_FIGURES / path.name)
        if DOC.exists():
            DOC.write_text(replace_blocks(DOC.read_text(), tables))
    result["tables"] = tables
    result["figures"] = [str(p) for p in figures]
    return result


def _json(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, complex):
        return [x.real, x.imag]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return str(x)
