"""The layout of a run's figures, computed once from the sizes of their texts.

Constrained layout draws a figure once more to measure it and fits each axes in two
passes; here each side's margin is measured once, before the only draw: the tick labels
the locator and formatter will draw, the axis labels, titles, offset texts and an outside
legend, with the pads matplotlib puts between them and constrained layout's pad around.
The titles and axis labels are put where matplotlib's automatic placement would (it
would measure the tick labels again while drawing).
"""
from __future__ import annotations

import matplotlib as mpl
import numpy as np
from matplotlib.text import Text

PAD = 3 / 72
"""in: the free edge around the figure; twice between axes, and below a figure title
(constrained layout's pads)."""
OFFSET_PAD = 3.0
"""pt: between the axes and an offset text above it (matplotlib's placement)."""


def _px(fig, points: float) -> float:
    return points * fig.dpi / 72


def _extents(fig, renderer, texts, size) -> list:
    """The bounding boxes [px] of ``texts`` at font ``size`` as a figure draws them
    (through matplotlib's cache of text metrics, which the draw then finds filled)."""
    probe = Text(0, 0, "", fontsize=size, figure=fig)
    boxes = []
    for text in texts:
        probe.set_text(text)
        boxes.append(probe.get_window_extent(renderer))
    return boxes


def tick_label_extent(axis, renderer) -> float:
    """The widest (y axis) or tallest (x axis) tick label ``axis`` will draw [px]; 0 when
    it draws none."""
    name = axis.axis_name
    locs = np.asarray(axis.get_majorticklocs(), dtype=float)
    if not len(locs):
        return 0.0
    scale = axis.get_transform()
    lo_t, hi_t = sorted(scale.transform(axis.get_view_interval()))
    loc_t = scale.transform(locs)
    tol = 1e-10 * (hi_t - lo_t)
    shown = locs[(loc_t >= lo_t - tol) & (loc_t <= hi_t + tol)]
    fig, size = axis.get_figure(root=True), mpl.rcParams[f"{name}tick.labelsize"]
    texts = [text for text in axis.get_major_formatter().format_ticks(shown) if text]
    boxes = _extents(fig, renderer, texts, size)
    return max((b.width if name == "y" else b.height for b in boxes), default=0.0)


def tick_reach(axis, renderer, labels: bool = True) -> float:
    """How far [px] the ticks of ``axis`` and (if ``labels``) their labels reach out
    from its spine."""
    fig, name = axis.get_figure(root=True), axis.axis_name
    length = mpl.rcParams[f"{name}tick.major.size"]
    reach = _px(fig, {"out": length, "inout": length / 2}.get(
        mpl.rcParams[f"{name}tick.direction"], 0.0))
    extent = tick_label_extent(axis, renderer) if labels else 0.0
    if extent:
        reach += _px(fig, mpl.rcParams[f"{name}tick.major.pad"]) + extent
    return reach


def axis_depth(axis, renderer, reach: float) -> float:
    """How far [px] ``axis`` reaches out from its spine: ``reach`` (:func:`tick_reach`),
    then its label."""
    if not axis.label.get_text():
        return reach
    box = axis.label.get_window_extent(renderer)
    return (reach + _px(axis.get_figure(root=True), axis.labelpad)
            + (box.width if axis.axis_name == "y" else box.height))


def pin_label(axis, reach: float) -> None:
    """Put the label of ``axis`` (its axes placed) ``reach`` px plus its pad out from
    the spine, where matplotlib's own placement puts it."""
    away = reach + _px(axis.get_figure(root=True), axis.labelpad)
    box = axis.axes.bbox
    if axis.axis_name == "y":
        right = axis.get_label_position() == "right"
        axis.set_label_coords(1 + away / box.width if right else -away / box.width, 0.5)
    else:
        axis.set_label_coords(0.5, -away / box.height)


def offset_height(axes, renderer) -> float:
    """The height [px] above the axes of the tallest offset text (``1e-7`` over the tick
    labels) of the y axes of ``axes``; 0 without one. After :func:`tick_label_extent`,
    which has the formatters set their offsets."""
    height = 0.0
    for ax in axes:
        text = ax.yaxis.get_major_formatter().get_offset()
        if text and ax.yaxis.offsetText.get_visible():
            box, = _extents(ax.figure, renderer, [text], mpl.rcParams["ytick.labelsize"])
            height = max(height, box.height + _px(ax.figure, OFFSET_PAD))
    return height


def title_depth(ax, renderer, lift: float = 0.0) -> float:
    """How far [px] ``ax``'s title (on its baseline, its pad over the axes) reaches above
    the axes once raised by ``lift`` [px]; ``lift`` without a title."""
    if not ax.title.get_text():
        return lift
    ax.title.set_y(1.0)
    return ax.title.get_window_extent(renderer).y1 - ax.bbox.y1 + lift


