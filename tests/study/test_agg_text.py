"""Agg text with its sizes, layouts and glyph bitmaps memoized draws matplotlib's pixels."""
import pickle

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg, get_hinting_flag
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties

from puma_cosim.study import agg_text


def drawn(canvas_class, shift=0.0) -> np.ndarray:
    """A figure of varied texts (sizes, rotations, mathtext, a log axis, unicode, texts
    not antialiased), moved by ``shift`` [in] within it, drawn on ``canvas_class``."""
    fig = Figure(figsize=(5, 3.5), dpi=120)
    canvas_class(fig)
    ax = fig.add_axes((0.2 + shift, 0.2, 0.6, 0.6))
    ax.plot([0.1, 0.7, 2.0], [1e-3, 3.0, 0.2])
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("joint 1 error J⁻¹e [rad]")
    ax.set_title("a title, 12 pt: scaling factor and error", fontsize=12)
    ax.text(0.3, 0.5, "not antialiased −0.05", antialiased=False, fontsize=7)
    ax.text(1.0, 0.02, r"$\alpha_i^2 = 10^{-3}$", rotation=30)
    ax.legend(["a legend entry"], fontsize=8)
    fig.suptitle("suptitle at y = 0.97", y=0.97)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


@pytest.mark.parametrize("shift", [0.0, 0.0137, 0.0371])
def test_the_memoized_text_draws_the_pixels_of_matplotlibs(shift):
    plain = drawn(FigureCanvasAgg, shift)
    assert np.array_equal(drawn(agg_text.Canvas, shift), plain)
    assert np.array_equal(drawn(agg_text.Canvas, shift), plain)      # from the memos


@pytest.mark.skipif(not agg_text.PER_GLYPH, reason="matplotlib renders whole strings")
def test_a_glyph_moved_by_whole_pixels_is_its_bitmap_moved():
    prop = FontProperties(size=10)
    renderer = agg_text.Canvas(Figure(dpi=120)).get_renderer()
    matrix = np.array([[0x10000, 0], [0, 0x10000]])
    for name, index, _, _ in renderer.layout("ag0.5−J⁻¹e", prop):
        font = agg_text._font(name)
        for fx, fy in [(0, 0), (13, 37), (63, 1)]:
            bitmaps = []
            for kx, ky in [(0, 0), (5, 7), (123, 456), (-3, 2)]:
                font.set_size(10, 120)
                font._set_transform(matrix, [64 * kx + fx, 64 * ky + fy])
                bitmap = font._render_glyph(index, get_hinting_flag(),
                                            agg_text.RenderMode.NORMAL)
                bitmaps.append((np.array(bitmap.buffer).tobytes(), bitmap.left - kx,
                                bitmap.top - ky))
            assert len(set(bitmaps)) == 1


def test_prepared_texts_are_measured_and_laid_out_before_they_are_drawn():
    fig = Figure(dpi=120)
    agg_text.Canvas(fig)
    ax = fig.add_subplot()
    ax.set_xlabel("prepared label 0123")
    other = ax.set_ylabel("not prepared 4567")
    prop = ax.xaxis.label.get_fontproperties()
    renderer = fig.canvas.get_renderer()
    agg_text.prepare(fig, [ax.xaxis.label])
    face, flags = agg_text._face(prop), agg_text._hinting()
    assert (face, 120, "prepared label 0123", flags) in agg_text._SIZES
    assert (face, 120, "not prepared 4567", flags) not in agg_text._SIZES
    if agg_text.PER_GLYPH:
        assert (face, 120, "prepared label 0123", flags, None, None) in agg_text._LAYOUTS
    assert renderer.get_text_width_height_descent("prepared label 0123", prop, False) \
        == FigureCanvasAgg(Figure(dpi=120)).get_renderer().get_text_width_height_descent(
            "prepared label 0123", prop, False)


# ------------------------------------------------------------------ the store
@pytest.fixture
def fresh():
    """This process's memos emptied and no store in use, as in a new process; again after."""
    def empty():
        for memo in (*agg_text._MEMOS.values(), agg_text._FACES, agg_text._FONTS):
            memo.clear()
        agg_text._STORE = None
    empty()
    yield empty
    empty()


def entries(path) -> dict:
    """The number of entries of each table of the store file ``path``."""
    return {name: len(table) for name, table in agg_text.Store(path).tables.items()}


@pytest.mark.skipif(not agg_text.PER_GLYPH, reason="matplotlib renders whole strings")
def test_a_stored_text_draws_matplotlibs_pixels_in_the_next_process_computing_nothing(
        fresh, tmp_path):
    store = tmp_path / "text.pickle"
    plain = drawn(FigureCanvasAgg, 0.0137)
    agg_text.use_store(store)
    assert np.array_equal(drawn(agg_text.Canvas, 0.0137), plain)
    assert agg_text._STORE.computed > 0
    agg_text.save_store()
    assert all(entries(store).values())
    fresh()                                           # the next process
    agg_text.use_store(store)
    assert np.array_equal(drawn(agg_text.Canvas, 0.0137), plain)
    assert agg_text._STORE.computed == 0
    written = store.stat().st_mtime_ns
    agg_text.save_store()                             # nothing new: not written
    assert store.stat().st_mtime_ns == written


