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
  rasterizer is exact in 26.6 fixed point; tested);
* each mathtext's layout (a log axis's tick labels are mathtext): its size, glyphs and
  rules, by string, font, resolution and the mathtext settings.

With another matplotlib (no per-glyph Agg text), only the sizes are kept. The memos'
keys name fonts by their files (path and face index), so they can outlive the process:
:func:`use_store` takes a file's memos as found (kept by earlier processes),
:func:`save_store` adds what this process computed to it (:class:`Store`).
"""
from __future__ import annotations

import fcntl
import io
import itertools
import math
import os
import pickle
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib import ft2font
from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag
from matplotlib.font_manager import fontManager, get_font
from matplotlib.ft2font import FT2Font

from puma_cosim.files import write_atomic

try:
    from matplotlib.ft2font import RenderMode
except ImportError:                      # matplotlib < 3.10: no per-glyph rendering
    RenderMode = None

PER_GLYPH = (RenderMode is not None and hasattr(FT2Font, "_layout")
             and hasattr(RendererAgg, "_draw_text_glyphs_and_boxes"))
"""Whether this matplotlib renders Agg text glyph by glyph (3.11), which is memoized."""

MATHTEXT_SETTINGS = ("mathtext.fontset", "mathtext.default", "mathtext.fallback",
                     "mathtext.rm", "mathtext.it", "mathtext.bf", "mathtext.bfit",
                     "mathtext.sf", "mathtext.tt", "mathtext.cal")
"""The rcParams a mathtext's layout depends on besides its font properties."""

LIMIT = 50_000
"""Entries a memo keeps before it starts afresh (a long-lived process draws many
figures)."""

_FACES: dict = {}     # FontProperties (copied) -> face: ((path, face index), ...), size [pt]
_SIZES: dict = {}     # (face, dpi, s, flags) -> (width, height, descent) [px]
_HEIGHTS: dict = {}   # (face, dpi) -> (ascent, descent, line gap) [px]
_LAYOUTS: dict = {}   # (face, dpi, s, flags, features, language) -> ((font, index, x, y), ...)
_GLYPHS: dict = {}    # (font, size, dpi, index, matrix, fx, fy, flags, antialiased)
#                          -> (coverage, left, top)
_MATHS: dict = {}     # (face, math family, dpi, s, mathtext settings)
#                          -> (width, height, depth, glyphs, rectangles)
_FONTS: dict = {}     # font (path, face index) -> FT2Font, those laid out with
_NAMED: set = set()   # the fonts named in the memos' keys and values
_MEMOS = {"sizes": _SIZES, "heights": _HEIGHTS, "layouts": _LAYOUTS, "glyphs": _GLYPHS,
          "maths": _MATHS}


def _remember(memo: dict, key, value):
    if len(memo) >= LIMIT:
        memo.clear()
    memo[key] = value
    return value


def _face(prop) -> tuple:
    """The fonts ``prop`` draws with (path and face index of each, in fallback order) and
    its size [pt]: what its text's sizes and layouts depend on. Memoized by a copy of
    ``prop`` (properties are mutable, as matplotlib's own metrics cache has it)."""
    face = _FACES.get(prop)
    if face is None:
        fonts = tuple(_font_name(f) for f in fontManager._find_fonts_by_props(prop))
        face = _remember(_FACES, prop.copy(), (fonts, float(prop.get_size_in_points())))
    return face


def _font_name(font) -> tuple:
    """(path, face index) of a font file as the font manager names it (a FontPath, or a
    path in matplotlib before 3.11) or of an FT2Font; kept in :data:`_NAMED`."""
    if isinstance(font, FT2Font):
        name = font.fname, getattr(font, "face_index", 0)
    else:
        name = (font.path, font.face_index) if hasattr(font, "face_index") else (str(font), 0)
    _NAMED.add(name)
    return name


def _font(name: tuple) -> FT2Font:
    """The FT2Font of the font file ``name`` (path, face index)."""
    font = _FONTS.get(name)
    if font is None:
        from matplotlib.font_manager import FontPath

        font = _FONTS[name] = get_font(FontPath(*name))
    return font


def _hinting(flags=None) -> int:
    """The hinting ``flags`` (default: those texts are drawn with) as a number."""
    flags = get_hinting_flag() if flags is None else flags
    return getattr(flags, "value", flags)


def _found(name: str, key):
    """The memo ``name``'s value of ``key`` (of :data:`_MEMOS`), or the store's (then
    kept in the memo), or None."""
    value = _MEMOS[name].get(key)
    if value is None and _STORE is not None:
        value = _STORE.take(name, key)
    return value


def _computed() -> None:
    """Count a value computed here (one the store lacked)."""
    if _STORE is not None:
        _STORE.computed += 1


