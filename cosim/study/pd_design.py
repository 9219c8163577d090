"""PD designs per joint (decoupled) with python-control: gains, margins, sampled-loop limits.

Model: each joint alone (``puma_cosim.study.linearize.joint_model``) at the circle's operating point
(only q1 moves along the circle and D(q) does not depend on q1, so one model holds for
the whole circle):

    G_k(s) = q_k / v_k = r Km / ((J s^2 + b s + kg)(La s + Ra) + r Km Kb r s)

with the PD on the measured error and the measured rate, v = Kp e + Kd de/dt. The
closed-loop characteristic polynomial is

    J La s^3 + (J Ra + b La) s^2 + (b Ra + kg La + r Km Kb r + r Km Kd) s + (kg Ra + r Km Kp)

whose s^2 coefficient the PD cannot touch: **the three closed-loop poles always sum to
-sigma = -(Ra/La + b/J)** (about -335 1/s for every joint, the armature's Ra/La = 333
1/s dominating). The trajectory demands a large Kp: along the circle joint 1 needs a
standing voltage of about 39 V (back-EMF at pi rad/s plus friction), and without
integral action that voltage must come from the error, e = v / Kp. So the design target
is: **a dominant pole pair of damping zeta (default 0.7) and the largest Kp compatible
with it**. With the pole sum fixed, Kp ~ wn^2 p is largest for wn = sigma / (3 zeta),
real pole p = sigma / 3:

    Kp = (J La wn^2 p - kg Ra) / (r Km),
    Kd = (J La (wn^2 + 2 zeta wn p) - b Ra - kg La - r Km Kb r) / (r Km).

The sampled loop (communication step h) is modelled exactly: the loop transfer
(Kp + Kd s) G(s) is discretized with a zero-order hold (``control.c2d``, ``zoh``): the
controller samples q and dq at t_n and holds v; Gauss-Seidel has only the hold; Jacobi
adds one step of delay (v over [t_n+1, t_n+2] from the samples of t_n), a factor z^-1.
The largest stable gain is the factor k on (Kp, Kd) at which the sampled closed loop
first reaches the unit circle (bisection on the roots of its characteristic polynomial).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

from puma_cosim.components.params import PlantParams

from puma_cosim.study import linearize

DEFAULT_ZETA = 0.7
DESIGN_STEP = 1e-4           # s, the scenarios' communication step
DESIGN_TIME = 0.5            # s on the circle (any time: the joint model is the same)
STEPS = (5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3)


@dataclass
class JointDesign:
    """The PD design of one joint and its analysis."""

    joint: int
    constants: dict
    zeta: float
    wn: float
    p: float
    Kp: float
    Kd: float
    bandwidth: float = math.nan                 # closed-loop -3 dB [rad/s]
    continuous: dict = field(default_factory=dict)
    sampled: dict = field(default_factory=dict)  # (algorithm, h) -> margins
    kmax: dict = field(default_factory=dict)     # algorithm -> [(h, k_max)]
    standing_voltage: float = 0.0                # V needed along the circle
    standing_error: float = 0.0                  # rad = standing_voltage / Kp

    def plant(self) -> control.TransferFunction:
        """The joint's transfer function q/v [rad/V]."""
        return linearize.joint_model(self.constants)

    def controller(self, k: float = 1.0) -> control.TransferFunction:
        """The PD, its gains times ``k``."""
        return control.tf([k * self.Kd, k * self.Kp], [1.0])

    def loop(self, k: float = 1.0) -> control.TransferFunction:
        """Controller times plant, the gains times ``k``."""
        return self.controller(k) * self.plant()


def design_joint(c: dict, zeta: float = DEFAULT_ZETA) -> tuple[float, float, float, float]:
    """(Kp, Kd, wn, p) of the maximum-Kp PD with damping ``zeta`` (module docstring)."""
    sigma = (c["J"] * c["Ra"] + c["b"] * c["La"]) / (c["J"] * c["La"])
    wn = sigma / (3.0 * zeta)
    p = sigma - 2.0 * zeta * wn
    jl = c["J"] * c["La"]
    kp = (jl * wn ** 2 * p - c["kg"] * c["Ra"]) / c["rkm"]
    kd = (jl * (wn ** 2 + 2 * zeta * wn * p) - c["b"] * c["Ra"] - c["kg"] * c["La"]
          - c["rkm"] * c["kbr"]) / c["rkm"]
    return kp, kd, wn, p