STORE_OTHER_PROCESS = """\
import sys
sys.path.insert(0, {tests!r})
from matplotlib.figure import Figure
from puma_cosim.study import agg_text
agg_text.use_store({store!r})
fig = Figure(dpi=120)
agg_text.Canvas(fig)
fig.text(0.1, 0.5, "drawn by the other process 89")
fig.canvas.draw()
agg_text.save_store()
"""


def small_figure(text: str) -> np.ndarray:
    fig = Figure(dpi=120)
    agg_text.Canvas(fig)
    fig.text(0.1, 0.5, text)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


def test_what_another_process_stored_meanwhile_is_kept(fresh, tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    store = tmp_path / "text.pickle"
    agg_text.use_store(store)                          # empty as this process starts
    small_figure("drawn by this process 12")
    code = STORE_OTHER_PROCESS.format(tests=str(Path(__file__).parent), store=str(store))
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    other = entries(store)
    agg_text.save_store()
    assert all(n > other[name] for name, n in entries(store).items()
               if name in ("sizes", "layouts", "glyphs"))   # (the same font; no mathtext)
    fresh()
    agg_text.use_store(store)
    small_figure("drawn by this process 12")
    small_figure("drawn by the other process 89")
    assert agg_text._STORE.computed == 0


def test_a_store_keeps_the_entries_its_writer_used_first(fresh, tmp_path, monkeypatch):
    store = tmp_path / "text.pickle"
    agg_text.use_store(store)
    small_figure("first 1")
    agg_text.save_store()
    fresh()
    monkeypatch.setattr(agg_text, "STORE_LIMIT", 3)
    agg_text.use_store(store)
    small_figure("second 2")
    used = {name: list(memo)[:3] for name, memo in agg_text._MEMOS.items()}
    agg_text.save_store()
    kept = agg_text.Store(store).tables
    assert all(len(table) <= 3 for table in kept.values()) and len(kept["glyphs"]) == 3
    for name, keys in used.items():
        assert list(kept[name])[:len(keys)] == keys


def stored(store, tmp_path, **changes) -> None:
    """``store`` written by a process that drew a small figure, then rewritten with its
    ``changes`` (keys of the file's top level)."""
    agg_text.use_store(store)
    small_figure("a stored text 3")
    agg_text.save_store()
    kept = pickle.loads(store.read_bytes())
    store.write_bytes(pickle.dumps({**kept, **changes}))


class Planted:
    """What a pickle would run when loaded: make the folder ``path``."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        import os
        return os.mkdir, (str(self.path),)


@pytest.mark.parametrize("change", ["other matplotlib", "font changed", "not plain",
                                    "torn"])
def test_a_store_that_is_not_this_ones_is_taken_as_empty(fresh, tmp_path, change):
    store = tmp_path / "text.pickle"
    planted = tmp_path / "planted"
    if change == "other matplotlib":
        stored(store, tmp_path, valid_for=(1, "3.0.0", "2.6.1", None, True))
    elif change == "font changed":
        agg_text.use_store(store)
        small_figure("a stored text 3")
        agg_text.save_store()
        kept = pickle.loads(store.read_bytes())
        name = next(iter(kept["fonts"]))
        kept["fonts"][name] = (kept["fonts"][name][0] + 1, kept["fonts"][name][1])
        store.write_bytes(pickle.dumps(kept))
    elif change == "not plain":
        stored(store, tmp_path, planted=Planted(planted))
    else:
        stored(store, tmp_path)
        store.write_bytes(store.read_bytes()[:-100])
    fresh()
    assert entries(store) == {name: 0 for name in agg_text._MEMOS}
    assert not planted.exists()
    agg_text.use_store(store)
    assert np.array_equal(small_figure("a stored text 3"), plain_small("a stored text 3"))
    assert agg_text._STORE.computed > 0


def plain_small(text: str) -> np.ndarray:
    fig = Figure(dpi=120)
    FigureCanvasAgg(fig)
    fig.text(0.1, 0.5, text)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


def test_a_store_that_cannot_be_written_leaves_the_drawing_as_it_is(fresh, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    agg_text.use_store(blocker / "text.pickle")       # its folder is a file
    assert np.array_equal(small_figure("not kept 4"), plain_small("not kept 4"))
    agg_text.save_store()
    assert agg_text._STORE.computed > 0               # still to be kept


def test_whatever_fails_in_keeping_the_store_the_drawing_does_not(fresh, tmp_path,
                                                                 monkeypatch):
    store = tmp_path / "text.pickle"
    agg_text.use_store(store)
    assert np.array_equal(small_figure("not kept 5"), plain_small("not kept 5"))

    def broken(data):
        raise RuntimeError("a bug in writing the store")
    monkeypatch.setattr(agg_text, "_dumps", broken)
    agg_text.save_store()
    assert not store.exists() and agg_text._STORE.computed > 0
