"""Lines reduced to the resolution they are drawn at, no peak lost.

A run records thousands of rows; a figure's axes are a few hundred pixels wide. Each
pixel column of a line keeps only its least and its largest sample (in time order), so
the drawn line covers the same pixels: a one-sample spike stays, and every sample lies
between the least and the largest value kept for its column.
"""
from __future__ import annotations

import numpy as np


def envelope_indices(x: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices, increasing, of the samples that :func:`envelope` keeps: per column of
    ``columns`` equal columns over ``x[0]..x[-1]``, the first least and the last largest
    ``y``, and the first and last sample of the line. All of them when there is nothing
    to gain (no more than two samples per column), ``x`` is not non-decreasing or a
    value is not finite (a gap, which decimation would close)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n = len(x)
    if (n <= 2 * columns or columns < 1 or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)))
            or np.any(np.diff(x) < 0) or x[-1] == x[0]):
        return np.arange(n)
    column = np.minimum(((x - x[0]) * (columns / (x[-1] - x[0]))).astype(np.intp), columns - 1)
    order = np.lexsort((np.arange(n), y, column))     # by column, then value, then index
    sorted_column = column[order]
    first = np.flatnonzero(np.r_[True, sorted_column[1:] != sorted_column[:-1]])
    last = np.r_[first[1:] - 1, n - 1]
    keep = np.concatenate(([0, n - 1], order[first], order[last]))
    return np.unique(keep)


def envelope(x, y, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` reduced to at most two samples per column, plus the end points
    (:func:`envelope_indices`)."""
    keep = envelope_indices(x, y, columns)
    return np.asarray(x)[keep], np.asarray(y)[keep]


def decimate_lines(fig) -> None:
    """Every line of ``fig`` over increasing x reduced to the pixel columns of its axes
    (:func:`envelope`), once the layout is final. Their data limits stay the same: the
    least and largest values and the end points are kept."""
    for ax in fig.axes:
        columns = max(1, int(np.ceil(ax.bbox.width)))
        for line in ax.get_lines():
            x, y = line.get_xdata(orig=True), line.get_ydata(orig=True)
            keep = envelope_indices(x, y, columns)
            if len(keep) < len(x):
                line.set_data(np.asarray(x)[keep], np.asarray(y)[keep])