def margins(sys) -> dict:
    """Gain margin (factor and dB), phase margin [deg] and their frequencies [rad/s].

    A gain margin below 1 (negative in dB) is a lower limit: an open loop with an
    unstable pole stays stable down to that factor of its gain, and above it.
    """
    with warnings.catch_warnings():
        # python-control says, each time, that it falls back to its frequency-response
        # method where the polynomial one may be inaccurate: the values are what we want
        # (tests/study/test_fuzzy_design.py compares them with an independent computation)
        warnings.filterwarnings("ignore", message="stability_margins: Falling back")
        gm, pm, wcg, wcp = control.margin(sys)
    return {"gm": float(gm), "gm_db": float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0
            else float("inf"), "pm_deg": float(pm), "w_gm": float(wcg), "w_pm": float(wcp)}


def sampled_loop(loop: control.TransferFunction, h: float, delay: bool
                 ) -> control.TransferFunction:
    """The loop sampled at ``h`` with a zero-order hold, times z^-1 if ``delay`` (Jacobi)."""
    ld = control.c2d(loop, h, method="zoh")
    if delay:
        ld = ld * control.tf([1.0], [1.0, 0.0], h)
    return ld


def _spectral_radius(loop: control.TransferFunction, h: float, delay: bool, k: float) -> float:
    ld = sampled_loop(loop, h, delay)
    num, den = np.atleast_1d(np.squeeze(ld.num[0][0])), np.atleast_1d(np.squeeze(ld.den[0][0]))
    poly = np.polyadd(den, k * num)
    return float(np.max(np.abs(np.roots(poly))))


