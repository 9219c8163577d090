"""Agg text with its sizes, layouts and glyph bitmaps memoized draws matplotlib's pixels."""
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
    for font, index, _, _ in renderer.layout("ag0.5−J⁻¹e", prop):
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
    flags = get_hinting_flag()
    assert (prop, 120, "prepared label 0123", flags) in agg_text._SIZES
    assert (other.get_fontproperties(), 120, "not prepared 4567", flags) not in agg_text._SIZES
    if agg_text.PER_GLYPH:
        assert (prop, 120, "prepared label 0123", flags, None, None) in agg_text._LAYOUTS
    assert renderer.get_text_width_height_descent("prepared label 0123", prop, False) \
        == FigureCanvasAgg(Figure(dpi=120)).get_renderer().get_text_width_height_descent(
            "prepared label 0123", prop, False)
