"""Tracking and chattering metrics, from every communication step.

:class:`TrackingMetrics` is a step observer of :class:`puma_cosim.master.Simulation`: the
master hands it the values of every step (``step_variables`` / ``on_steps``), so the
metrics do not depend on what the recorder keeps (``--output-interval``).
:func:`tracking_metrics` feeds a table whose rows are consecutive steps (the
in-process loop's) through the same code.

Columns used, where the system has them: the plant's wrist centre ``plant.pos[k]``
and the reference ``trajectory.pos_ref[k]`` (without both there are no metrics), the
voltages ``controller.v[k]``, the currents ``plant.i[k]`` and the fuzzy controller's
scaling factors ``controller.scale[k]``.

* **Steady-state window**: the last 0.5 s of the run, or its second half for a run
  shorter than 1 s; reported as ``steady_state_window_s``.
* **Chattering**: per joint, ``voltage_step_rms_V`` = RMS of v(t_n+1) - v(t_n) over the
  pairs of steps inside the window. Along the paper's circle a calm servo holds
  constant voltages (joint 1 turns at a constant rate, joints 2 and 3 stand), so any
  step-to-step change is a transient or an oscillation. The verdict
  (``voltage_verdict``):

  - ``calm``: every joint's RMS step change is at most :data:`CALM_STEP_V` (0.05 V);
  - ``limit cycle``: some joint exceeds it, keeps doing so (its RMS step change in the
    window's second half is at least half of that in its first half) and oscillates
    (its steps of at least 0.05 V reverse direction :data:`MIN_REVERSALS` times or more
    in the window: ``voltage_step_reversals``);
  - ``settling``: some joint exceeds it, but its changes decay or keep one direction
    (a transient still in the window, as in a run shorter than the approach).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from puma_cosim.master import StepObserver
from puma_cosim.master.fmi_rules import TIME_TOLERANCE
from puma_cosim.study.columns import vector

STEADY_STATE_WINDOW = 0.5   # s, the last part of the run that counts as steady state
CALM_STEP_V = 0.05          # V, RMS step-to-step voltage change of a calm loop
RECOVERY_LEVEL = 1e-3       # m, "back under 1 mm"
SUSTAINED = 0.5             # second-half / first-half RMS step change of a limit cycle
MIN_REVERSALS = 10          # direction reversals of >= CALM_STEP_V steps of a limit cycle


def steady_state_start(start: float, stop: float) -> float:
    """First time [s] of the steady-state window of a run from ``start`` to ``stop``."""
    span = stop - start
    return stop - (STEADY_STATE_WINDOW if span >= 2 * STEADY_STATE_WINDOW else span / 2)


class TrackingMetrics(StepObserver):
    """Step observer accumulating the metrics of the module docstring.

    Parameters
    ----------
    plant, trajectory, controller : instance names
    window : (start, stop) of the steady-state window [s]; default from the run's
        start and stop (:func:`steady_state_start`)
    """

    def __init__(self, plant: str = "plant", trajectory: str = "trajectory",
                 controller: str = "controller",
                 window: tuple[float, float] | None = None):
        self.groups = {"pos": vector(plant + ".pos[{}]"),
                       "ref": vector(trajectory + ".pos_ref[{}]"),
                       "v": vector(controller + ".v[{}]"),
                       "i": vector(plant + ".i[{}]"),
                       "scale": vector(controller + ".scale[{}]")}
        self.window = window
        self.columns: dict[str, slice] = {}
        self._n = 0                      # samples seen
        self._sum_e2 = self._max_e = self._final_e = 0.0
        self._ss_n, self._ss_sum_e2, self._ss_max_e = 0, 0.0, 0.0
        self._peak_v = 0.0
        self._energy = 0.0
        self._last_above = -math.inf     # last time with error > RECOVERY_LEVEL
        self._prev: np.ndarray | None = None       # last row (for differences)
        self._prev_t = math.nan
        self._dv2 = np.zeros((2, 3))     # sum of dv^2 in the window's halves, per joint
        self._dv_n = np.zeros(2)
        self._reversals = np.zeros(3, int)
        self._last_sign = np.zeros(3)    # direction of the last step >= CALM_STEP_V
        self._scale: dict | None = None
        self._t0 = self._h = None

    # -- the step-observer protocol of puma_cosim.master.Simulation ------------------
    def step_variables(self, sim) -> list[str]:
        """The metric columns ``sim`` exchanges (none without wrist centre and reference)."""
        if self.window is None:
            self.window = (steady_state_start(sim.start, sim.stop), sim.stop)
        self._t0, self._h = sim.start, sim.step
        return self.select(sim.output_names)

    def on_steps(self, sim, n_first: int, values: np.ndarray) -> None:
        times = self._t0 + np.arange(n_first, n_first + len(values)) * self._h
        self.update(times, values)

    # -- the accumulation ---------------------------------------------------------
    def select(self, available: Sequence[str]) -> list[str]:
        """Fix the column layout from the ``available`` names; returns the columns."""
        have = set(available)
        if not all(n in have for n in self.groups["pos"] + self.groups["ref"]):
            self.columns = {}
            return []
        names: list[str] = []
        for key, group in self.groups.items():
            if all(n in have for n in group):
                self.columns[key] = slice(len(names), len(names) + 3)
                names += group
        return names

    def update(self, times: np.ndarray, values: np.ndarray) -> None:
        """Add consecutive samples: ``values[k]`` (the :meth:`select` columns) at ``times[k]``."""
        if not self.columns or not len(times):
            return
        col = self.columns
        e = np.linalg.norm(values[:, col["ref"]] - values[:, col["pos"]], axis=1)
        self._n += len(e)
        self._sum_e2 += float(e @ e)
        self._max_e = max(self._max_e, float(e.max()))
        self._final_e = float(e[-1])
        above = np.nonzero(e > RECOVERY_LEVEL)[0]
        if above.size:
            self._last_above = float(times[above[-1]])
        t_ss, t_end = self.window
        t_from = t_ss - TIME_TOLERANCE * max(1.0, abs(t_ss))    # a sample at t_ss is inside
        ss = times >= t_from
        if ss.any():
            self._ss_n += int(ss.sum())
            self._ss_sum_e2 += float(e[ss] @ e[ss])
            self._ss_max_e = max(self._ss_max_e, float(e[ss].max()))
        # differences and trapezoids need the row before this block
        rows = values if self._prev is None else np.vstack([self._prev, values])
        t = times if self._prev is None else np.concatenate([[self._prev_t], times])
        if "v" in col:
            v = rows[:, col["v"]]
            self._peak_v = max(self._peak_v, float(np.abs(values[:, col["v"]]).max()))
            dv = np.diff(v, axis=0)
            inside = t[:-1] >= t_from
            half = t[1:] >= (t_ss + t_end) / 2
            for k, part in enumerate((inside & ~half, inside & half)):
                self._dv2[k] += np.sum(dv[part] ** 2, axis=0)
                self._dv_n[k] += int(part.sum())
            self._count_reversals(dv[inside])
            if "i" in col:
                power = np.sum(v * rows[:, col["i"]], axis=1)
                self._energy += float(np.sum(np.diff(t) * (power[1:] + power[:-1]) / 2))
        if "scale" in col:
            self._scale_update(times, values[:, col["scale"]])
        self._prev, self._prev_t = values[-1].copy(), float(times[-1])

    def _count_reversals(self, dv: np.ndarray) -> None:
        for k in range(3):
            signs = np.sign(dv[:, k][np.abs(dv[:, k]) >= CALM_STEP_V])
            if not signs.size:
                continue
            if self._last_sign[k]:
                signs = np.concatenate([[self._last_sign[k]], signs])
            self._reversals[k] += int(np.count_nonzero(signs[1:] != signs[:-1]))
            self._last_sign[k] = signs[-1]

    def _scale_update(self, times: np.ndarray, s: np.ndarray) -> None:
        if self._scale is None:
            a0 = s[0].copy()
            self._scale = {"a0": a0, "max": a0.copy(), "first": [None] * 3,
                           "resets": np.zeros(3, int), "grown": np.zeros(3, bool),
                           "final": a0.copy()}
        st = self._scale
        grown = s > st["a0"] * (1 + 1e-9)
        before = np.vstack([st["grown"], grown[:-1]])
        st["resets"] += np.sum(before & ~grown, axis=0)
        for k in range(3):
            if st["first"][k] is None and grown[:, k].any():
                st["first"][k] = float(times[np.argmax(grown[:, k])])
        st["max"] = np.maximum(st["max"], s.max(axis=0))
        st["grown"], st["final"] = grown[-1], s[-1].copy()

    def result(self) -> dict:
        """The metrics so far (empty when the system has no wrist centre and reference)."""
        if not self.columns or not self._n:
            return {}
        out = {
            "rms_error_m": math.sqrt(self._sum_e2 / self._n),
            "max_error_m": self._max_e,
            "steady_state_max_error_m": self._ss_max_e if self._ss_n else None,
            "steady_state_rms_error_m": (math.sqrt(self._ss_sum_e2 / self._ss_n)
                                         if self._ss_n else None),
            "final_error_m": self._final_e,
            "steady_state_window_s": list(self.window),
            "last_error_above_1mm_s": (None if self._last_above == -math.inf
                                       else self._last_above),
            "steps_seen": self._n,
        }
        if "v" in self.columns:
            out["peak_voltage_V"] = self._peak_v
            out.update(chattering(self._dv2, self._dv_n, self._reversals))
        if "i" in self.columns and "v" in self.columns:
            out["electric_energy_J"] = self._energy
        if self._scale is not None:
            st = self._scale
            out["scaling"] = {f"joint{k + 1}": {
                "max": float(st["max"][k]), "first_growth_s": st["first"][k],
                "resets": int(st["resets"][k]), "final": float(st["final"][k])}
                for k in range(3)}
        return out


def chattering(dv2: np.ndarray, counts: np.ndarray, reversals: np.ndarray) -> dict:
    """RMS step change per joint and the verdict (module docstring) from the sums of
    dv^2 of the window's two halves (rows) per joint (columns), the number of
    differences in each half and the direction reversals per joint."""
    total = counts.sum()
    if not total:
        return {"voltage_step_rms_V": None, "voltage_step_reversals": None,
                "voltage_verdict": None}
    rms = np.sqrt(dv2.sum(axis=0) / total)
    halves = np.sqrt(dv2 / np.maximum(counts, 1)[:, None])
    noisy = rms > CALM_STEP_V
    cycling = noisy & (halves[1] >= SUSTAINED * halves[0]) & (reversals >= MIN_REVERSALS)
    verdict = "limit cycle" if cycling.any() else "settling" if noisy.any() else "calm"
    return {"voltage_step_rms_V": [float(x) for x in rms],
            "voltage_step_reversals": [int(x) for x in reversals], "voltage_verdict": verdict}


def flat(result: dict) -> dict:
    """``result`` with its per-joint lists as ``name[k]`` scalars and without the nested
    entries (for one CSV row)."""
    out = {}
    for key, value in result.items():
        if isinstance(value, list) and key != "steady_state_window_s":
            out.update({f"{key}[{k + 1}]": x for k, x in enumerate(value)})
        elif not isinstance(value, (dict, list)):
            out[key] = value
    return out


def tracking_metrics(results: np.ndarray, plant: str = "plant",
                     trajectory: str = "trajectory", controller: str = "controller",
                     window: tuple[float, float] | None = None) -> dict:
    """:class:`TrackingMetrics` of a table whose rows are consecutive communication
    steps (``time`` first), window default from its first and last time."""
    t = results["time"]
    if not len(t):
        return {}
    m = TrackingMetrics(plant, trajectory, controller,
                        window or (steady_state_start(float(t[0]), float(t[-1])),
                                   float(t[-1])))
    names = m.select(results.dtype.names)
    if names:
        m.update(t, np.column_stack([results[n] for n in names]))
    return m.result()


def significant(x: float, digits: int = 3) -> str:
    """``x`` with ``digits`` significant digits and no exponent: 4.60, 0.0000213."""
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(x))))
    return f"{x:.{decimals}f}"


def millimetres(x_mm: float) -> str:
    """A length [mm] for a table: 3 decimals (4.569), or 3 significant digits below 1 um
    (0.0000213, not 0.000)."""
    return f"{x_mm:.3f}" if abs(x_mm) >= 1e-3 or x_mm == 0 else significant(x_mm)