def place(ax, left: float, bottom: float, width: float, height: float,
          lift: float = 0.0) -> None:
    """Put ``ax`` (and its twins) at this rectangle [px of its figure], its title
    ``lift`` px higher than on the axes' top."""
    fig_w, fig_h = ax.figure.bbox.width, ax.figure.bbox.height
    ax.set_position((left / fig_w, bottom / fig_h, width / fig_w, height / fig_h))
    ax.title.set_y(1.0 + lift / height)


def single(fig, ax, twin=None, legend=None) -> None:
    """Lay out one axes ``ax`` (its y axis on the left), the y axis of ``twin`` on the
    right, and ``legend`` (a figure legend at the lower centre) below the x axis."""
    r = fig.canvas.get_renderer()
    pad = PAD * fig.dpi
    axes = (ax.yaxis, ax.xaxis) + ((twin.yaxis,) if twin is not None else ())
    reach = {axis: tick_reach(axis, r) for axis in axes}
    depth = {axis: axis_depth(axis, r, reach[axis]) for axis in axes}
    left = pad + depth[ax.yaxis]
    right = pad + (depth[twin.yaxis] if twin is not None else 0.0)
    bottom = pad + depth[ax.xaxis]
    if legend is not None:        # as constrained layout reserves it
        bottom += legend.get_window_extent(r).height + 2 * pad
    lift = offset_height((ax,) if twin is None else (ax, twin), r)
    top = pad + title_depth(ax, r, lift)
    place(ax, left, bottom, fig.bbox.width - left - right, fig.bbox.height - bottom - top,
          lift)
    for axis in axes:
        pin_label(axis, reach[axis])


def column(fig, axes) -> None:
    """Lay out ``axes`` stacked (sharing x: tick labels on the lowest only), equal heights."""
    r = fig.canvas.get_renderer()
    pad = PAD * fig.dpi
    y_reach = [tick_reach(ax.yaxis, r) for ax in axes]
    x_reach = [tick_reach(ax.xaxis, r, labels=ax is axes[-1]) for ax in axes]
    left = pad + max(axis_depth(ax.yaxis, r, d) for ax, d in zip(axes, y_reach))
    width = fig.bbox.width - left - pad
    lifts = [offset_height((ax,), r) for ax in axes]
    tops = [title_depth(ax, r, lift) for ax, lift in zip(axes, lifts)]
    bottoms = [axis_depth(ax.xaxis, r, d) for ax, d in zip(axes, x_reach)]
    height = (fig.bbox.height - 2 * pad * len(axes) - sum(tops) - sum(bottoms)) / len(axes)
    y = fig.bbox.height - pad
    for ax, top, bottom, lift, yr, xr in zip(axes, tops, bottoms, lifts, y_reach, x_reach):
        y -= top + height
        place(ax, left, y, width, height, lift)
        pin_label(ax.yaxis, yr)
        pin_label(ax.xaxis, xr)
        y -= bottom + 2 * pad


def row(fig, axes, ratios, suptitle=None) -> None:
    """Lay out ``axes`` side by side, widths in ``ratios``, under ``suptitle`` (a figure
    title, put at the top edge). An axes of fixed aspect gets its limits from its box,
    and so perhaps other tick labels: it is laid out a second time."""
    _row(fig, axes, ratios, suptitle)
    fixed = [ax for ax in axes if ax.get_aspect() != "auto"]
    for ax in fixed:
        ax.apply_aspect()
    if fixed:
        _row(fig, axes, ratios, suptitle)


def _row(fig, axes, ratios, suptitle) -> None:
    r = fig.canvas.get_renderer()
    pad = PAD * fig.dpi
    top = pad
    if suptitle is not None:
        suptitle.set_y(1 - pad / fig.bbox.height)
        suptitle.set_verticalalignment("top")
        top += suptitle.get_window_extent(r).height + 2 * pad
    y_reach = [tick_reach(ax.yaxis, r) for ax in axes]
    x_reach = [tick_reach(ax.xaxis, r) for ax in axes]
    lefts = [axis_depth(ax.yaxis, r, d) for ax, d in zip(axes, y_reach)]
    lifts = [offset_height((ax,), r) for ax in axes]
    top += max(title_depth(ax, r, lift) for ax, lift in zip(axes, lifts))
    bottom = pad + max(axis_depth(ax.xaxis, r, d) for ax, d in zip(axes, x_reach))
    free = fig.bbox.width - 2 * pad * len(axes) - sum(lefts)
    x = pad
    for ax, left, ratio, lift, yr, xr in zip(axes, lefts, ratios, lifts, y_reach, x_reach):
        width = free * ratio / sum(ratios)
        place(ax, x + left, bottom, width, fig.bbox.height - bottom - top, lift)
        pin_label(ax.yaxis, yr)
        pin_label(ax.xaxis, xr)
        x += left + width + 2 * pad
