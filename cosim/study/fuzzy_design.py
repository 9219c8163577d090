"""Limits of the fuzzy controller from the linear joint models, with python-control.

The ``calm`` and ``extended`` parameter sets of the built-in scenarios
(``puma_cosim.study.scenarios.VARIANTS``) come from here, not from trial runs.

Small-signal law. Near zero error Table 2's surface is the plane
f = c1 z1 + c2 z2 with c1 = 9 + 9/w, c2 = 1 + 3/w (docs/controller.md). With
z1 = A dq and z2 = T A ddq, where T = A2/A1 [s] (the paper has A1 = A2, so T = 1 s),
joint k's controller is the PID

    v = Kp e + Kd de/dt + Ki sum(e h),   Kp = Ku A c1,  Kd = Ku A T c2,

the integral only in the extended controller (``components.controllers.integral_next``:
forward Euler, the state of t_n+1 grows by Ki h e(t_n)). The feed-forward does not
enter the loop: it is a function of the reference.

Sampled loop. Joint k alone at the circle's operating point (``puma_cosim.study.linearize``:
the inertia, friction and gravity stiffness of that pose; D(q) does not depend on q1,
so one model holds along the whole circle), G_k(s) = q_k / v_k. The controller
samples q and dq at t_n and its voltage is held over the step, so

    L(z) = D(z) [ Z{(Kp + Kd s) G}(z) + Ki h / (z - 1) Z{G}(z) ],

Z{.} the zero-order-hold discretization at h (``control.c2d``), D = z^-1 under
Jacobi (the voltage of doStep(t_n) is applied from t_n+1), 1 under Gauss-Seidel.

Derivation, for the worst case the sets must carry: the largest step ``H_MAX`` = 1 ms
with Jacobi's delay.

1. **T** maximises the range of A over which the weakest joint keeps a gain margin of
   ``GAIN_MARGIN`` (6 dB) and a phase margin of ``PHASE_MARGIN`` (30 deg):
   T* = argmax_T min_k A_max,k(T), over the E12 values from 1 ms to 1 s, no integral.
   Table 2 ties Kd/Kp to T c2/c1, at the paper's T = 1 s at least 0.11 s; such a
   derivative gain cannot be carried by a loop sampled at 1 ms with a step of delay
   (joint 3 is unstable above A = 3.9 at w = 1, below the paper's A0 = 10).
2. **scale_max** = min_k A_max,k(T*), with and without the integral: every A the
   mechanism can reach keeps both margins at 1 ms under Jacobi, more at smaller steps
   and under Gauss-Seidel.
3. **Ki** (extended): the integral corner Ki/Kp a quarter of the PD loop's gain
   crossover wc at A0 (the smallest gain, where the integral costs the most phase):
   Ki_k = Kp_k(A0) wc_k / 4, which costs atan(1/4) = 14 deg of phase margin at A0.
4. **thresholds** (calm set): the mechanism must engage along the circle, where the
   proportional part alone holds the standing voltage v_s (39 V at joint 1): twice the
   joint error at which Ku f(A0 e, 0) = v_s on the static surface. The extended set keeps
   the paper's thresholds: with feed-forward and integral its errors fall below them.

:func:`check` reports the margins of every (A, h, algorithm) corner with the integral,
the figures behind docs/controller.md's design table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from puma_cosim.components.fuzzy import TSFuzzySystem, default_rules
from puma_cosim.components.params import PlantParams

from puma_cosim.study import linearize
from puma_cosim.study.pd_design import DESIGN_TIME

H_MAX = 1e-3                 # s, the largest communication step the sets must carry
GAIN_MARGIN = 2.0            # loop gain factor kept at H_MAX under Jacobi (6 dB)
PHASE_MARGIN = 30.0          # deg, kept at H_MAX under Jacobi
INTEGRAL_CORNER = 0.25       # Ki / Kp as a fraction of the crossover at A0
A0, KU, WIDTH = 10.0, 5.0, 1.0   # the paper's values, kept
CHECK_STEPS = (1e-4, 1e-3)


def slopes(w: float) -> tuple[float, float]:
    """(c1, c2): the slopes of Table 2's surface at the origin for universe width ``w``."""
    return 9.0 + 9.0 / w, 1.0 + 3.0 / w


