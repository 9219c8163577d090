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

Drawn for speed (docs/performance.md): a bare ``Figure`` on an Agg canvas (no pyplot),
the layout computed once from the texts (:mod:`puma_cosim.study.figure_layout`), each
string measured, laid out and each glyph rendered once per process
(:mod:`puma_cosim.study.agg_text`), lines over time reduced to their axes' pixel
columns (:mod:`puma_cosim.study.decimate`), and the pixels written as an RGB PNG
(:mod:`puma_cosim.study.png`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, NamedTuple

import matplotlib as mpl
import numpy as np
from matplotlib import ticker
from matplotlib.figure import Figure

from puma_cosim.files import write_atomic
from puma_cosim.study import agg_text, figure_layout as layout, png
from puma_cosim.study.decimate import decimate_lines
from puma_cosim.study.columns import AXES, task_space_error

DPI = 120


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=DPI)
    agg_text.Canvas(fig)
    return fig


def _save(fig, path: Path) -> Path:
    """Draw ``fig`` (its lines decimated to the final layout) and write it as PNG."""
    decimate_lines(fig)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    rgb = rgba[:, :, :3]
    if rgba[:, :, 3].min() < 255:     # a transparent figure colour (rcParams): on white
        alpha = rgba[:, :, 3:] / 255.0
        rgb = np.round(rgb * alpha + 255 * (1 - alpha)).astype(np.uint8)
    return write_atomic(path, png.encode(rgb, {"Software": f"Matplotlib version"
                                               f"{mpl.__version__}, https://matplotlib.org/"}))


def _has(results: np.ndarray, pattern: str) -> bool:
    return all(pattern.format(k) in results.dtype.names for k in AXES)


def _stack(results: np.ndarray, pattern: str) -> np.ndarray:
    return np.column_stack([results[pattern.format(k)] for k in AXES])


def _title(run: str, what: str) -> str:
    return f"{run}: {what}" if run else what


WHAT = {"path": "path in task space", "error": "task-space error",
        "voltages": "motor voltages",
        **{f"scaling{k}": f"scaling factor and error, joint {k}" for k in AXES}}
"""What each kind of figure (of :data:`COSTS`) shows: its title after the run's."""


ERROR_FLOOR = 1e-9     # m: log-scale error figures draw smaller errors (and 0) here


class PowerLabels(ticker.LogFormatterSciNotation):
    """A log axis's tick labels as matplotlib's ``LogFormatterSciNotation`` chooses them,
    written in plain text with superscript digits ("10⁻³", "2×10⁻⁴") instead of mathtext
    ("$\\mathdefault{10^{-3}}$"): the same labels, without matplotlib's mathtext parser,
    whose grammar a drawing process builds on first use (0.1 s of a machine's first
    figures)."""

    SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")

    def __call__(self, x, pos=None) -> str:
        label = super().__call__(x, pos)
        start, end = "$\\mathdefault{", "}$"
        if not (label.startswith(start) and label.endswith(end)):
            return label
        body = label[len(start):-len(end)].replace("\\times", "×")
        head, hat, power = body.partition("^{")
        return head + power.rstrip("}").translate(self.SUPERSCRIPT) if hat else body


def plain_log_labels(axis) -> None:
    """:class:`PowerLabels` for the major and minor ticks of the log ``axis``, as
    matplotlib's log scale sets its own (minor ticks labelled where few decades show)."""
    axis.set_major_formatter(PowerLabels())
    axis.set_minor_formatter(PowerLabels())


def error_semilogy(ax, t: np.ndarray, error: np.ndarray, **style) -> bool:
    """The error [m] over ``t`` in mm on a log axis (:func:`plain_log_labels`), floored
    at :data:`ERROR_FLOOR`; whether some value lay below the floor (the caller says so)."""
    ax.semilogy(t, np.maximum(error, ERROR_FLOOR) * 1e3, **style)
    plain_log_labels(ax.yaxis)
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
    plane.set(xlabel="x [m]", ylabel="y [m]")
    plane.set_title("xy plane", y=1.0)      # placed by the caller's layout
    plane.set_aspect("equal", adjustable="datalim")
    plane.legend(fontsize=8, loc="center")
    height.set(xlabel="time [s]", ylabel="z [mm]")
    height.set_title("height z", y=1.0)


