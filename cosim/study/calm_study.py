"""Is the loop calm? The scan behind the trade-off figure, and the sensitivity study.

Both run in process (``puma_cosim.study.reference.simulate``: the samples of an FMU run, every
step recorded) at the scenarios' step h = 0.1 ms under Jacobi, on two worker processes.

* :func:`scan`: families of parameter sets, each judged in A and B by its steady-state
  error and its chattering (``puma_cosim.study.metrics``): the paper's structure (A1 = A2; the
  universe, rate, thresholds and bound varied), the calm family (A2/A1 of
  ``puma_cosim.study.fuzzy_design``, the bound varied) and the extended controller (bound and
  integral gain varied). :func:`tradeoff_figure` plots error against the RMS voltage
  change per step.
* :func:`sensitivity`: the same run with the communication points computed (t_n = n h)
  and accumulated (t += h), and under Jacobi against Gauss-Seidel. A calm loop forgets
  the last-bit differences of the time grid and differs between the algorithms by
  what the step of delay does; a limit cycle amplifies both to its own amplitude.
"""

from __future__ import annotations

import itertools
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from puma_cosim.components.scaling import PAPER_THRESHOLD

from puma_cosim.study import metrics, scenarios

STEP = 1e-4
SCENARIOS = ("paper-a", "paper-b")


@dataclass(frozen=True)
class Case:
    """One in-process run: a scenario, a parameter set plus overrides, step, algorithm."""

    family: str
    label: str
    variant: str
    overrides: tuple = ()
    scenario: str = "paper-a"
    step: float = STEP
    algorithm: str = "jacobi"
    time_grid: str = "computed"


def _thresholds(factor: float) -> dict:
    return {f"controller.threshold[{k + 1}]": factor * t for k, t in enumerate(PAPER_THRESHOLD)}


def scan_sets() -> list[tuple[str, str, str, dict]]:
    """(family, label, variant, overrides) of every set of the scan."""
    sets = []
    for w, rate, factor, bound in itertools.product((0.2, 0.5, 1.0), (5.0, 10.0, 20.0),
                                                    (1.0, 30.0, 100.0), (30.0, 150.0)):
        sets.append(("paper structure, A1 = A2", f"w {w:g}, rate {rate:g}, thresholds "
                     f"{factor:g} x, bound {bound:g}", "paper-literal",
                     {"controller.mf_width": w, "controller.rate": rate,
                      "controller.scale_max": bound, **_thresholds(factor)}))
    for bound, w in itertools.product((10.0, 15.0, 29.2, 58.4, 117.0, 234.0), (1.0, 0.5)):
        sets.append(("calm family (A2/A1 = 33 ms)", f"bound {bound:g}, w {w:g}", "calm-1ms",
                     {"controller.scale_max": bound, "controller.mf_width": w}))
    for bound, gain in itertools.product((15.0, 29.2, 58.4, 117.0), (0.3, 1.0, 3.0)):
        sets.append(("extended", f"bound {bound:g}, Ki x {gain:g}", "extended-1ms",
                     {"controller.scale_max": bound,
                      **{f"controller.Ki[{k + 1}]": gain * ki
                         for k, ki in enumerate(scenarios.DESIGN_KI)}}))
    return sets


def evaluate(case: Case) -> dict:
    """Metrics of one case (every step)."""
    from puma_cosim.study import reference

    lp = reference.loop(case.scenario, "fuzzy", dict(case.overrides), case.variant, case.step,
                        case.algorithm)
    data = reference.simulate(lp, step=case.step, algorithm=case.algorithm, interval=1,
                              time_grid=case.time_grid)
    m = metrics.tracking_metrics(data)
    return {"family": case.family, "label": case.label, "scenario": case.scenario,
            "steady_state_max_error_m": m["steady_state_max_error_m"],
            "voltage_step_rms_V": m["voltage_step_rms_V"],
            "voltage_verdict": m["voltage_verdict"],
            "last_error_above_1mm_s": m["last_error_above_1mm_s"]}


