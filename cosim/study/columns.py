"""The recorded columns that the metrics and the figures read: the three joints' and axes'
numbers, a vector's column names and the wrist's task-space error. Nothing here imports
the master: a figure process draws without it."""
from __future__ import annotations

import numpy as np

AXES = (1, 2, 3)


def vector(pattern: str) -> list[str]:
    """The names of a vector's columns: ``pattern`` (``"plant.pos[{}]"``) of each axis."""
    return [pattern.format(k) for k in AXES]


def task_space_error(results: np.ndarray, plant: str = "plant",
                     trajectory: str = "trajectory") -> np.ndarray | None:
    """Euclidean distance |pos_ref - pos| [m] per sample of a table, or None."""
    names = results.dtype.names
    pos, ref = vector(plant + ".pos[{}]"), vector(trajectory + ".pos_ref[{}]")
    if not all(n in names for n in pos + ref):
        return None
    return np.linalg.norm(np.column_stack([results[r] - results[p]
                                           for r, p in zip(ref, pos)]), axis=1)