COSTS = {"path": 0.16, "error": 0.235, "scaling1": 0.165, "scaling2": 0.15, "scaling3": 0.15,
         "voltages": 0.125}
"""Each kind of figure's cost of drawing paper-a's from scratch, first in its process,
its texts kept by an earlier run: CPU [s] (medians of 3; docs/performance.md), how
:mod:`puma_cosim.study.figure_process` shares them out. (The error figure's largest part
is its 63 ticks.)"""


class Blanks:
    """The run's figures of ``kinds`` (of :data:`COSTS`) before their data: each figure
    with its axes and their ticks (taken from ``store``, a
    :class:`puma_cosim.study.blank_store.BlankStore`, where it holds them, else made and
    kept there), for the run's time ``span`` [s] where the axis is time, so that drawing
    them after the run makes neither; the texts known so far (axis labels, the time axes'
    tick labels, the figures' titles of the run ``title`` if it is given) measured and
    laid out (:func:`agg_text.prepare`) by the process that will draw them. Nothing is
    drawn. :mod:`puma_cosim.study.figure_process` makes them while the run steps (each
    process its own, after it is forked: its fonts its own); :func:`figure_jobs` takes
    each once."""

    def __init__(self, span: tuple[float, float] | None = None, kinds=tuple(COSTS),
                 title: str | None = None, store=None):
        self.made = {}
        lo, hi = span if span and span[1] > span[0] else (0.0, 1.0)
        for kind in [k for k in COSTS if k in kinds]:      # in the order they are drawn
            made = store.take(kind) if store is not None else None
            kept = made is not None
            if not kept:
                made = _new_blank(kind)
                if store is not None:
                    store.keep(kind, made)
            self.made[kind] = made
            axes = _axes_of(kind, made)
            if kept:                             # matplotlib pickles no canvas
                agg_text.Canvas(axes[0].figure)
            for ax in axes:
                if not (kind == "path" and ax is axes[0]):     # the xy plane: not time
                    ax.set_xlim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
                    _make_ticks(ax.xaxis)
                ax.set_autoscalex_on(True)
            texts = list(_known_texts(axes))
            if title is not None:                # the figure's title, where it goes
                texts.append(axes[0].figure.suptitle("") if kind == "path" else axes[0].title)
                texts[-1].set_text(_title(title, WHAT[kind]))
            agg_text.prepare(axes[0].figure, texts)

    def take(self, kind: str):
        """The blank of ``kind`` (``path``, ``error``, ``voltages``: (figure, axes);
        ``scaling1..3``: a :class:`ScalingFigure`), or None if taken or not made."""
        return self.made.pop(kind, None)


def _axes_of(kind: str, blank) -> tuple:
    return (blank.ax, blank.right) if kind.startswith("scaling") else blank[1]


def _new_blank(kind: str):
    """A blank of ``kind`` (as :meth:`Blanks.take` gives it) of no run: its axes, their
    labels, scales and :data:`SPARE_TICKS`."""
    made = _BLANKS[kind]()
    axes = _axes_of(kind, made)
    if kind == "error":
        axes[1].set_yscale("log")
        plain_log_labels(axes[1].yaxis)
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            _make_ticks(axis)
    return made


SPARE_TICKS = {"linear": (12, 0), "log": (6, 30)}
"""Major and minor ticks made on a blank axis of each scale (at least those of its
limits so far): as many as the data's limits are likely to need (paper-a's figures draw
7-11 major ticks on a linear axis, 4 major and 24 minor on the log one; a draw makes
what it lacks, and every tick made costs the drawing process while the run steps)."""


def _make_ticks(axis) -> None:
    """The ticks ``axis`` will likely draw (:data:`SPARE_TICKS`), made beforehand; none
    on an axis not drawn (a twin's shared x axis)."""
    if not axis.get_visible():
        return
    major, minor = SPARE_TICKS.get(axis.get_scale(), (0, 0))
    axis.get_major_ticks(max(major, len(axis.get_majorticklocs())))
    axis.get_minor_ticks(max(minor, len(axis.get_minorticklocs())))


