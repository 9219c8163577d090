"""A run's figures: lines decimated without losing a peak, the layout keeps every text on
the figure, and the forked drawing writes what drawing here writes."""
import os
import signal
import time

import numpy as np
import pytest

from puma_cosim.master.recorders import structured
from puma_cosim.study import decimate, figure_process, plots


def columns_of(x, columns):
    return np.minimum(((x - x[0]) * (columns / (x[-1] - x[0]))).astype(int), columns - 1)


@pytest.mark.parametrize("seed", range(5))
def test_a_single_sample_spike_survives_and_the_envelope_bounds_every_column(seed):
    rng = np.random.default_rng(seed)
    n, columns = int(rng.integers(2_000, 50_000)), int(rng.integers(50, 900))
    x = np.sort(rng.uniform(0, 2, n))
    y = np.sin(7 * x) + 0.01 * rng.standard_normal(n)
    up, down = rng.choice(n, 2, replace=False)
    y[up], y[down] = 40.0, -40.0                       # one sample each
    xd, yd = decimate.envelope(x, y, columns)
    assert len(xd) <= 2 * columns + 2
    assert 40.0 in yd and -40.0 in yd
    keep = decimate.envelope_indices(x, y, columns)
    assert np.all(np.diff(keep) > 0) and keep[0] == 0 and keep[-1] == n - 1
    assert np.array_equal(xd, x[keep]) and np.array_equal(yd, y[keep])  # samples, in order
    col, col_kept = columns_of(x, columns), columns_of(xd, columns)
    for c in np.unique(col):                           # each column's least and largest kept
        assert yd[col_kept == c].min() == y[col == c].min()
        assert yd[col_kept == c].max() == y[col == c].max()


@pytest.mark.parametrize("case", ["short", "nan", "backwards"])
def test_lines_that_gain_nothing_or_have_gaps_are_kept_whole(case):
    x, y = np.linspace(0, 1, 1000), np.cos(np.linspace(0, 30, 1000))
    if case == "nan":
        y[500] = np.nan
    if case == "backwards":
        x = x[::-1]
    columns = 600 if case == "short" else 100
    assert np.array_equal(decimate.envelope_indices(x, y, columns), np.arange(1000))


def test_decimated_lines_keep_their_data_limits():
    fig = plots._figure((7, 3.6))
    ax = fig.add_subplot()
    t = np.linspace(0, 2, 20_001)
    y = np.sin(40 * t)
    y[13_000] = 5.0                            # one sample
    line, = ax.plot(t, y)
    before = ax.get_ylim()
    decimate.decimate_lines(fig)
    assert len(line.get_xdata()) <= 2 * ax.bbox.width + 4
    assert ax.get_ylim() == before and max(line.get_ydata()) == 5.0


def results(n=2001, scale=1.0, offset=0.0):
    """A results table with the columns of every figure."""
    t = np.linspace(0, 2, n)
    names, cols = ["time"], [t]
    for k in (1, 2, 3):
        for name, value in ((f"plant.pos[{k}]", 0.2 * np.sin(t + k)),
                            (f"trajectory.pos_ref[{k}]",   # the error over decades
                             0.2 * np.sin(t + k) + 0.05 * np.exp(-6 * t)),
                            (f"controller.scale[{k}]", offset + scale * (10 + t)),
                            (f"controller.dq_err[{k}]", offset + scale * np.cos(5 * t)),
                            (f"controller.v[{k}]", 30 * np.sin(3 * t + k))):
            names.append(name)
            cols.append(value)
    return structured(names, np.column_stack(cols))


def drawn_tick_labels(axis):
    lo, hi = sorted(axis.get_view_interval())
    return [t.label1 if t.label1.get_visible() else t.label2 for t in axis.get_major_ticks()
            if lo <= t.get_loc() <= hi]


