"""Figures of a run, like the paper's Figures 7-15, written as PNG.

* ``path_3d.png``: the wrist-centre path against the reference (Figs. 7, 13), as the
  paper's 3-D view cannot show it (the circle lies in a plane, the path leaves it by
  millimetres): the xy plane to scale, and z over time;
* ``task_error.png``: the task-space error over time (Figs. 8, 14);
* ``scaling_joint{k}.png``: the input scaling factor against the joint-space
  error of joint k (Figs. 9-11, 15);
* ``voltages.png``: the motor voltages.

Each figure is drawn only when its columns were recorded; files are written
atomically (to a temporary name, then renamed), so a crash never leaves a
half-written PNG.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from puma_cosim.files import replacing  # noqa: E402
from puma_cosim.study.metrics import AXES, task_space_error  # noqa: E402


def _save(fig, path: Path) -> Path:
    try:
        with replacing(path) as part:
            fig.savefig(part, dpi=120, format="png")
    finally:
        plt.close(fig)
    return path


def _has(results: np.ndarray, pattern: str) -> bool:
    return all(pattern.format(k) in results.dtype.names for k in AXES)


def _stack(results: np.ndarray, pattern: str) -> np.ndarray:
    return np.column_stack([results[pattern.format(k)] for k in AXES])


def _title(run: str, what: str) -> str:
    return f"{run}: {what}" if run else what


ERROR_FLOOR = 1e-9     # m: log-scale error figures draw smaller errors (and 0) here


def error_semilogy(ax, t: np.ndarray, error: np.ndarray, **style) -> bool:
    """The error [m] over ``t`` in mm on a log axis, floored at :data:`ERROR_FLOOR`;
    whether some value lay below the floor (the caller says so)."""
    ax.semilogy(t, np.maximum(error, ERROR_FLOOR) * 1e3, **style)
    return bool(np.any(error < ERROR_FLOOR))


def floor_note(ax) -> None:
    """Mark :data:`ERROR_FLOOR` on ``ax``, its legend entry saying that smaller errors are
    drawn there (for the legend drawn after)."""
    floor = f"{ERROR_FLOOR * 1e3:.0e}".replace("e-0", "e-")
    ax.axhline(ERROR_FLOOR * 1e3, color="0.5", ls="--", lw=0.6,
               label=f"{floor} mm: smaller errors drawn here")


def _clip_start(ax, t: np.ndarray, error: np.ndarray) -> str:
    """Scale the error axis to the run after its first tenth when the start is far
    larger (J⁻¹e is large near the shoulder singularity the scenarios start next to);
    what to say about it in the legend ("" if nothing was clipped)."""
    later = error[t >= t[0] + 0.1 * (t[-1] - t[0])]
    if len(later) < 2 or not np.all(np.isfinite(error)):
        return ""
    span = max(np.ptp(later), 1e-12)
    low, high = later.min() - 0.15 * span, later.max() + 0.15 * span
    if error.max() > high + 2 * span or error.min() < low - 2 * span:
        ax.set_ylim(low, high)
        peak = error[np.argmax(np.abs(error))]
        return (f" (off scale at the start, up to {peak:.3g} rad: J⁻¹e is large next to "
                "the shoulder singularity)")
    return ""


def path_axes(plane, height, t: np.ndarray, ref: np.ndarray, paths: dict) -> None:
    """The reference ``ref`` and each of ``paths`` (``{label: positions}``, rows x, y, z
    [m] at ``t``): on ``plane`` the xy plane to scale, with the start, on ``height`` z
    over time in mm."""
    plane.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
    height.plot(t, ref[:, 2] * 1e3, "k--", lw=1)
    for k, (label, pos) in enumerate(paths.items()):
        plane.plot(pos[:, 0], pos[:, 1], color=f"C{k}", lw=1.2, label=label)
        height.plot(t, pos[:, 2] * 1e3, color=f"C{k}", lw=1.2)
    start = next(iter(paths.values()))[0]
    plane.scatter(start[0], start[1], color="C3", s=14, zorder=3, label="start")
    plane.set(xlabel="x [m]", ylabel="y [m]", title="xy plane")
    plane.set_aspect("equal", adjustable="datalim")
    plane.legend(fontsize=8, loc="center")
    height.set(xlabel="time [s]", ylabel="z [mm]", title="height z")


def write_figures(results: np.ndarray, out_dir: Path, title: str = "",
                  plant: str = "plant", trajectory: str = "trajectory",
                  controller: str = "controller", envelope=None) -> list[Path]:
    """Write every figure the recorded columns allow; returns their paths.

    ``envelope``: a :class:`puma_cosim.master.recorders.StepEnvelope` of the voltages; the voltage
    figure then shades, between recorded rows, the range every step covered.
    """
    out_dir = Path(out_dir)
    written: list[Path] = []
    t = results["time"]
    pos_name, ref_name = plant + ".pos[{}]", trajectory + ".pos_ref[{}]"

    if _has(results, pos_name) and _has(results, ref_name):
        pos, ref = _stack(results, pos_name), _stack(results, ref_name)
        fig, (plane, height) = plt.subplots(1, 2, figsize=(10, 4.6), layout="constrained",
                                            width_ratios=(1, 1.15))
        path_axes(plane, height, t, ref, {"wrist centre": pos})
        fig.suptitle(_title(title, "path in task space"))
        written.append(_save(fig, out_dir / "path_3d.png"))

        error = task_space_error(results, plant, trajectory)
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True,
                                          layout="constrained")
        for k, axis in zip(range(3), "xyz"):
            top.plot(t, (ref[:, k] - pos[:, k]) * 1e3, lw=1, label=f"e_{axis}")
        top.set(ylabel="error [mm]", title=_title(title, "task-space error"))
        top.legend(fontsize=8)
        if error_semilogy(bottom, t, error, color="k", lw=1):
            floor_note(bottom)
        bottom.axhline(0.2, color="C3", ls=":", lw=1, label="0.2 mm (paper)")
        bottom.set(xlabel="time [s]", ylabel="|error| [mm]")
        dist_name = trajectory + ".pos_dist[1]"
        if dist_name in results.dtype.names and np.any(results[dist_name] != 0.0):
            on = t[results[dist_name] != 0.0]
            for ax in (top, bottom):
                ax.axvspan(on[0], on[-1], color="0.85", zorder=0,
                           label="disturbance pulse" if ax is bottom else None)
        bottom.legend(fontsize=8)
        written.append(_save(fig, out_dir / "task_error.png"))

    scale_name, err_name = controller + ".scale[{}]", controller + ".dq_err[{}]"
    if _has(results, scale_name) and _has(results, err_name):
        for k in AXES:
            fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
            error = results[err_name.format(k)]
            line, = ax.plot(t, error, "C0", lw=1)
            clipped = _clip_start(ax, t, error)
            ax.set(xlabel="time [s]", title=_title(title, f"scaling factor and error, joint {k}"))
            ax.set_ylabel(f"joint {k} error J⁻¹e [rad]", color="C0")
            ax.tick_params(axis="y", colors="C0")
            right = ax.twinx()
            scale, = right.plot(t, results[scale_name.format(k)], "C3", lw=1.2)
            right.set_ylabel("input scaling factor A [1/rad]", color="C3")
            right.tick_params(axis="y", colors="C3")
            fig.legend([line, scale], [f"joint error J⁻¹e{clipped}", "scaling factor A"],
                       loc="outside lower center", ncol=1 if clipped else 2, fontsize=8)
            written.append(_save(fig, out_dir / f"scaling_joint{k}.png"))

    v_name = controller + ".v[{}]"
    if _has(results, v_name):
        fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
        voltage_axes(ax, t, {k: results[v_name.format(k)] for k in AXES},
                     None if envelope is None else envelope.table(), v_name)
        ax.set(xlabel="time [s]", ylabel="voltage [V]", title=_title(title, "motor voltages"))
        written.append(_save(fig, out_dir / "voltages.png"))
    return written


def voltage_axes(ax, t: np.ndarray, voltages: dict, envelope=None,
                 name: str = "controller.v[{}]") -> None:
    """Draw joint voltages ``{k: v}`` over ``t``; with ``envelope`` (the table of a
    :class:`puma_cosim.master.recorders.StepEnvelope`) shade each joint's every-step range."""
    for k, v in voltages.items():
        line, = ax.plot(t, v, lw=1, label=f"v[{k}]")
        if envelope is not None and name.format(k) in envelope[1]:
            te, (low, high) = envelope[0], envelope[1][name.format(k)]
            ax.fill_between(te, low, high, step="pre", color=line.get_color(), alpha=0.3,
                            lw=0)
    if envelope is not None:
        ax.plot([], [], color="0.6", lw=6, alpha=0.5, label="range of every step")
    ax.legend(fontsize=8, ncol=4)
