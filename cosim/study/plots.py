"""Figures of a run, like the paper's Figures 7-15, written as PNG.

* ``path_3d.png``: the wrist-centre path against the reference (Figs. 7, 13);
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
from matplotlib.ticker import MaxNLocator  # noqa: E402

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


def _clip_start(ax, t: np.ndarray, error: np.ndarray) -> None:
    """Scale the error axis to the run after its first tenth when the start is far
    larger (J⁻¹e is large near the shoulder singularity the scenarios start next to),
    saying so on the axes."""
    later = error[t >= t[0] + 0.1 * (t[-1] - t[0])]
    if len(later) < 2 or not np.all(np.isfinite(error)):
        return
    span = max(np.ptp(later), 1e-12)
    low, high = later.min() - 0.15 * span, later.max() + 0.15 * span
    if error.max() > high + 2 * span or error.min() < low - 2 * span:
        ax.set_ylim(low, high)
        peak = error[np.argmax(np.abs(error))]
        ax.text(0.99, 0.04, f"off scale at the start (up to {peak:.3g} rad): J⁻¹e is "
                "large next to the shoulder singularity", transform=ax.transAxes,
                ha="right", va="bottom", fontsize=7, color="C0")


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
        fig = plt.figure(figsize=(6.5, 5.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
        ax.plot(*ref.T, "k--", lw=1, label="reference")
        ax.plot(*pos.T, "C0", lw=1.2, label="wrist centre")
        ax.scatter(*pos[0], color="C3", s=12, label="start")
        ax.set_title(_title(title, "path in task space"))
        ax.set_xlabel("x [m]", labelpad=12)
        ax.set_ylabel("y [m]", labelpad=12)
        spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
        ax.set_box_aspect(spans, zoom=0.9)   # metres alike on every axis: no false plunge
        ax.view_init(elev=28, azim=-60)
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MaxNLocator(4))
        z = np.concatenate([pos[:, 2], ref[:, 2]])
        ax.set_zticks([round(float(z.mean()), 2)])      # its few cm would crowd ticks
        ax.set_zlabel(f"z [m] ({z.min():.3f} to {z.max():.3f})", labelpad=2)
        ax.legend(loc="upper left", fontsize=8)
        written.append(_save(fig, out_dir / "path_3d.png"))

        error = task_space_error(results, plant, trajectory)
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True,
                                          layout="constrained")
        for k, axis in zip(range(3), "xyz"):
            top.plot(t, (ref[:, k] - pos[:, k]) * 1e3, lw=1, label=f"e_{axis}")
        top.set(ylabel="error [mm]", title=_title(title, "task-space error"))
        top.legend(fontsize=8)
        bottom.semilogy(t, np.maximum(error, 1e-9) * 1e3, "k", lw=1)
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
            fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
            error = results[err_name.format(k)]
            ax.plot(t, error, "C0", lw=1)
            _clip_start(ax, t, error)
            ax.set(xlabel="time [s]", ylabel=f"joint {k} error J⁻¹e [rad]",
                   title=_title(title, f"scaling factor and error, joint {k}"))
            right = ax.twinx()
            right.plot(t, results[scale_name.format(k)], "C3", lw=1.2)
            right.set_ylabel("input scaling factor A [1/rad]", color="C3")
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
