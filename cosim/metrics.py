"""Tracking metrics of a finished run, from the recorded results.

The metrics need the columns of the built-in scenarios: the plant's wrist
centre ``plant.pos[k]`` and the reference ``trajectory.pos_ref[k]``; the
energy figures also need ``controller.v[k]`` and ``plant.i[k]``. A system
without them simply has no tracking metrics.
"""

from __future__ import annotations

import numpy as np

AXES = (1, 2, 3)
STEADY_STATE_WINDOW = 0.5   # s, the last part of the run that counts as steady state


def _columns(results: np.ndarray, pattern: str) -> np.ndarray | None:
    names = [pattern.format(k) for k in AXES]
    if not all(name in results.dtype.names for name in names):
        return None
    return np.column_stack([results[name] for name in names])


def task_space_error(results: np.ndarray, plant: str = "plant",
                     trajectory: str = "trajectory") -> np.ndarray | None:
    """Euclidean distance |pos_ref - pos| [m] per sample, or None."""
    pos = _columns(results, plant + ".pos[{}]")
    ref = _columns(results, trajectory + ".pos_ref[{}]")
    if pos is None or ref is None:
        return None
    return np.linalg.norm(ref - pos, axis=1)


def tracking_metrics(results: np.ndarray, plant: str = "plant",
                     trajectory: str = "trajectory",
                     controller: str = "controller") -> dict[str, float]:
    """RMS, maximum and steady-state maximum task-space error [m]; peak voltage [V]
    and electric energy drawn [J] where voltages and currents are recorded."""
    error = task_space_error(results, plant, trajectory)
    if error is None:
        return {}
    t = results["time"]
    steady = t >= t[-1] - STEADY_STATE_WINDOW
    metrics = {
        "rms_error_m": float(np.sqrt(np.mean(error ** 2))),
        "max_error_m": float(np.max(error)),
        "steady_state_max_error_m": float(np.max(error[steady])),
        "steady_state_rms_error_m": float(np.sqrt(np.mean(error[steady] ** 2))),
        "final_error_m": float(error[-1]),
    }
    v = _columns(results, controller + ".v[{}]")
    i = _columns(results, plant + ".i[{}]")
    if v is not None:
        metrics["peak_voltage_V"] = float(np.max(np.abs(v)))
    if v is not None and i is not None and len(t) > 1:
        power = np.sum(v * i, axis=1)
        # trapezoid over the recorded samples
        metrics["electric_energy_J"] = float(np.sum(np.diff(t) * (power[1:] + power[:-1]) / 2))
    return metrics