class Renderer(RendererAgg):
    """An Agg renderer whose texts are measured, laid out and rendered as
    :class:`RendererAgg` does, each only once per process (module docstring). The memos
    are keyed by the font files a text's properties choose, looked up once per
    properties: the process's font settings (``font.*`` rcParams) are taken to stay as
    they are while it draws."""

    def get_text_width_height_descent(self, s, prop, ismath):
        if ismath == "TeX" or (ismath and not PER_GLYPH):
            return super().get_text_width_height_descent(s, prop, ismath)
        if ismath:
            return self.mathtext(s, prop)[:3]
        key = (_face(prop), float(self.dpi), s, _hinting())
        found = _found("sizes", key)
        if found is None:
            found = _remember(_SIZES, key,
                              super().get_text_width_height_descent(s, prop, ismath))
            _computed()
        return found

    def _get_font_height_metrics(self, prop):
        """(ascent, descent, line gap) [px] of ``prop``'s font, as ``Text._get_layout``
        computes them without this renderer's help."""
        key = (_face(prop), float(self.dpi))
        found = _found("heights", key)
        if found is None:
            found = _remember(_HEIGHTS, key, _font_heights(prop, self.dpi))
            _computed()
        return found

    def layout(self, s: str, prop, features=None, language=None) -> tuple:
        """The glyphs of ``s`` as Agg draws it: (font (path, face index), glyph index,
        x, y [px]) each."""
        features = tuple(features) if isinstance(features, list) else features
        language = tuple(language) if isinstance(language, list) else language
        key = (_face(prop), float(self.dpi), s, _hinting(), features, language)
        found = _found("layouts", key)
        if found is None:
            items = self._prepare_font(prop)._layout(s, flags=get_hinting_flag(),
                                                     features=features, language=language)
            names = [_font_name(item.ft_object) for item in items]
            for name, item in zip(names, items):
                _FONTS.setdefault(name, item.ft_object)
            found = _remember(_LAYOUTS, key, tuple(
                (name, item.glyph_index, item.x, item.y) for name, item in zip(names, items)))
            _computed()
        return found

    def mathtext(self, s: str, prop) -> tuple:
        """Mathtext ``s`` laid out as Agg draws it: (width, height, depth [px], glyphs
        (font (path, face index), size [pt], glyph index, x, y [px]) each, rectangles
        (x, y, width, height [px]) each); matplotlib's own parser builds its grammar once
        per process (0.1 s here), the first time it is asked."""
        key = (_face(prop), prop.get_math_fontfamily(), float(self.dpi), s,
               tuple(mpl.rcParams[name] for name in MATHTEXT_SETTINGS))
        found = _found("maths", key)
        if found is None:
            parse = self.mathtext_parser.parse(s, self.dpi, prop)
            found = _remember(_MATHS, key, (
                float(parse.width), float(parse.height), float(parse.depth),
                tuple((_font_name(font), float(size), index, float(dx), float(dy))
                      for font, size, _, index, dx, dy in parse.glyphs),
                tuple(tuple(map(float, rect)) for rect in parse.rects)))
            _computed()
        return found

    def draw_mathtext(self, gc, x, y, s, prop, angle):
        if not PER_GLYPH:
            return super().draw_mathtext(gc, x, y, s, prop, angle)
        _, _, _, glyphs, rects = self.mathtext(s, prop)
        self._draw_text_glyphs_and_boxes(
            gc, x, y, angle, ((font, size, index, 0, 1, dx, dy)
                              for font, size, index, dx, dy in glyphs), rects)

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if ismath or not PER_GLYPH:
            return super().draw_text(gc, x, y, s, prop, angle, ismath, mtext)
        features = mtext.get_fontfeatures() if mtext is not None else None
        language = mtext.get_language() if mtext is not None else None
        size = prop.get_size_in_points()
        self._draw_text_glyphs_and_boxes(
            gc, x, y, angle, ((font, size, index, 0, 1, dx, dy) for font, index, dx, dy
                              in self.layout(s, prop, features, language)), [])

    def _draw_text_glyphs_and_boxes(self, gc, x, y, angle, glyphs, boxes):
        """As :class:`RendererAgg`'s (``y`` downwards, each glyph's ``dy`` upwards), the
        glyphs' bitmaps memoized; each glyph's font its file's name (path, face index), as
        :meth:`layout` and :meth:`mathtext` give it."""
        cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        flags, antialiased = get_hinting_flag(), bool(gc.get_antialiased())
        hinting, dpi = _hinting(flags), float(self.dpi)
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
            key = (font, float(size), dpi, index, matrix.tobytes(), px & 63, py & 63,
                   hinting, antialiased)
            bitmap = _found("glyphs", key)
            if bitmap is None:
                bitmap = _remember(_GLYPHS, key, _render(
                    _font(font), size, self.dpi, index, matrix, px & 63, py & 63, flags,
                    antialiased))
                _computed()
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


