"""Matplotlib's Agg text drawn with what does not depend on its place computed once.

Matplotlib 3.11 lays out each string with libraqm when it measures it and again when it
draws it (0.3-3 ms a string here, mostly independent of its length), then renders every
glyph through FreeType at its sub-pixel position (about 75 us a glyph). :class:`Canvas`
draws the same pixels keeping, per process:

* each string's size (``get_text_width_height_descent``) and layout (the glyphs and
  their offsets [px]), by font, size, resolution and hinting: measured or laid out once,
  and :func:`prepare` does it before a figure's data comes;
* each glyph's bitmap, by font, size, glyph, transform and the fractional part of its
  position (1/64 px): a glyph moved by whole pixels is the same bitmap moved (FreeType's
  rasterizer is exact in 26.6 fixed point; tested).

With another matplotlib (no per-glyph Agg text), only the sizes are kept.
"""
from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.font_manager import fontManager, get_font
from matplotlib.ft2font import FT2Font

try:
    from matplotlib.ft2font import RenderMode
except ImportError:                      # matplotlib < 3.10: no per-glyph rendering
    RenderMode = None

PER_GLYPH = (RenderMode is not None and hasattr(FT2Font, "_layout")
             and hasattr(RendererAgg, "_draw_text_glyphs_and_boxes"))
"""Whether this matplotlib renders Agg text glyph by glyph (3.11), which is memoized."""

LIMIT = 50_000
"""Entries a memo keeps before it starts afresh (a long-lived process draws many
figures)."""

_SIZES: dict = {}
_HEIGHTS: dict = {}
_LAYOUTS: dict = {}
_GLYPHS: dict = {}


def _remember(memo: dict, key, value):
    if len(memo) >= LIMIT:
        memo.clear()
    memo[key] = value
    return value


def _keyed(key: tuple) -> tuple:
    """``key`` (a FontProperties first) as stored: the properties copied (they are
    mutable, as matplotlib's own metrics cache has it)."""
    return (key[0].copy(),) + key[1:]


class Renderer(RendererAgg):
    """An Agg renderer whose texts are measured, laid out and rendered as
    :class:`RendererAgg` does, each only once per process (module docstring). The memos
    are keyed by the font's properties: the process's font settings (``font.*``
    rcParams) are taken to stay as they are while it draws."""

    def get_text_width_height_descent(self, s, prop, ismath):
        if ismath:
            return super().get_text_width_height_descent(s, prop, ismath)
        key = (prop, self.dpi, s, get_hinting_flag())
        found = _SIZES.get(key)
        if found is None:
            found = _remember(_SIZES, _keyed(key),
                              super().get_text_width_height_descent(s, prop, ismath))
        return found

    def _get_font_height_metrics(self, prop):
        """(ascent, descent, line gap) [px] of ``prop``'s font, as ``Text._get_layout``
        computes them without this renderer's help."""
        key = (prop, self.dpi)
        found = _HEIGHTS.get(key)
        if found is None:
            found = _remember(_HEIGHTS, _keyed(key), _font_heights(prop, self.dpi))
        return found

    def layout(self, s: str, prop, features=None, language=None) -> tuple:
        """The glyphs of ``s`` as Agg draws it: (font, glyph index, x, y [px]) each."""
        key = (prop, self.dpi, s, get_hinting_flag(), features, language)
        found = _LAYOUTS.get(key)
        if found is None:
            items = self._prepare_font(prop)._layout(s, flags=get_hinting_flag(),
                                                     features=features, language=language)
            found = _remember(_LAYOUTS, _keyed(key), tuple(
                (item.ft_object, item.glyph_index, item.x, item.y) for item in items))
        return found

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if ismath or not PER_GLYPH:
            return super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
        features = mtext.get_fontfeatures() if mtext is not None else None
        language = mtext.get_language() if mtext is not None else None
        if isinstance(features, list):
            features = tuple(features)
        size = prop.get_size_in_points()
        self._draw_text_glyphs_and_boxes(
            gc, x, y, angle, ((font, size, index, 0, 1, dx, dy) for font, index, dx, dy
                              in self.layout(s, prop, features, language)), [])

    def _draw_text_glyphs_and_boxes(self, gc, x, y, angle, glyphs, boxes):
        """As :class:`RendererAgg`'s (``y`` downwards, each glyph's ``dy`` upwards), the
        glyphs' bitmaps memoized."""
        cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        flags, antialiased = get_hinting_flag(), gc.get_antialiased()
        height = int(self.height)
        matrices: dict = {}
        for font, size, index, slant, extend, dx, dy in glyphs:
            matrix = matrices.get((slant, extend))
            if matrix is None:
                matrix = matrices[slant, extend] = (
                    0x10000 * np.array([[cos, -sin], [sin, cos]])
                    @ [[extend, extend * slant], [0, 1]]).round().astype(int)
            px = round(0x40 * (x + dx * cos - dy * sin))
            py = round(0x40 * (self.height - y + dx * sin + dy * cos))   # upwards
            key = (font, size, self.dpi, index, matrix.tobytes(), px & 63, py & 63, flags,
                   antialiased)
            bitmap = _GLYPHS.get(key)
            if bitmap is None:
                bitmap = _remember(_GLYPHS, key, _render(font, size, self.dpi, index, matrix,
                                                         px & 63, py & 63, flags, antialiased))
            buffer, left, top = bitmap
            self._renderer.draw_text_image(buffer, left + (px >> 6),
                                           height - top - (py >> 6) + buffer.shape[0], 0, gc)
        if boxes:
            super()._draw_text_glyphs_and_boxes(gc, x, y, angle, (), boxes)