def texts_inside(fig) -> None:
    """Everything drawn within the figure; the y labels clear of their tick labels, the
    titles clear of the offset texts."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    drawn, frame = fig.get_tightbbox(renderer), fig.bbox_inches
    tol = 0.5 / fig.dpi
    assert frame.x0 - tol <= drawn.x0 and drawn.x1 <= frame.x1 + tol, (drawn, frame)
    assert frame.y0 - tol <= drawn.y0 and drawn.y1 <= frame.y1 + tol, (drawn, frame)
    for ax in fig.axes:
        if not ax.yaxis.get_visible():
            continue
        label = ax.yaxis.label.get_window_extent(renderer)
        for tick in drawn_tick_labels(ax.yaxis):
            if tick.get_text():
                assert not label.overlaps(tick.get_window_extent(renderer)), tick.get_text()
        for each in (ax, *[a for a in fig.axes if a is not ax and a.bbox.bounds == ax.bbox.bounds]):
            offset = each.yaxis.offsetText
            if ax.title.get_text() and offset.get_text():
                assert not ax.title.get_window_extent(renderer).overlaps(
                    offset.get_window_extent(renderer)), offset.get_text()


@pytest.mark.parametrize("scale, offset", [(1.0, 0.0), (1e-7, 0.0), (1.0, 123456.0),
                                           (1e4, -3e5)])
def test_the_layout_keeps_wide_tick_labels_and_offset_texts_on_the_figure(scale, offset):
    data = results(scale=scale, offset=offset)
    figure = plots.ScalingFigure()
    for k in (1, 2, 3):
        figure.show(k, data["time"], data[f"controller.dq_err[{k}]"],
                    data[f"controller.scale[{k}]"], "a long run name: paper-b, fuzzy (tuned)")
        texts_inside(figure.fig)
    t = data["time"]
    pos = np.column_stack([data[f"plant.pos[{k}]"] for k in (1, 2, 3)]) * scale + offset
    texts_inside(plots._path_figure(t, pos, pos + 1e-3, "paper-a"))
    texts_inside(plots._error_figure(t, pos, pos + 1e-3, np.full_like(t, 1e-3), None, "x"))


@pytest.mark.parametrize("x, label", [(1e-3, "10⁻³"), (1.0, "10⁰"), (100.0, "10²"),
                                      (1e-12, "10⁻¹²"), (2e-4, "2×10⁻⁴"), (3e5, "3×10⁵")])
def test_log_tick_labels_are_matplotlibs_in_plain_text_with_superscripts(x, label):
    from matplotlib.ticker import LogFormatterSciNotation

    assert plots.PowerLabels()(x) == label
    mathtext = LogFormatterSciNotation()(x)                      # the same label
    assert mathtext.startswith("$") and mathtext.count("10") == label.count("10")


def test_the_error_figures_log_axis_draws_no_mathtext(tmp_path):
    data = results()
    t = data["time"]
    pos = np.column_stack([data[f"plant.pos[{k}]"] for k in (1, 2, 3)])
    fig = plots._error_figure(t, pos, pos + 1e-3, np.full_like(t, 1e-3), None, "x")
    fig.canvas.draw()
    log = fig.axes[1].yaxis
    assert isinstance(log.get_major_formatter(), plots.PowerLabels)
    labels = [tick.label1.get_text() for tick in log.get_major_ticks() if tick.label1.get_text()]
    assert labels and not any("$" in text for text in labels)
    _, (_, blank) = plots.Blanks((0.0, 2.0), ["error"]).take("error")
    assert isinstance(blank.yaxis.get_minor_formatter(), plots.PowerLabels)


def test_the_forked_drawing_writes_the_same_figures_as_drawing_here(tmp_path):
    data = results()
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir(), there.mkdir()
    drawn_here = figure_process.FigureProcess(fork=False).draw(data, here, "run")
    with figure_process.FigureProcess() as process:
        assert process.pid is not None
        drawn_there = process.draw(data, there, "run")
    names = ["path_3d.png", "task_error.png", "scaling_joint1.png", "scaling_joint2.png",
             "scaling_joint3.png", "voltages.png"]
    assert [p.name for p in drawn_here] == [p.name for p in drawn_there] == names
    for name in names:
        assert (here / name).read_bytes() == (there / name).read_bytes(), name


def test_the_next_runs_drawing_takes_its_texts_and_blanks_from_the_store(tmp_path,
                                                                         monkeypatch):
    from puma_cosim.study import agg_text, blank_store

    monkeypatch.setenv("PUMA_COSIM_CACHE", str(tmp_path / "cache"))
    for memo in agg_text._MEMOS.values():      # as in a new run: nothing drawn before
        memo.clear()
    data = results()
    store = tmp_path / "cache" / figure_process.STORE
    blanks = tmp_path / "cache" / blank_store.FOLDER
    drawn = {}
    for run in ("first", "next"):
        (tmp_path / run).mkdir()
        with figure_process.FigureProcess() as process:
            drawn[run] = [p.read_bytes() for p in process.draw(data, tmp_path / run, "run")]
        if run == "first":
            written = store.read_bytes()
            kept = {p.name: p.stat().st_mtime_ns for p in blanks.iterdir()}
    assert store.read_bytes() == written            # the next computed nothing to keep
    assert len(kept) == len(plots.COSTS)            # the next made no blank
    assert {p.name: p.stat().st_mtime_ns for p in blanks.iterdir()} == kept
    assert drawn["next"] == drawn["first"]


SEQUENCE = """\
import sys
sys.path.insert(0, {tests!r})
from test_figures import results
from puma_cosim.study.figure_process import FigureProcess
data = results()
for _ in range(3):               # forked, then drawn here (the fonts open), forked again
    with FigureProcess() as process:
        assert len(process.draw(data, {out!r}, "run")) == 6
    FigureProcess(fork=False).draw(data, {out!r}, "run")