def joint_plant(c: dict) -> control.StateSpace:
    """Joint constants ``c`` (``puma_cosim.study.linearize.joint_constants``) as a state-space
    model: states q [rad], dq [rad/s], i [A]; input v [V]; outputs q, dq."""
    a = [[0.0, 1.0, 0.0],
         [-c["kg"] / c["J"], -c["b"] / c["J"], c["rkm"] / c["J"]],
         [0.0, -c["kbr"] / c["La"], -c["Ra"] / c["La"]]]
    return control.ss(a, [[0.0], [0.0], [1.0 / c["La"]]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                      [[0.0], [0.0]])


def sampled_loop(c: dict, A: float, T: float, h: float, delay: bool, ki: float = 0.0,
                 w: float = WIDTH, ku: float = KU) -> control.StateSpace:
    """L(z) of joint constants ``c`` (module docstring), in state space, at scaling A,
    ratio T [s], step h [s], integral gain ki [V/(rad s)]: from the plant's input
    voltage to the voltage the controller commands (unity negative feedback closes it).

    States: the plant's (ZOH at h), the integral if ``ki`` (forward Euler, as the
    controller), and under Jacobi the command held back one step. State space keeps
    the double pole near z = 1 (the joint's and the integral's) well conditioned.
    """
    c1, c2 = slopes(w)
    plant = control.c2d(joint_plant(c), h, "zoh")
    a, b = np.asarray(plant.A), np.asarray(plant.B)
    out = np.array([[ku * A * c1, ku * A * T * c2, 0.0]])    # Kp q + Kd dq at t_n
    if ki:                     # the integral: its own state, fed by q, added to the command
        a = np.block([[a, np.zeros((3, 1))], [ki * h * np.eye(1, 3), np.ones((1, 1))]])
        b = np.vstack([b, [[0.0]]])
        out = np.hstack([out, [[1.0]]])
    if delay:                  # Jacobi: the command of t_n is applied from t_n+1
        n = len(a)
        a = np.block([[a, np.zeros((n, 1))], [out, np.zeros((1, 1))]])
        b = np.vstack([b, [[0.0]]])
        out = np.eye(1, n + 1, n)
    return control.ss(a, b, out, [[0.0]], h)


def gain_margin(loop: control.StateSpace, k_hi: float = 1e4, tol: float = 1e-3) -> float:
    """Largest factor k >= 1 on the whole loop with the closed loop stable (bisection on
    the spectral radius); 0 if unstable at k = 1, ``k_hi`` if stable up to it."""
    a, b, c = (np.asarray(x) for x in (loop.A, loop.B, loop.C))

    def stable(k):
        return np.max(np.abs(np.linalg.eigvals(a - k * (b @ c)))) < 1.0
    if not stable(1.0):
        return 0.0
    lo, hi = 1.0, k_hi
    if stable(hi):
        return hi
    while hi / lo > 1.0 + tol:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def response(loop: control.StateSpace, omega: np.ndarray) -> np.ndarray:
    """L(e^{j omega h}) of a sampled single-input single-output loop at ``omega`` [rad/s]."""
    a, b, c = (np.asarray(x) for x in (loop.A, loop.B, loop.C))
    z = np.exp(1j * np.asarray(omega, float) * loop.dt)
    x = np.linalg.solve(z[:, None, None] * np.eye(len(a)) - a, np.broadcast_to(
        b, (len(z),) + b.shape))
    return (c @ x)[:, 0, 0]


def crossover_margin(loop: control.StateSpace, points: int = 400) -> tuple[float, float]:
    """(phase margin [deg], its frequency [rad/s]) at the gain crossover |L| = 1 up to
    the Nyquist frequency (the smallest margin if |L| crosses 1 more than once; inf and
    nan if it never does). A log grid, then bisection on each crossing."""
    top = math.pi / loop.dt
    omega = np.geomspace(1e-2, top * (1 - 1e-9), points)
    mag = np.abs(response(loop, omega))
    found = []
    for i in np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]:
        lo, hi = omega[i], omega[i + 1]
        for _ in range(40):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if abs(response(loop, [mid])[0]) >= 1.0 else (lo, mid)
        w = math.sqrt(lo * hi)
        pm = (180.0 + math.degrees(np.angle(response(loop, [w])[0]))) % 360.0
        found.append((pm - 360.0 if pm > 180.0 else pm, w))
    return min(found) if found else (math.inf, math.nan)


def phase_margin(loop: control.StateSpace) -> float:
    """Phase margin [deg] at the gain crossover."""
    return crossover_margin(loop)[0]


def robust(loop: control.StateSpace, gm: float = GAIN_MARGIN,
           pm: float = PHASE_MARGIN) -> bool:
    """Gain margin >= ``gm`` (a factor; GAIN_MARGIN: 6 dB) and phase margin >= ``pm``
    [deg] (PHASE_MARGIN)."""
    return gain_margin(loop) >= gm and phase_margin(loop) >= pm