def _map(function, items, workers: int | None = None) -> list:
    workers = workers or min(2, os.cpu_count() or 1)
    if workers < 2:
        return [function(i) for i in items]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(function, items, chunksize=2))


def scan(workers: int | None = None, stop: float | None = None) -> list[dict]:
    """Every set of :func:`scan_sets` in A and B: one row per set."""
    sets = scan_sets()
    cases = [Case(f, label, v, tuple(o.items()), scen) for f, label, v, o in sets
             for scen in SCENARIOS]
    found = _map(evaluate, cases, workers)
    rows = []
    for k, (family, label, variant, _) in enumerate(sets):
        a, b = found[2 * k], found[2 * k + 1]
        rows.append({"family": family, "label": label, "variant": variant,
                     "a_ss_m": a["steady_state_max_error_m"],
                     "b_ss_m": b["steady_state_max_error_m"],
                     "a_step_V": max(a["voltage_step_rms_V"]),
                     "b_step_V": max(b["voltage_step_rms_V"]),
                     "a_verdict": a["voltage_verdict"], "b_verdict": b["voltage_verdict"]})
    return rows


def scan_summary(rows: list[dict]) -> str:
    """Per family: sets, calm sets (in A and B), the best calm set (smallest sum of the
    A and B steady-state errors), the smallest A error of any set."""
    mm = metrics.millimetres
    lines = ["| family | sets | calm in A and B | best calm set: A ss max [mm] | its B ss max "
             "[mm] | smallest A ss max of any set [mm] (its verdict) |",
             "|---|---|---|---|---|---|"]
    for family in dict.fromkeys(r["family"] for r in rows):
        mine = [r for r in rows if r["family"] == family]
        calm = [r for r in mine if r["a_verdict"] == r["b_verdict"] == "calm"]
        best = min(mine, key=lambda r: r["a_ss_m"])
        cb = min(calm, key=lambda r: r["a_ss_m"] + r["b_ss_m"]) if calm else None
        lines.append(
            f"| {family} | {len(mine)} | {len(calm)} | "
            + (f"{mm(1e3 * cb['a_ss_m'])} ({cb['label']}) | {mm(1e3 * cb['b_ss_m'])}"
               if cb else "none | -")
            + f" | {mm(1e3 * best['a_ss_m'])} ({best['label']}: "
              f"{best['a_verdict']} in A, {best['b_verdict']} in B) |")
    return "\n".join(lines)


SENSITIVITY_SETS = ("calm", "extended", "paper-literal", "tuned")


def sensitivity(workers: int | None = None, step: float = STEP) -> list[dict]:
    """Largest differences between runs that differ only in the time grid, or only in
    the algorithm, per set and scenario."""
    cases = []
    for variant, scen in itertools.product(SENSITIVITY_SETS, SCENARIOS):
        for grid, alg in (("computed", "jacobi"), ("accumulated", "jacobi"),
                          ("computed", "gauss-seidel")):
            cases.append(Case("", variant, variant, (), scen, step, alg, grid))
    runs = _map(_samples, cases, workers)
    rows = []
    for k in range(0, len(cases), 3):
        base, accumulated, gauss = runs[k:k + 3]
        steady = base["steady"]
        rows.append({"variant": cases[k].variant, "scenario": cases[k].scenario,
                     "step_s": step, "verdict": base["verdict"],
                     "grid_pos_m": _diff(base["pos"], accumulated["pos"]),
                     "grid_v_V": _diff(base["v"], accumulated["v"]),
                     "algorithm_pos_m": _diff(base["pos"][steady], gauss["pos"][steady]),
                     "algorithm_v_V": _diff(base["v"][steady], gauss["v"][steady])})
    return rows


