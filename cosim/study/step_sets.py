"""The calm and extended sets for a run's own communication step and algorithm, one
bound per joint.

``puma_cosim.study.fuzzy_design`` derives the scenarios' single ``calm-1ms`` and
``extended-1ms`` sets for the worst case (h = 1 ms under Jacobi, one bound for all
joints). Here the same rules are applied to the step h and the algorithm of the run,
per joint, with the same margins (``fuzzy_design.GAIN_MARGIN``, 6 dB, and
``PHASE_MARGIN``, 30 deg):

1. **T = A2/A1**: the E12 value from 1 ms to 100 ms that maximises the smallest joint's
   range of A keeping both margins at (h, algorithm) (``fuzzy_design.best_ratio``).
2. **scale_max[k]**: the end of joint k's own range (``fuzzy_design.largest_scale``), 3
   significant digits rounded down; the extended set's with its integral.
3. **Ki[k]** (extended): Kp(A0) wc_k / 4 with wc_k joint k's crossover at A0 at
   (h, algorithm).
4. **rate**: every joint reaches its bound within ``REACH_PART`` of the circle (a tenth:
   0.2 s at pi rad/s): rho = (max_k scale_max[k] - A0) / (A0 T_reach), 3 significant
   digits rounded up.
5. **thresholds** (calm): as in ``fuzzy_design`` (twice the joint errors that hold the
   circle's standing voltages at A0); they do not depend on h. The extended set keeps
   the paper's.

Deriving one (h, algorithm) takes 10-40 s, so the sets of :data:`TABLE_STEPS` under
both algorithms are precomputed (``puma-cosim design-fuzzy --table``) into
``data/fuzzy_sets.json``, shipped with the package; a run looks its set up there
(``puma_cosim.study.set_table.lookup``, without importing python-control).
:func:`frontier` relaxes the phase margin kept (the price of a smaller error,
docs/reproduction.md).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

from puma_cosim.components.params import PlantParams
from puma_cosim.components.trajectory import CircleTrajectoryParams

from puma_cosim.study import fuzzy_design as fd
from puma_cosim.study import linearize
from puma_cosim.study.set_table import ALGORITHMS, TABLE, TABLE_STEPS, StepSets

REACH_PART = 0.1        # of the circle's period: each joint at its bound within it
RATIO_DECADES = (-3, -2)   # T from 1 ms to 82 ms (the optimum lies near 33-39 ms)


def reach_time(tp: CircleTrajectoryParams | None = None) -> float:
    """T_reach [s]: ``REACH_PART`` of the circle's period 2 pi / rate."""
    tp = tp or CircleTrajectoryParams()
    return REACH_PART * 2.0 * math.pi / tp.rate


def growth_rate(bounds, reach: float | None = None) -> float:
    """rho [1/s] at which A grows from A0 to the largest of ``bounds`` in ``reach`` [s]
    (default :func:`reach_time`), 3 significant digits rounded up."""
    reach = reach_time() if reach is None else reach
    return _ceil((max(bounds) - fd.A0) / (fd.A0 * reach))


def _ceil(x: float) -> float:
    """Up to 3 significant digits."""
    digits = 2 - math.floor(math.log10(abs(x)))
    return math.ceil(round(x * 10.0 ** digits, 9)) / 10.0 ** digits


def constants(p: PlantParams | None = None) -> list[dict]:
    """The joint models at the circle's operating point (``fuzzy_design``'s)."""
    p = p or PlantParams()
    return linearize.joint_constants(linearize.circle_point(fd.DESIGN_TIME, p), p)