def _known_texts(axes):
    """The texts of ``axes`` before their data: titles, axis labels and the tick labels
    of their limits so far (set on the ticks; each draw sets its own)."""
    for ax in axes:
        yield from (ax.title, ax.xaxis.label, ax.yaxis.label)
        for axis in (ax.xaxis, ax.yaxis):
            if not axis.get_visible():       # a twin's shared x axis: never drawn
                continue
            locs = axis.get_majorticklocs()
            for tick, label in zip(axis.get_major_ticks(len(locs)),
                                   axis.get_major_formatter().format_ticks(locs)):
                tick.label1.set_text(label)
                yield tick.label1


class FigureJob(NamedTuple):
    """Figures of ``kind`` (of :data:`COSTS`) to draw: ``draw()`` writes them and returns
    their paths."""

    kind: str
    draw: Callable[[], list[Path]]


def write_figures(results: np.ndarray, out_dir: Path, title: str = "",
                  plant: str = "plant", trajectory: str = "trajectory",
                  controller: str = "controller", envelope=None) -> list[Path]:
    """Write every figure the recorded columns allow; returns their paths.

    ``envelope``: a :class:`puma_cosim.master.recorders.StepEnvelope` of the voltages; the voltage
    figure then shades, between recorded rows, the range every step covered.
    """
    jobs = figure_jobs(results, out_dir, title, plant, trajectory, controller,
                       None if envelope is None else envelope.table())
    return [path for job in jobs for path in job.draw()]


def figure_jobs(results: np.ndarray, out_dir: Path, title: str = "", plant: str = "plant",
                trajectory: str = "trajectory", controller: str = "controller",
                envelope_table=None, blanks: Blanks | None = None) -> list:
    """The figures of :func:`write_figures` (``envelope_table``: the envelope's
    ``table()``), in its order, as :class:`FigureJob` (one a figure), on ``blanks``
    where given. They are independent: separate processes may draw them
    (:mod:`puma_cosim.study.figure_process`)."""
    out_dir = Path(out_dir)
    take = blanks.take if blanks is not None else (lambda kind: None)
    t = results["time"]
    jobs = []
    pos_name, ref_name = plant + ".pos[{}]", trajectory + ".pos_ref[{}]"
    if _has(results, pos_name) and _has(results, ref_name):
        pos, ref = _stack(results, pos_name), _stack(results, ref_name)
        dist_name = trajectory + ".pos_dist[1]"
        dist = results[dist_name] if dist_name in results.dtype.names else None
        jobs.append(FigureJob("path", lambda: [_save(
            _path_figure(t, pos, ref, title, take("path")), out_dir / "path_3d.png")]))
        jobs.append(FigureJob("error", lambda: [_save(_error_figure(
            t, pos, ref, task_space_error(results, plant, trajectory), dist, title,
            take("error")), out_dir / "task_error.png")]))
    scale_name, err_name = controller + ".scale[{}]", controller + ".dq_err[{}]"
    if _has(results, scale_name) and _has(results, err_name):
        def scaling(k: int) -> list[Path]:
            figure = take(f"scaling{k}") or ScalingFigure()   # each its own, as forked
            figure.show(k, t, results[err_name.format(k)], results[scale_name.format(k)],
                        title)
            return [_save(figure.fig, out_dir / f"scaling_joint{k}.png")]
        jobs += [FigureJob(f"scaling{k}", lambda k=k: scaling(k)) for k in AXES]
    v_name = controller + ".v[{}]"
    if _has(results, v_name):
        voltages = {k: results[v_name.format(k)] for k in AXES}
        jobs.append(FigureJob("voltages", lambda: [_save(_voltage_figure(
            t, voltages, envelope_table, v_name, title, take("voltages")),
            out_dir / "voltages.png")]))
    return jobs


def _blank(size, axes):
    """A new figure of ``size`` [in] and its axes, ``axes(figure)``."""
    fig = _figure(size)
    return fig, tuple(axes(fig))


def _labelled(made, labels):
    """``made`` (a figure and its axes), each axes given its ``labels`` (``set``'s)."""
    for ax, each in zip(made[1], labels):
        ax.set(**each)
    return made