def _font_heights(prop, dpi: float) -> tuple:
    """(ascent, descent, line gap) [px] of ``prop``'s font at ``dpi`` from its OS/2 or
    hhea table, computed as matplotlib's ``Text._get_layout`` does; Nones without them."""
    font = get_font(fontManager._find_fonts_by_props(prop))
    for table_name, gap, ascent, descent in (
            ("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
            ("hhea", "lineGap", "ascent", "descent")):
        table = font.get_sfnt_table(table_name)
        if table is None:
            continue
        scale = 1 / font.get_sfnt_table("head")["unitsPerEm"] * prop.get_size_in_points() * dpi / 72
        return table[ascent] * scale, -table[descent] * scale, table[gap] * scale
    return None, None, None


def _render(font, size, dpi, index, matrix, fx, fy, flags, antialiased) -> tuple:
    """Glyph ``index`` of ``font`` rendered at the fraction (``fx``, ``fy``) [1/64 px] of
    a pixel: (its 8-bit coverage, its left and top [px] from the pixel)."""
    font.set_size(size, dpi)
    font._set_transform(matrix, [fx, fy])
    bitmap = font._render_glyph(index, flags,
                                RenderMode.NORMAL if antialiased else RenderMode.MONO)
    buffer = np.array(bitmap.buffer)
    if not antialiased:
        buffer *= 0xff
    return buffer, bitmap.left, bitmap.top


class Canvas(FigureCanvasAgg):
    """An Agg canvas drawing with :class:`Renderer`."""

    def get_renderer(self):
        """The canvas's :class:`Renderer`, made anew when its size or resolution changed."""
        w, h = self.get_width_height(physical=True)
        key = w, h, self.figure.dpi
        if self._lastKey != key:
            self.renderer = Renderer(w, h, self.figure.dpi)
            self._lastKey = key
        return self.renderer


def prepare(fig, texts) -> None:
    """Measure and lay out ``texts`` (each a matplotlib ``Text``) as ``fig`` will draw
    them, before they are drawn (nothing is drawn)."""
    renderer = fig.canvas.get_renderer()
    for text in texts:
        s, ismath = text._preprocess_math(text.get_text())
        if not s:
            continue
        prop = text.get_fontproperties()
        renderer.get_text_width_height_descent(s, prop, ismath)
        if PER_GLYPH and not ismath:
            renderer.layout(s, prop)