def derive(h: float, algorithm: str = "jacobi", p: PlantParams | None = None,
           gm: float = fd.GAIN_MARGIN, pm: float = fd.PHASE_MARGIN) -> StepSets:
    """Rules 1-5 of the module docstring at step ``h`` [s] under ``algorithm``, keeping
    the gain margin ``gm`` (a factor) and the phase margin ``pm`` [deg]; ValueError if
    even A0 does not keep them."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; one of {', '.join(ALGORITHMS)}")
    if not (h > 0.0 and math.isfinite(h)):
        raise ValueError(f"step {h!r} s must be positive and finite")
    p = p or PlantParams()
    cs = constants(p)
    delay = algorithm == "jacobi"
    ratio = _ratio(cs, h, delay, gm, pm)
    calm = [fd.largest_scale(c, ratio, h, delay, gm=gm, pm=pm) for c in cs]
    if min(calm) < fd.A0:
        raise ValueError(f"no set keeps {_db(gm):.0f} dB and {pm:g} deg at h = {h:g} s "
                         f"under {algorithm}: not even A0 = {fd.A0:g}")
    c1, _ = fd.slopes(fd.WIDTH)
    wc = [fd.crossover(fd.sampled_loop(c, fd.A0, ratio, h, delay)) for c in cs]
    ki = [fd._round(fd.KU * fd.A0 * c1 * fd.INTEGRAL_CORNER * w) for w in wc]
    extended = [fd.largest_scale(c, ratio, h, delay, ki=k, gm=gm, pm=pm)
                for c, k in zip(cs, ki)]
    op = linearize.circle_point(fd.DESIGN_TIME, p)
    threshold = tuple(fd._round(2.0 * fd.standing_error(v, fd.A0)) for v in op.v)
    calm_b = tuple(fd._floor(a) for a in calm)
    ext_b = tuple(fd._floor(max(a, fd.A0)) for a in extended)
    return StepSets(h, algorithm, ratio, calm_b, growth_rate(calm_b), ext_b,
                    growth_rate(ext_b), tuple(ki), threshold, _db(gm), pm)


def _ratio(cs, h, delay, gm, pm) -> float:
    """Rule 1 with the margins ``gm``, ``pm``."""
    candidates = [round(m * 10.0 ** d, 12) for d in RATIO_DECADES for m in fd.E12]
    return max(candidates, key=lambda t: min(fd.largest_scale(c, t, h, delay, gm=gm, pm=pm)
                                             for c in cs))


def _db(factor: float) -> float:
    return 20.0 * math.log10(factor)


def write_table(path: Path = TABLE, steps=TABLE_STEPS, log=None) -> Path:
    """Derive every (step, algorithm) of the table and write it (JSON)."""
    rows = []
    for h in steps:
        for algorithm in ALGORITHMS:
            rows.append(asdict(derive(h, algorithm)))
            if log:
                log(f"derived h = {h:g} s, {algorithm}")
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {"format": "puma-cosim fuzzy sets", "version": 1,
            "rules": "puma_cosim.study.step_sets (module docstring)",
            "reach_part_of_circle": REACH_PART, "sets": rows}
    path.write_text(json.dumps(body, indent=1) + "\n")
    return path


# --------------------------------------------------------------------------- frontier
FRONTIER_MARGINS = (30.0, 20.0, 10.0, 5.0)      # phase margins kept [deg]
FRONTIER_STEPS = (1e-4, 1e-3)


def frontier(steps=FRONTIER_STEPS, margins=FRONTIER_MARGINS, algorithm: str = "jacobi",
             p: PlantParams | None = None) -> list[StepSets]:
    """The calm sets that keep only the phase margin (each of ``margins`` [deg]; the
    gain margin as it comes, the loop stable) at each step: the price of a smaller
    error."""
    return [derive(h, algorithm, p, gm=1.0 + 1e-9, pm=pm) for h in steps for pm in margins]


def margins_at(bounds, ratio: float, h: float, algorithm: str = "jacobi",
               p: PlantParams | None = None, ki=(0.0, 0.0, 0.0)) -> list[tuple[float, float]]:
    """(gain margin [dB], phase margin [deg]) of each joint's sampled loop at its bound."""
    out = []
    for c, a, k in zip(constants(p), bounds, ki):
        loop = fd.sampled_loop(c, a, ratio, h, algorithm == "jacobi", k)
        g = fd.gain_margin(loop)
        out.append((_db(g) if g > 0 else -math.inf, fd.phase_margin(loop)))
    return out


def report(rows, with_margins: bool = True) -> str:
    """The sets ``rows`` (:class:`StepSets`) as a Markdown table, with the margins each
    joint keeps at its bound (gain margin [dB] / phase margin [deg])."""
    three = lambda v: ", ".join(f"{x:.3g}" for x in v)   # noqa: E731
    head = ("| h | algorithm | A2/A1 [ms] | calm: scale_max[1..3] | calm: rate [1/s] | "
            "extended: scale_max[1..3] | extended: Ki[1..3] [V/(rad s)] | extended: rate "
            "[1/s] |")
    lines = [head + (" margins at the bounds, calm (joint 1; 2; 3) |" if with_margins else ""),
             "|---|---|---|---|---|---|---|---|" + ("---|" if with_margins else "")]
    for s in rows:
        cells = [f"{s.step_s * 1e3:g} ms", s.algorithm, f"{s.A2_ratio * 1e3:g}",
                 three(s.calm_scale_max), f"{s.calm_rate:g}", three(s.extended_scale_max),
                 three(s.Ki), f"{s.extended_rate:g}"]
        if with_margins:
            m = margins_at(s.calm_scale_max, s.A2_ratio, s.step_s, s.algorithm)
            cells.append("; ".join(f"{g:.1f} dB / {p:.0f} deg" for g, p in m))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