def _samples(case: Case) -> dict:
    from puma_cosim.study import reference

    lp = reference.loop(case.scenario, "fuzzy", dict(case.overrides), case.variant, case.step,
                        case.algorithm)
    data = reference.simulate(lp, step=case.step, algorithm=case.algorithm, interval=1,
                              time_grid=case.time_grid)
    stack = lambda p: np.column_stack([data[p.format(k)] for k in (1, 2, 3)])  # noqa: E731
    m = metrics.tracking_metrics(data)
    return {"pos": stack("plant.pos[{}]"), "v": stack("controller.v[{}]"),
            "verdict": m["voltage_verdict"],
            "steady": data["time"] >= m["steady_state_window_s"][0] - 1e-12}


def _diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(a - b, axis=1)))


def sensitivity_table(rows: list[dict]) -> str:
    """The rows of :func:`sensitivity` as a Markdown table."""
    lines = ["| set | scenario | voltages (h = 0.1 ms) | t = n h against t += h, whole run: "
             "position [mm] | voltage [V] | Jacobi against Gauss-Seidel, steady state: "
             "position [mm] | voltage [V] |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        label = scenarios.VARIANTS[r["variant"]].label
        lines.append(f"| {label} | {r['scenario'][-1].upper()} | {r['verdict']} | "
                     f"{1e3 * r['grid_pos_m']:.3g} | {r['grid_v_V']:.3g} | "
                     f"{1e3 * r['algorithm_pos_m']:.3g} | {r['algorithm_v_V']:.3g} |")
    return "\n".join(lines)


def tradeoff_figure(rows: list[dict], path, dpi: int = 100):
    """Steady-state error against the worst joint's RMS voltage change per step, A and B."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    floor = 1e-6
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    families = list(dict.fromkeys(r["family"] for r in rows))
    markers = {"paper-literal": "P", "calm-1ms": "*", "extended-1ms": "*"}
    for ax, key, title in zip(axes, ("a", "b"), ("scenario A", "scenario B")):
        for i, family in enumerate(families):
            mine = [r for r in rows if r["family"] == family]
            ax.scatter([max(r[f"{key}_step_V"], floor) for r in mine],
                       [1e3 * r[f"{key}_ss_m"] for r in mine], s=14, color=f"C{i}",
                       alpha=0.8, label=family)
        for name, marker in markers.items():
            default = scenarios.VARIANTS[name]
            chosen = [r for r in rows if r["variant"] == name and _is_default(r, default)]
            for r in chosen:
                ax.scatter(max(r[f"{key}_step_V"], floor), 1e3 * r[f"{key}_ss_m"],
                           marker=marker, s=120, facecolor="none", edgecolor="k", lw=1)
        ax.axvline(metrics.CALM_STEP_V, color="k", ls=":", lw=0.8)
        ax.axhline(0.2, color="C3", ls=":", lw=0.8)
        ax.axhline(0.1 if key == "a" else 1.0, color="C2", ls="--", lw=0.8)
        ax.set(xscale="log", yscale="log", title=title,
               xlabel="largest RMS voltage change per step [V] (floor 1e-6)")
    axes[0].set_ylabel("steady-state max error [mm]")
    axes[0].legend(fontsize=8, loc="lower right")
    axes[1].text(metrics.CALM_STEP_V * 1.2, 1e-3, "calm | chattering", fontsize=8)
    fig.suptitle("error against chattering, h = 0.1 ms, Jacobi\n(stars: the calm-1ms and "
                 "extended-1ms sets, cross: paper-literal; dotted: 0.05 V and the paper's "
                 "0.2 mm; dashed: the goals)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _is_default(row: dict, default: scenarios.ParameterSet) -> bool:
    """The scan's set that equals the named set (its bound, universe, integral)."""
    return row["label"] in {"calm-1ms": ("bound 29.2, w 1",),
                            "extended-1ms": ("bound 29.2, Ki x 1",),
                            "paper-literal": ("w 1, rate 5, thresholds 1 x, bound 30",)
                            }[default.name]