def largest_scale(c: dict, T: float, h: float = H_MAX, delay: bool = True, ki: float = 0.0,
                  tol: float = 1e-3, gm: float = GAIN_MARGIN, pm: float = PHASE_MARGIN
                  ) -> float:
    """The largest A >= A0 at which joint ``c``'s sampled loop keeps both margins (``gm``
    a factor, ``pm`` [deg]); 0 if it does not at A0.

    Without the integral the loop is linear in A, so the gain margin alone allows
    A_lim / gm; the phase margin may allow less (bisection below that). The
    integral's fixed gain breaks the linearity: bisection up to 1.5 times the value
    without it.
    """
    def ok(a):
        return robust(sampled_loop(c, a, T, h, delay, ki), gm, pm)
    if not ok(A0):
        return 0.0
    if ki:
        hi = 1.5 * largest_scale(c, T, h, delay, gm=gm, pm=pm)
    else:
        hi = stability_limit(c, T, h, delay) / gm
        if ok(hi):
            return hi
        hi *= 1.0 + tol      # the gain margin holds up to hi: only the phase can fail
    lo = A0
    while hi / lo > 1.0 + tol:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


E12 = (1.0, 1.2, 1.5, 1.8, 2.2, 2.7, 3.3, 3.9, 4.7, 5.6, 6.8, 8.2)


def best_ratio(constants: list[dict], decades=(-3, -2, -1), h: float = H_MAX,
               delay: bool = True) -> float:
    """T* [s]: the value of the E12 series in [1 ms, 1 s) that maximises
    min_k largest_scale(c_k, T) at step ``h`` [s] (default H_MAX) with (``delay``,
    Jacobi) or without the step of delay, no integral (a fixed candidate set keeps the
    result independent of a search tolerance)."""
    candidates = [round(m * 10.0 ** d, 12) for d in decades for m in E12]
    return max(candidates, key=lambda t: min(largest_scale(c, t, h, delay)
                                             for c in constants))


def crossover(loop: control.StateSpace) -> float:
    """Gain-crossover frequency [rad/s] of a sampled loop."""
    return crossover_margin(loop)[1]


def standing_error(v: float, A: float, w: float = WIDTH, ku: float = KU) -> float:
    """|e| [rad] at which the static surface gives Ku f(A e, 0) = |v| (bisection)."""
    f = TSFuzzySystem(default_rules(), w).evaluate
    target = abs(v) / ku
    lo, hi = 0.0, w / A
    if ku * f(A * hi, 0.0) < abs(v):
        raise ValueError(f"the surface cannot hold {v} V without a rate error")
    while hi - lo > 1e-12:
        mid = (lo + hi) / 2.0
        lo, hi = (mid, hi) if f(A * mid, 0.0) < target else (lo, mid)
    return hi


@dataclass
class Design:
    """The derived values and the linear analysis behind them."""

    ratio: float                             # T = A2/A1 [s]
    scale_max: float                         # both sets, with and without the integral
    Ki: tuple[float, float, float]           # [V/(rad s)]
    crossovers: list[float]                  # wc per joint at A0, H_MAX, Jacobi [rad/s]
    thresholds: tuple[float, float, float]   # calm set [rad]
    standing_voltages: list[float]           # [V] along the circle
    constants: list[dict] = field(default_factory=list)

    def rounded(self) -> dict:
        """The values as the scenario sets carry them (3 significant digits, bounds down)."""
        r = _round
        return {"A2_ratio": r(self.ratio), "scale_max": _floor(self.scale_max),
                "Ki": tuple(r(k) for k in self.Ki),
                "threshold": tuple(r(t) for t in self.thresholds)}


def _round(x: float, digits: int = 3) -> float:
    return float(f"{x:.{digits}g}")


def _floor(x: float) -> float:
    """Down to 3 significant digits (a bound rounded up could lose its margin)."""
    digits = 2 - math.floor(math.log10(abs(x)))
    return math.floor(x * 10.0 ** digits) / 10.0 ** digits


def design(p: PlantParams | None = None, t: float = DESIGN_TIME) -> Design:
    """Steps 1-4 of the module docstring at the circle's operating point."""
    p = p or PlantParams()
    op = linearize.circle_point(t, p)
    constants = linearize.joint_constants(op, p)
    ratio = best_ratio(constants)
    c1, _ = slopes(WIDTH)
    wc = [crossover(sampled_loop(c, A0, ratio, H_MAX, True)) for c in constants]
    ki = tuple(KU * A0 * c1 * INTEGRAL_CORNER * w for w in wc)
    scale_max = min(min(largest_scale(c, ratio), largest_scale(c, ratio, ki=k))
                    for c, k in zip(constants, ki))
    thresholds = tuple(2.0 * standing_error(v, A0) for v in op.v)
    return Design(ratio, scale_max, ki, wc, thresholds, [float(v) for v in op.v],
                  constants)