_BLANKS = {"path": lambda: _blank((10, 4.6), lambda f: f.subplots(1, 2)),
           "error": lambda: _labelled(
               _blank((7, 5.5), lambda f: f.subplots(2, 1, sharex=True)),
               [{"ylabel": "error [mm]"}, {"xlabel": "time [s]", "ylabel": "|error| [mm]"}]),
           "voltages": lambda: _labelled(_blank((7, 3.6), lambda f: [f.add_subplot()]),
                                         [{"xlabel": "time [s]", "ylabel": "voltage [V]"}]),
           **{f"scaling{k}": lambda: ScalingFigure() for k in AXES}}


def _voltage_figure(t, voltages: dict, envelope_table, name: str, title: str,
                    blank=None) -> Figure:
    fig, (ax,) = blank or _BLANKS["voltages"]()
    voltage_axes(ax, t, voltages, envelope_table, name)
    ax.set_title(_title(title, WHAT["voltages"]), y=1.0)
    layout.single(fig, ax)
    return fig


def _path_figure(t, pos, ref, title: str, blank=None) -> Figure:
    fig, (plane, height) = blank or _BLANKS["path"]()
    path_axes(plane, height, t, ref, {"wrist centre": pos})
    layout.row(fig, (plane, height), (1, 1.15), fig.suptitle(_title(title, WHAT["path"])))
    return fig


def _error_figure(t, pos, ref, error, dist, title: str, blank=None) -> Figure:
    """The error's components over time above its norm on a log axis, the disturbance
    pulse shaded (``dist``: its x component, or None)."""
    fig, (top, bottom) = blank or _BLANKS["error"]()
    for k, axis in zip(range(3), "xyz"):
        top.plot(t, (ref[:, k] - pos[:, k]) * 1e3, lw=1, label=f"e_{axis}")
    top.set_title(_title(title, WHAT["error"]), y=1.0)
    top.legend(fontsize=8)
    if error_semilogy(bottom, t, error, color="k", lw=1):
        floor_note(bottom)
    bottom.axhline(0.2, color="C3", ls=":", lw=1, label="0.2 mm (paper)")
    if dist is not None and np.any(dist != 0.0):
        on = t[dist != 0.0]
        for ax in (top, bottom):
            ax.axvspan(on[0], on[-1], color="0.85", zorder=0,
                       label="disturbance pulse" if ax is bottom else None)
    bottom.legend(fontsize=8)
    layout.column(fig, (top, bottom))
    return fig


class ScalingFigure:
    """The figure of a joint's scaling factor against its error. It can show one joint
    after another (its axes and ticks made once), but the layout then may round
    differently than on a new one: :func:`figure_jobs` makes one per joint."""

    def __init__(self):
        self.fig = _figure((7, 4))
        self.ax = self.fig.add_subplot()
        self.ax.set_xlabel("time [s]")
        self.ax.tick_params(axis="y", colors="C0")
        self.line, = self.ax.plot([], [], "C0", lw=1)
        self.right = self.ax.twinx()
        self.right.set_ylabel("input scaling factor A [1/rad]", color="C3")
        self.right.tick_params(axis="y", colors="C3")
        self.scale, = self.right.plot([], [], "C3", lw=1.2)
        self.legend = None

    def show(self, k: int, t, error, scale, title: str) -> None:
        """Joint ``k``: its error and scaling factor over ``t``, laid out."""
        ax, right = self.ax, self.right
        self.line.set_data(t, error)
        self.scale.set_data(t, scale)
        for each in (ax, right):
            each.set_autoscale_on(True)
            each.relim()
            each.autoscale_view()
        clipped = _clip_start(ax, t, error)
        ax.set_title(_title(title, WHAT[f"scaling{k}"]), y=1.0)
        ax.set_ylabel(f"joint {k} error J⁻¹e [rad]", color="C0")
        if self.legend is not None:
            self.legend.remove()
        self.legend = self.fig.legend(
            [self.line, self.scale], [f"joint error J⁻¹e{clipped}", "scaling factor A"],
            loc="lower center", ncol=1 if clipped else 2, fontsize=8)
        layout.single(self.fig, ax, right, self.legend)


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
