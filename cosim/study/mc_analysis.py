"""What the Monte Carlo's plants are: can they follow the circle at all, and does the
linear analysis predict the controllers' loops on them?

For each drawn plant (a spread and a draw of ``puma_cosim.study.sweep_spec``; the same
plant for every controller and scenario):

* **feasible**: the circle's standing voltages (inverse dynamics at its operating point,
  ``linearize.circle_point``) fit within the controllers' 60 V. Joint 1's is
  (Kb r + Ra Bm r / Km) pi, 39.1 V nominal; Kb and r 50 % high each make it 88 V, which
  no controller with the 60 V limit can give: such a plant cannot follow the circle.
* **stable**: each joint's sampled loop (``fuzzy_design.sampled_loop``: the drawn
  plant's joint model, the controller's small-signal gains at its bound, the step and
  algorithm of the runs) is stable; a fuzzy set at its bounds, the PD (its Kp, Kd as
  A = Kp / (Ku c1), T = (Kd / Kp) c1 / c2) with its gains.

:func:`table` crosses these with the runs' verdicts: among the feasible plants with a
stable loop, how many runs are calm.
"""
from __future__ import annotations

from puma_cosim.components.controllers import PDControllerParams

from puma_cosim.study import fuzzy_design as fd
from puma_cosim.study import linearize, reference, scenarios

V_MAX = 60.0      # V, the controllers' limit


def loop_gains(controller: str, variant: str, step: float, algorithm: str) -> list[dict]:
    """Per joint the small-signal loop of a controller: A, T, ki, w for
    ``fuzzy_design.sampled_loop`` (a fuzzy set at its bounds, the PD as its gains)."""
    if controller == "pd":
        p = PDControllerParams()
        c1, c2 = fd.slopes(1.0)
        return [{"A": kp / (fd.KU * c1), "T": (kd / kp) * c1 / c2, "ki": 0.0, "w": 1.0}
                for kp, kd in zip(p.Kp, p.Kd)]
    values, _ = scenarios.VARIANTS[variant].for_run(step, algorithm)
    rate = values.get("rate", 5.0) if controller == "fuzzy" else 0.0
    integral = bool(values.get("integral", False))
    out = []
    for k in (1, 2, 3):
        top = values.get(f"scale_max[{k}]", 30.0) if rate else fd.A0
        out.append({"A": top, "T": values.get("A2_ratio", 1.0),
                    "ki": values.get(f"Ki[{k}]", 0.0) if integral else 0.0,
                    "w": values.get("mf_width", 1.0)})
    return out


def plant_facts(drawn: dict, gains: dict[str, list[dict]], step: float,
                algorithm: str) -> dict:
    """The largest standing voltage [V] of the plant ``drawn`` (``{plant.NAME[k]:
    value}``), whether it fits :data:`V_MAX`, and per controller of ``gains`` whether
    every joint's sampled loop is stable."""
    plant = reference.loop("paper-a", "pd", drawn).plant
    op = linearize.circle_point(fd.DESIGN_TIME, plant)
    constants = linearize.joint_constants(op, plant)
    standing = float(max(abs(v) for v in op.v))
    stable = {}
    for case, joints in gains.items():
        stable[case] = bool(all(
            fd.gain_margin(fd.sampled_loop(c, g["A"], g["T"], step, algorithm == "jacobi",
                                           g["ki"], g["w"])) >= 1.0
            for c, g in zip(constants, joints)))
    return {"standing_V": standing, "feasible": standing <= V_MAX, "stable": stable}


def analyse(rows: list[dict], spec) -> dict:
    """:func:`plant_facts` of every (spread, draw) of ``rows`` (sweep.csv rows of the
    spec ``spec``), keyed by (spread, draw)."""
    step = spec.step or scenarios.DEFAULT_STEP
    gains = {c.name: loop_gains(c.controller, c.variant, step, spec.algorithm)
             for c in spec.cases}
    facts = {}
    for r in rows:
        key = (float(r["spread"]), int(r["draw"]))
        if key not in facts:
            drawn = {k.removeprefix("param:"): float(v) for k, v in r.items()
                     if k.startswith("param:")}
            facts[key] = plant_facts(drawn, gains, step, spec.algorithm)
    return facts


def table(rows: list[dict], facts: dict) -> str:
    """Per spread and controller: the feasible plants, those with a stable loop, and the
    calm runs among them, A and B."""
    lines = ["| spread | controller | plants that can follow the circle (standing voltage "
             "<= 60 V) | of those, with a stable linear loop | calm runs on those, A / B | "
             "calm runs on the feasible plants with an unstable loop, A / B |",
             "|---|---|---|---|---|---|"]
    spreads = list(dict.fromkeys(float(r["spread"]) for r in rows))
    cases = list(dict.fromkeys(r["case"] for r in rows))
    for spread in spreads:
        draws = {k[1]: f for k, f in facts.items() if k[0] == spread}
        feasible = {d for d, f in draws.items() if f["feasible"]}
        for case in cases:
            stable = {d for d in feasible if draws[d]["stable"][case]}
            unstable = feasible - stable

            def calm(scenario, chosen):
                mine = [r for r in rows if float(r["spread"]) == spread and r["case"] == case
                        and r["scenario"] == scenario and int(r["draw"]) in chosen]
                return f"{sum(r['voltage_verdict'] == 'calm' for r in mine)}/{len(mine)}"
            lines.append(f"| +-{100 * spread:g} % | {case} | {len(feasible)}/{len(draws)} | "
                         f"{len(stable)} | {calm('paper-a', stable)} / "
                         f"{calm('paper-b', stable)} | {calm('paper-a', unstable)} / "
                         f"{calm('paper-b', unstable)} |")
    return "\n".join(lines)