def stability_limit(c: dict, T: float, h: float = H_MAX, delay: bool = True) -> float:
    """The A at which joint ``c``'s sampled loop (no integral) becomes unstable: the loop
    is linear in A, so A = 1 times its gain margin."""
    return gain_margin(sampled_loop(c, 1.0, T, h, delay), k_hi=1e5)


def check(d: Design, steps=CHECK_STEPS) -> list[dict]:
    """Margins of the sampled loops of ``d``: the calm set (no integral, A0 and its
    bound) and the extended set (integral, A0 and its bound), for every step in
    ``steps`` under both algorithms."""
    rows = []
    top = d.rounded()["scale_max"]            # the bound as the sets carry it
    sets = (("calm", False, top), ("extended", True, top))
    for k, c in enumerate(d.constants):
        for name, integral, top in sets:
            ki = d.Ki[k] if integral else 0.0
            for h in steps:
                for algorithm, delay in (("gauss-seidel", False), ("jacobi", True)):
                    for A in (A0, top):
                        loop = sampled_loop(c, A, d.ratio, h, delay, ki)
                        rows.append({"joint": k + 1, "set": name, "h": h,
                                     "algorithm": algorithm, "A": A,
                                     "gain_margin": gain_margin(loop),
                                     "phase_margin": phase_margin(loop),
                                     "crossover": crossover(loop)})
    return rows


def report(d: Design, rows: list[dict] | None = None) -> str:
    """The derivation as Markdown: the derived values, then the margins of :func:`check`."""
    rows = rows if rows is not None else check(d)
    paper = [stability_limit(c, 1.0) for c in d.constants]
    mine = [stability_limit(c, d.ratio) for c in d.constants]
    ms = lambda x: f"{1e3 * x:.3g} ms"   # noqa: E731
    lines = [
        f"Joint models at the circle's operating point; worst case h = {ms(H_MAX)} under "
        f"Jacobi; margins kept: {20 * math.log10(GAIN_MARGIN):.0f} dB and "
        f"{PHASE_MARGIN:.0f} deg; A0 = {A0:g}, Ku = {KU:g} V, w = {WIDTH:g}.",
        "",
        "| quantity | joint 1 | joint 2 | joint 3 | rule |",
        "|---|---|---|---|---|",
        "| stability limit of A with the paper's A1 = A2 (T = 1 s) | "
        + " | ".join(f"{x:.3g}" for x in paper) + " | the loop's gain margin at A = 1 |",
        f"| stability limit of A with T = {ms(d.ratio)} | "
        + " | ".join(f"{x:.3g}" for x in mine) + " | |",
        f"| A2/A1 = T | {ms(d.ratio)} | | | maximises the smallest joint's range of A "
        "that keeps both margins |",
        f"| scale_max | {d.rounded()['scale_max']:g} | | | the end of that range "
        f"({d.scale_max:.5g}, rounded down; joint {1 + int(np.argmin(mine))} limits) |",
        "| crossover at A0 [rad/s] | " + " | ".join(f"{w:.3g}" for w in d.crossovers)
        + " | |",
        "| Ki [V/(rad s)] (extended) | " + " | ".join(f"{k:.0f}" for k in d.rounded()["Ki"])
        + f" | Kp(A0) wc {INTEGRAL_CORNER:g}: the integral corner a quarter of wc |",
        "| standing voltage on the circle [V] | "
        + " | ".join(f"{v:.3g}" for v in d.standing_voltages) + " | inverse dynamics |",
        "| threshold [rad] (calm) | " + " | ".join(f"{t:.3g}" for t in d.thresholds)
        + " | twice the error that holds the standing voltage at A0 |",
        "",
        "Margins of the sampled loops, gain margin [dB] / phase margin [deg], at A0 and "
        "at scale_max:",
        "",
        "| set | h | algorithm | joint 1 | joint 2 | joint 3 |",
        "|---|---|---|---|---|---|",
    ]
    keyed: dict = {}
    for r in rows:
        keyed.setdefault((r["set"], r["h"], r["algorithm"]), {}).setdefault(
            r["joint"], []).append(r)
    for (name, h, algorithm), joints in keyed.items():
        cells = []
        for k in sorted(joints):
            cells.append(", ".join(f"{20 * math.log10(r['gain_margin']):.1f} / "
                                   f"{r['phase_margin']:.0f}" for r in joints[k]))
        lines.append(f"| {name} | {ms(h)} | {algorithm} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