def largest_stable_gain(loop: control.TransferFunction, h: float, delay: bool,
                        k_hi: float = 1e4, tol: float = 1e-4) -> float:
    """Largest factor k on the loop gain (k >= 1) with the sampled closed loop stable
    (spectral radius < 1); 0 if unstable already at k = 1, ``k_hi`` if stable up to it.

    The open loop has a pole at or near z = 1 (the joint's integrator, slightly outside
    with gravity's negative stiffness), so the search starts at the design gain, k = 1."""
    if _spectral_radius(loop, h, delay, 1.0) >= 1.0:
        lo, hi = 0.0, 1.0
        if _spectral_radius(loop, h, delay, 1e-3) >= 1.0:
            return 0.0
        lo = 1e-3
    else:
        lo, hi = 1.0, k_hi
        if _spectral_radius(loop, h, delay, hi) < 1.0:
            return k_hi
    while hi / lo > 1.0 + tol:
        mid = math.sqrt(lo * hi)
        if _spectral_radius(loop, h, delay, mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def closed_loop(d: JointDesign, h: float | None = None, delay: bool = False):
    """Closed loop e -> q (unity feedback), continuous or sampled."""
    loop = d.loop() if h is None else sampled_loop(d.loop(), h, delay)
    return control.feedback(loop, 1)


def bandwidth(cl) -> float:
    """Closed-loop -3 dB bandwidth [rad/s] of a continuous system."""
    try:
        return float(control.bandwidth(cl))
    except Exception:                            # noqa: BLE001 - report, do not fail
        return float("nan")


def design(zeta: float = DEFAULT_ZETA, p: PlantParams | None = None, h: float = DESIGN_STEP,
           steps=STEPS, t: float = DESIGN_TIME) -> list[JointDesign]:
    """The three joint designs at the circle's operating point, with their analysis."""
    p = p or PlantParams()
    op = linearize.circle_point(t, p)
    designs = []
    for k, c in enumerate(linearize.joint_constants(op, p)):
        kp, kd, wn, pole = design_joint(c, zeta)
        d = JointDesign(k + 1, c, zeta, wn, pole, kp, kd)
        loop = d.loop()
        d.continuous = margins(loop)
        d.bandwidth = bandwidth(control.feedback(loop, 1))
        for alg, delay in (("gauss-seidel", False), ("jacobi", True)):
            d.sampled[alg] = margins(sampled_loop(loop, h, delay))
            d.kmax[alg] = [(hh, largest_stable_gain(loop, hh, delay)) for hh in steps]
        d.standing_voltage = float(abs(op.v[k]))
        d.standing_error = d.standing_voltage / kp
        designs.append(d)
    return designs


def rounded_gains(designs: list[JointDesign], digits: int = 3) -> tuple[tuple, tuple]:
    """(Kp, Kd) triples rounded to ``digits`` significant digits (the PD defaults)."""
    def r(x):
        return float(f"{x:.{digits}g}")
    return (tuple(r(d.Kp) for d in designs), tuple(r(d.Kd) for d in designs))


def fuzzy_equivalent(A: float = 10.0, Ku: float = 5.0, w: float = 1.0) -> dict:
    """Small-signal PD gains of the fuzzy controller at zero error: the true slopes of
    Table 2's surface, Ku A (9 + 9/w) and Ku A (1 + 3/w), and the centre-rule-only
    reading Ku 9 A1, Ku A2 (which omits the neighbouring constant rules' slopes)."""
    return {"Kp": Ku * A * (9 + 9 / w), "Kd": Ku * A * (1 + 3 / w),
            "Kp_centre_rule": Ku * 9 * A, "Kd_centre_rule": Ku * A}


def coupling_report(p: PlantParams | None = None, designs=None) -> dict:
    """Coupling of the joints at the start and along the circle, and the coupled loop.

    For t in (0 (start, at rest), 0.5, 1.0, 1.5 s on the circle): the largest
    |G_ij / G_ii| and the RGA at the joints' crossover frequencies, and the poles of the
    full 3-joint linear model closed with the designed decoupled PD against the
    decoupled prediction."""
    from puma_cosim.study.scenarios import start_angles

    p = p or PlantParams()
    designs = designs or design(p=p)
    kp = [d.Kp for d in designs]
    kd = [d.Kd for d in designs]
    points = [linearize.start_point(start_angles(), p)] + [
        linearize.circle_point(t, p) for t in (0.5, 1.0, 1.5)]
    wc = float(np.median([d.continuous["w_pm"] for d in designs]))
    out = {"omega": wc, "points": []}
    predicted = np.concatenate([np.roots(np.polyadd(
        d.plant().den[0][0], np.polymul([d.Kd, d.Kp], d.plant().num[0][0])))
        for d in designs])
    out["decoupled_poles"] = sorted(predicted, key=lambda z: z.real)
    for op in points:
        sys = linearize.linearize(op, p)
        cpl = linearize.coupling(sys, wc)
        low = linearize.coupling(sys, 2 * math.pi * 0.5)
        k = np.hstack([np.diag(kp), np.diag(kd), np.zeros((3, 3))])
        poles = np.linalg.eigvals(sys.A - sys.B @ k)
        out["points"].append({
            "label": op.label, "q": op.x[0:3], "dq": op.x[3:6], "v": op.v,
            "max_ratio_wc": cpl["max_offdiag_ratio"], "ratio_wc": cpl["ratio"],
            "rga_wc": cpl["rga"], "max_ratio_trajectory": low["max_offdiag_ratio"],
            "rga_trajectory": low["rga"],
            "coupled_poles": sorted(poles, key=lambda z: z.real)})
    return out


# --------------------------------------------------------------------------- output
def report(designs: list[JointDesign], h: float = DESIGN_STEP, coupling: dict | None = None
           ) -> str:
    """The design report as Markdown text."""
    lines = [f"# PD design per joint (decoupled), damping zeta = {designs[0].zeta}", "",
             "Model at the circle's operating point: J = D_kk + Jm r^2, b = Bm r^2, "
             "kg = dg_k/dq_k; pole sum fixed at -(Ra/La + b/J).", "",
             "| joint | J [kg m^2] | b [N m s/rad] | kg [N m/rad] | wn [rad/s] | p [1/s] "
             "| Kp [V/rad] | Kd [V s/rad] | bandwidth [rad/s] | standing v [V] "
             "| standing e [mrad] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in designs:
        c = d.constants
        lines.append(f"| {d.joint} | {c['J']:.3f} | {c['b']:.2f} | {c['kg']:.2f} | "
                     f"{d.wn:.1f} | {d.p:.1f} | {d.Kp:.0f} | {d.Kd:.1f} | {d.bandwidth:.0f} "
                     f"| {d.standing_voltage:.2f} | {1e3 * d.standing_error:.2f} |")
    lines += ["", f"Margins (gain margin [dB] / phase margin [deg]), sampled at h = {h:g} s:",
              "", "| joint | continuous | ZOH (Gauss-Seidel) | ZOH + one-step delay (Jacobi) |",
              "|---|---|---|---|"]

    def fmt(m):
        gm = "inf" if not np.isfinite(m["gm_db"]) else f"{m['gm_db']:.1f}"
        return f"{gm} dB / {m['pm_deg']:.1f} deg (wc {m['w_pm']:.0f} rad/s)"
    for d in designs:
        lines.append(f"| {d.joint} | {fmt(d.continuous)} | {fmt(d.sampled['gauss-seidel'])} "
                     f"| {fmt(d.sampled['jacobi'])} |")
    lower = [d for d in designs if np.isfinite(d.continuous["gm_db"])
             and d.continuous["gm_db"] < 0]
    if lower:
        names = " and ".join(str(d.joint) for d in lower)
        worst = min(lower, key=lambda d: d.continuous["gm_db"])
        lines += ["", f"A negative continuous gain margin is a lower limit: gravity makes "
                  f"kg < 0 for joint{'s' if len(lower) > 1 else ''} {names} (the arm falls "
                  "away from the operating point), so the open loop has an unstable pole and "
                  "the loop stays stable down to 10^(GM/20) times the design gain "
                  f"({worst.continuous['gm_db']:.1f} dB: 1/{1 / worst.continuous['gm']:.0f} "
                  "of it for joint "
                  f"{worst.joint}) and for any larger gain; sampling adds the upper limit "
                  "of the next table."]
    steps = [hh for hh, _ in designs[0].kmax["jacobi"]]
    lines += ["", "Largest stable gain factor k on (Kp, Kd) against the step h "
              "(Gauss-Seidel / Jacobi):", "",
              "| joint | " + " | ".join(f"h = {hh:g} s" for hh in steps) + " |",
              "|---|" + "---|" * len(steps)]
    for d in designs:
        cells = [f"{g:.2f} / {j:.2f}" for (_, g), (_, j) in
                 zip(d.kmax["gauss-seidel"], d.kmax["jacobi"])]
        lines.append(f"| {d.joint} | " + " | ".join(cells) + " |")
    fz = fuzzy_equivalent()
    lines += ["", "Fuzzy controller near zero error (A = 10, Ku = 5, w = 1): "
              f"Kp = Ku A (9 + 9/w) = {fz['Kp']:.0f} V/rad, Kd = Ku A (1 + 3/w) = "
              f"{fz['Kd']:.0f} V s/rad (the centre rule alone, Ku 9 A1 = "
              f"{fz['Kp_centre_rule']:.0f} and Ku A2 = {fz['Kd_centre_rule']:.0f}, omits "
              "the neighbouring rules' slopes). Its ratio Kd/Kp = (1 + 3/w)/(9 + 9/w) s is "
              "fixed by Table 2 (0.22 s at w = 1); the designs above have Kd/Kp of "
              + ", ".join(f"{d.Kd / d.Kp * 1e3:.1f}" for d in designs) + " ms."]
    if coupling:
        lines += ["", f"Coupling at the crossover ({coupling['omega']:.0f} rad/s) and at the "
                  "trajectory's 0.5 Hz: largest |G_ij/G_ii|, RGA diagonal", "",
                  "| point | max ratio @ wc | RGA diag @ wc | max ratio @ 0.5 Hz "
                  "| RGA diag @ 0.5 Hz | slowest coupled pole |", "|---|---|---|---|---|---|"]
        for pt in coupling["points"]:
            slow = max(pt["coupled_poles"], key=lambda z: z.real)
            lines.append(
                f"| {pt['label']} | {pt['max_ratio_wc']:.3f} | "
                + ", ".join(f"{x:.3f}" for x in np.diag(pt["rga_wc"])) + " | "
                f"{pt['max_ratio_trajectory']:.3f} | "
                + ", ".join(f"{x:.3f}" for x in np.diag(pt["rga_trajectory"]))
                + f" | {slow.real:.1f}{slow.imag:+.1f}j |")
        dec = max(coupling["decoupled_poles"], key=lambda z: z.real)
        lines.append(f"\nSlowest decoupled pole: {dec.real:.1f}{dec.imag:+.1f}j.")
    return "\n".join(lines) + "\n"


# joints 2 and 3 have nearly the same loops: wide under narrow lines, so each stays visible
_JOINT_STYLE = {1: dict(color="C0", lw=2.8, zorder=1), 2: dict(color="C1", lw=1.9, zorder=2),
                3: dict(color="C2", lw=1.0, zorder=3)}
_JOINT_MARKER = {1: "o", 2: "s", 3: "^"}


def write_figures(designs: list[JointDesign], out_dir: Path, h: float = DESIGN_STEP,
                  dpi: int = 100) -> list[Path]:
    """Bode plots of the loops and closed-loop step responses, one column per joint (joints
    2 and 3 are nearly alike), each continuous and sampled under Jacobi at ``h`` and at 10
    ``h``; the largest stable gain against h."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    kinds = (("continuous", None, "-"), (f"Jacobi h = {h:g} s", h, "--"),
             (f"Jacobi h = {10 * h:g} s", 10 * h, ":"))
    fig, axes = plt.subplots(2, len(designs), figsize=(11, 5.8), sharex=True, sharey="row",
                             squeeze=False, layout="constrained")
    for d, (mag, ph) in zip(designs, axes.T):
        loop = d.loop()
        for kind, step, ls in kinds:
            top = math.pi / (step or h) * 0.999     # a sampled loop up to its Nyquist
            w = np.logspace(0, math.log10(top), 600)
            g = np.squeeze(control.frequency_response(
                loop if step is None else sampled_loop(loop, step, True), w).complex)
            mag.semilogx(w, 20 * np.log10(np.abs(g)), ls, color=f"C{d.joint - 1}", label=kind)
            ph.semilogx(w, np.degrees(np.unwrap(np.angle(g))), ls, color=f"C{d.joint - 1}")
        mag.axhline(0, color="k", lw=0.6)
        ph.axhline(-180, color="k", lw=0.6)
        mag.set_title(f"joint {d.joint}: Kp = {d.Kp:.0f} V/rad, Kd = {d.Kd:.3g} V s/rad",
                      fontsize=10)
        ph.set(xlabel="frequency [rad/s]", ylim=(-400, 0))
        mag.legend(fontsize=8, loc="lower left")
    axes[0, 0].set_ylabel("|L| [dB]")
    axes[1, 0].set_ylabel("phase [deg]")
    fig.suptitle("PD loops L = (Kp + Kd s) G: continuous and sampled under Jacobi")
    written.append(_save(fig, out_dir / "pd_bode.png", dpi))

    fig, axes = plt.subplots(1, len(designs), figsize=(11, 3.8), sharey=True, squeeze=False,
                             layout="constrained")
    tt = np.linspace(0, 0.06, 601)
    for d, ax in zip(designs, axes[0]):
        for kind, step, ls in kinds:
            if step is None:
                _, y = control.step_response(closed_loop(d), tt)
                ax.plot(tt * 1e3, np.squeeze(y), ls, color=f"C{d.joint - 1}", label=kind)
                continue
            ts = np.arange(int(round(0.06 / step)) + 1) * step
            _, y = control.step_response(closed_loop(d, step, True), ts)
            ax.step(ts * 1e3, np.squeeze(y), ls, where="post", color=f"C{d.joint - 1}",
                    lw=1.0, label=kind)
        ax.set(xlabel="time [ms]", title=f"joint {d.joint}")
        ax.legend(fontsize=8, loc="lower right")
    axes[0, 0].set_ylabel("q / q_ref")
    fig.suptitle("closed-loop step responses: continuous and sampled under Jacobi")
    written.append(_save(fig, out_dir / "pd_step.png", dpi))

    fig, ax = plt.subplots(figsize=(7, 3.6))
    for d in designs:
        for alg, ls in (("gauss-seidel", "-"), ("jacobi", "--")):
            hs, ks = zip(*d.kmax[alg])
            ax.loglog(hs, ks, ls, marker=_JOINT_MARKER[d.joint], ms=4,
                      label=f"joint {d.joint} {alg}", **_JOINT_STYLE[d.joint])
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set(xlabel="communication step h [s]", ylabel="largest stable gain factor",
           title="sampled PD loop: largest stable k on (Kp, Kd)")
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    written.append(_save(fig, out_dir / "pd_gain_limit.png", dpi))
    return written


def _save(fig, path: Path, dpi: int) -> Path:
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def run(out_dir: Path | None = None, zeta: float = DEFAULT_ZETA, h: float = DESIGN_STEP,
        figures: bool = True) -> tuple[str, list[JointDesign]]:
    """Design, analyse, and (with ``out_dir``) write report.md, design.json and figures."""
    import json

    designs = design(zeta=zeta, h=h)
    cpl = coupling_report(designs=designs)
    text = report(designs, h, cpl)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "report.md").write_text(text)
        data = {"zeta": zeta, "h": h, "joints": [
            {"joint": d.joint, "Kp": d.Kp, "Kd": d.Kd, "wn": d.wn, "p": d.p,
             "bandwidth": d.bandwidth, "continuous": d.continuous, "sampled": d.sampled,
             "kmax": d.kmax, "standing_voltage": d.standing_voltage,
             "standing_error": d.standing_error, "constants": d.constants}
            for d in designs]}
        (out_dir / "design.json").write_text(json.dumps(data, indent=2, default=float) + "\n")
        if figures:
            write_figures(designs, out_dir, h)
    return text, designs