STORE_LIMIT = 10_000
"""Entries of each memo a store keeps: those its last writer used first, then the older."""

_STORE: "Store | None" = None


def use_store(path: str | Path) -> None:
    """Take the memos kept in the file ``path`` as found (:class:`Store`), once per process
    and file: each computed value is then one no earlier process of this machine
    computed; :func:`save_store` writes to the file."""
    global _STORE
    if _STORE is None or _STORE.path != Path(path):
        _STORE = Store(path)


def save_store() -> None:
    """Add to the store in use what this process computed, if anything (a store that cannot
    be written, or whatever else fails there, stays as it was)."""
    if _STORE is not None and _STORE.computed:
        _STORE.save()


class Store:
    """The memos kept in a file, for every process that draws (:func:`use_store`).

    The file holds plain data (tuples, numbers, strings, bytes; it is read without
    loading any class) and names what it is valid for: this matplotlib and FreeType,
    the text settings that choose a font's FT2Font, and each font file named in it as it
    was (size, modification time). A file that does not match, or cannot be read, is
    taken as empty. Writers lock the file's ``.lock`` and merge what another process
    wrote meanwhile; the file is replaced whole (:func:`puma_cosim.files.write_atomic`).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.computed = 0
        self.tables = self._read()[0]

    def take(self, name: str, key):
        """The stored value of ``key`` in memo ``name``, moved into the memo; or None."""
        value = self.tables[name].pop(key, None)
        if value is not None:
            value = _remember(_MEMOS[name], key, _unplain(name, value))
        return value

    def save(self) -> None:
        """Write this process's memos (first) and what the file holds besides."""
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path.with_name(self.path.name + ".lock"), "a") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                on_disk, fonts = self._read()
                tables = {}
                for name, memo in _MEMOS.items():
                    table = tables[name] = {key: _plain(name, value) for key, value
                                            in itertools.islice(memo.items(), STORE_LIMIT)}
                    for key, value in on_disk[name].items():
                        if len(table) >= STORE_LIMIT:
                            break
                        table.setdefault(key, value)
                fonts = {**fonts, **{name: _stat(name) for name in _NAMED}}
                write_atomic(self.path, _dumps({"valid_for": _settings(), "fonts": fonts,
                                                "tables": tables}))
        except Exception:                # a cache: whatever fails, the drawing does not
            return
        self.computed = 0

    def _read(self) -> tuple[dict, dict]:
        """The file's tables and fonts if it is valid here (class docstring), else empty."""
        empty = {name: {} for name in _MEMOS}, {}
        try:
            with open(self.path, "rb") as file:
                kept = _PlainUnpickler(file).load()
            fonts, tables = kept["fonts"], kept["tables"]
            if (kept["valid_for"] != _settings() or set(tables) != set(_MEMOS)
                    or any(_stat(name) != stat for name, stat in fonts.items())):
                return empty
        except Exception:                # any file that is not a store of this one's
            return empty
        return tables, fonts


def _plain(name: str, value):
    """A memo's value as stored: a glyph's coverage as bytes and its shape."""
    if name == "glyphs":
        coverage, left, top = value
        return coverage.tobytes(), coverage.shape, left, top
    return value


def _unplain(name: str, value):
    """A stored value as the memo ``name`` keeps it (the inverse of :func:`_plain`)."""
    if name == "glyphs":
        coverage, shape, left, top = value
        return np.frombuffer(coverage, np.uint8).reshape(shape).copy(), left, top
    return value


def _settings() -> tuple:
    """What a store is valid for besides its fonts (:class:`Store`)."""
    return (1, mpl.__version__, ft2font.__freetype_version__,
            mpl.rcParams["text.kerning_factor"], mpl.rcParams.get("font.enable_last_resort"))


def _stat(name: tuple) -> tuple | None:
    """(size, modification time [ns]) of the font file ``name`` (path, face index)."""
    try:
        stat = os.stat(name[0])
    except OSError:
        return None
    return stat.st_size, stat.st_mtime_ns


class _PlainPickler(pickle.Pickler):
    def reducer_override(self, obj):
        raise pickle.PicklingError(f"not plain data: {type(obj).__name__}")


class _PlainUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        raise pickle.UnpicklingError(f"not plain data: {module}.{name}")


def _dumps(data) -> bytes:
    """``data`` pickled if it is plain data (:class:`Store`), else PicklingError."""
    buffer = io.BytesIO()
    _PlainPickler(buffer, protocol=pickle.HIGHEST_PROTOCOL).dump(data)
    return buffer.getvalue()