"""


def test_forked_processes_draw_after_this_one_has_drawn_or_not(tmp_path):
    """In a fresh interpreter, as a run: the children's fonts are their own. (A child
    that closed its inherited descriptors lost them once this process had drawn log
    axes: mathtext keeps the fonts it opened, whose file objects then closed numbers
    reused for the child's fonts.)"""
    import subprocess
    import sys
    from pathlib import Path

    code = SEQUENCE.format(tests=str(Path(__file__).parent), out=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_an_error_while_drawing_is_raised_in_the_run(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with figure_process.FigureProcess() as process:
        with pytest.raises(OSError) as raised:
            process.draw(results(), blocker, "run")
    assert raised.value.filename and str(blocker) in raised.value.filename


def test_a_process_not_asked_for_figures_ends_at_once_and_survives_interrupts():
    process = figure_process.FigureProcess()
    os.kill(process.pid, signal.SIGINT)        # a Ctrl-C reaches the whole group
    os.kill(process.pid, signal.SIGTERM)
    time.sleep(0.05)
    assert os.waitpid(process.pid, os.WNOHANG) == (0, 0)     # still there
    started = time.perf_counter()
    process.close()
    assert time.perf_counter() - started < 1.0 and process.pid is None


@pytest.mark.parametrize("title", [None, "run", "another run"])
def test_each_figure_drawn_on_its_blank_is_the_figure_drawn_afresh(tmp_path, title):
    """The blanks (axes, spare ticks, texts measured beforehand, the titles of the run
    named at the fork or of another) change no pixel; the data's limits differ from the
    blanks' and need more ticks than they had."""
    data = results(n=4001, scale=1e3, offset=-17.0)
    blank, fresh = tmp_path / "blank", tmp_path / "fresh"
    blank.mkdir(), fresh.mkdir()
    on_blanks = plots.figure_jobs(data, blank, "run",
                                  blanks=plots.Blanks((0.0, 2.0), title=title))
    afresh = plots.figure_jobs(data, fresh, "run")
    assert [j.kind for j in on_blanks] == [j.kind for j in afresh] == list(plots.COSTS)
    for a, b in zip(on_blanks, afresh):
        for p, q in zip(a.draw(), b.draw()):
            assert p.read_bytes() == q.read_bytes(), p.name


def test_a_blank_is_made_with_its_known_texts_and_spare_ticks():
    made = plots.Blanks((0.0, 2.0), ["voltages", "error", "path"], title="paper-a, fuzzy")
    assert made.take("path")[0]._suptitle.get_text() == "paper-a, fuzzy: path in task space"
    fig, (ax,) = made.take("voltages")
    assert ax.get_title() == "paper-a, fuzzy: motor voltages"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("time [s]", "voltage [V]")
    assert len(ax.xaxis.majorTicks) >= plots.SPARE_TICKS["linear"][0]
    labels = [t.label1.get_text() for t in ax.xaxis.majorTicks]
    assert "0.00" in labels and "2.00" in labels       # the run's span, measured already
    _, (top, bottom) = made.take("error")
    assert len(bottom.yaxis.minorTicks) >= plots.SPARE_TICKS["log"][1]
    assert made.take("error") is None and made.take("path") is None


def test_a_figure_process_is_told_its_run_after_it_is_forked(tmp_path):
    """Forked first, prepared when the run is known (or not at all: draw prepares it);
    the figures are those drawn in this process."""
    data = results(n=2001)
    here, there, unprepared = (tmp_path / name for name in ("here", "there", "unprepared"))
    for folder in (here, there, unprepared):
        folder.mkdir()
    drawn_here = figure_process.FigureProcess(fork=False).draw(data, here, "run")
    with figure_process.FigureProcess() as process:
        assert process.pid is not None
        process.prepare((0.0, 2.0), "run")
        drawn_there = process.draw(data, there, "run")
    with figure_process.FigureProcess() as process:
        process.draw(data, unprepared, "run")
    assert [p.name for p in drawn_there] == [p.name for p in drawn_here]
    for a in drawn_here:
        assert (a.read_bytes() == (there / a.name).read_bytes()
                == (unprepared / a.name).read_bytes()), a.name


def test_the_jobs_are_shared_out_by_cost():
    assert figure_process.groups(plots.COSTS) == ({"error", "scaling2", "voltages"},
                                                  {"path", "scaling1", "scaling3"})
    assert figure_process.split([0.19, 0.21, 0.36, 0.12]) == ([2, 3], [0, 1])
    assert figure_process.split([0.33, 0.25, 0.6, 0.17]) == ([2], [0, 1, 3])
    assert figure_process.split([1.0]) == ([0], [])
    mine, theirs = figure_process.split([0.2] * 5)
    assert sorted(mine + theirs) == list(range(5)) and abs(len(mine) - len(theirs)) == 1


SKIPPED_DOCS = """\
from puma_cosim.study import figure_process
assert figure_process._skip_setter_docs()
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
line = Figure().add_subplot().plot([0, 1])[0]
line.set(lw=3, color="red", label="x")              # aliases too
assert (line.get_linewidth(), line.get_color(), line.get_label()) == (3, "red", "x")
assert not Line2D.set.__doc__                       # not written
assert not figure_process._skip_setter_docs()       # once matplotlib is imported: no more
"""


def test_without_the_setters_docs_every_artists_set_still_sets():
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", SKIPPED_DOCS], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
