"""Stream results to CSV: an observer for :class:`cosim.master.Simulation`.

Format: ``results.csv`` has one header line, ``time`` then ``instance.variable`` per
recorded variable, and one row per recorded communication point; every value is written
with ``repr`` (shortest string that round-trips), so reading it back is bit-exact. Units
go to the sidecar ``results.units.json`` (``{column: unit}``, '' when none; ``time`` is s).
"""
from __future__ import annotations

import io
import json
import time as _time
from pathlib import Path
from typing import Sequence

import numpy as np

from cosim.files import write_atomic
from cosim.master.hooks import Observer, StepObserver

RECORD_PERIOD = 1e-3
"""s: the default spacing of recorded rows (every 1 ms of simulated time)."""


def interval_for(step: float, period: float = RECORD_PERIOD) -> int:
    """Steps of ``step`` [s] between rows ``period`` [s] apart (at least 1)."""
    return max(1, round(period / step))


class Recorder(Observer):
    """Observer writing every ``interval``-th communication point (n = 0 included) to CSV.

    Parameters
    ----------
    path : CSV file to write (parent folders are created)
    variables : ``instance.variable`` names; None records every exchanged output
    interval : record when ``n % interval == 0`` [steps] (the master calls it then, and at
        the last point of a run an FMU ended)
    flush_seconds : flush to disk at least this often [s wall time] ...
    flush_rows : ... and after this many rows; always on :meth:`close`
    """

    def __init__(self, path: str | Path, variables: Sequence[str] | None = None,
                 interval: int = 1, flush_seconds: float = 0.5, flush_rows: int = 1000):
        if interval < 1:
            raise ValueError(f"interval must be >= 1 step, got {interval}")
        self.path = Path(path)
        self.variables = None if variables is None else list(variables)
        self.interval = interval
        self.flush_seconds = flush_seconds
        self.flush_rows = flush_rows
        self._file = None
        self._read = None
        self._pending = 0
        self._last_flush = 0.0

    @property
    def units_path(self) -> Path:
        """The units sidecar, ``<stem>.units.json`` beside the CSV."""
        return self.path.with_name(self.path.stem + ".units.json")

    def observe(self, sim, n: int, t: float) -> None:
        if self._file is None:
            self._open(sim)
        values = self._read()
        self._file.write(",".join([repr(t), *map(repr, values.tolist())]) + "\n")
        self._pending += 1
        now = _time.monotonic()
        if self._pending >= self.flush_rows or now - self._last_flush >= self.flush_seconds:
            self.flush(now)

    def _open(self, sim) -> None:
        names = sim.output_names if self.variables is None else self.variables
        self._read = sim.reader(names)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        units = {"time": "s", **{name: sim.unit(name) for name in names}}
        write_atomic(self.units_path, json.dumps(units, indent=1) + "\n")
        self._file = open(self.path, "w", newline="\n")
        self._file.write(",".join(["time", *names]) + "\n")
        self.flush()

    def flush(self, now: float | None = None) -> None:
        """Write buffered rows to disk."""
        if self._file is not None:
            self._file.flush()
        self._pending = 0
        self._last_flush = _time.monotonic() if now is None else now

    def close(self) -> None:
        """Flush and close the file (called by ``Simulation.close``); idempotent."""
        file, self._file = self._file, None
        if file is not None:
            file.close()


def read_results(path: str | Path) -> np.ndarray:
    """Read a results CSV into a NumPy structured array (float64 fields, ``time`` first).

    Field names are the header cells exactly (``instance.variable``). A final line
    without a newline (the tail of a run killed mid-write) is ignored.
    """
    path = Path(path)
    with open(path) as f:
        header = f.readline().rstrip("\n").split(",")
        body = f.read()
    # A run killed mid-write may leave a last line without its newline: drop it, so
    # that a crashed run's file still reads (every complete row is a whole sample).
    body = body[:body.rfind("\n") + 1]
    data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=np.float64)
    if data.size == 0:
        data = data.reshape(0, len(header))
    return structured(header, data)


def structured(names: Sequence[str], rows) -> np.ndarray:
    """Rows of samples (``time`` first) as a structured array with float64 fields ``names``."""
    data = np.asarray(rows, dtype=np.float64).reshape(-1, len(names))
    out = np.empty(len(data), dtype=[(name, np.float64) for name in names])
    for i, name in enumerate(names):
        out[name] = data[:, i]
    return out


class MemoryRecorder(Observer):
    """Observer keeping every ``interval``-th communication point in memory (default:
    every :data:`RECORD_PERIOD` of simulated time).

    ``variables`` not exchanged by the system are skipped; :meth:`table` gives the
    samples as :func:`read_results` would (``time`` first).
    """

    def __init__(self, variables: Sequence[str] | None = None, interval: int | None = None):
        self.variables = None if variables is None else list(variables)
        self.interval = interval
        self.names: list[str] = []
        self.rows: list[tuple] = []
        self._read = None

    def observe(self, sim, n: int, t: float) -> None:
        if self._read is None:
            exchanged = sim.output_names
            self.names = (exchanged if self.variables is None
                          else [v for v in self.variables if v in set(exchanged)])
            self._read = sim.reader(self.names)
            self.interval = self.interval or interval_for(sim.step)
        self.rows.append((t, *self._read().tolist()))

    def table(self) -> np.ndarray:
        """The samples so far, as :func:`read_results` gives a CSV's."""
        return structured(["time", *self.names], self.rows)


class StepEnvelope(StepObserver):
    """Step observer: the least and largest value of ``variables`` between recorded rows.

    Row b (time ``start + b * interval * step``) gets the extremes over the steps
    since row b - 1, row 0 the initial values, so a figure drawn from rows recorded
    every ``interval`` steps can still show what every step did. Only exchanged Real
    outputs are kept (others are skipped).
    """

    def __init__(self, variables: Sequence[str], interval: int):
        if interval < 1:
            raise ValueError(f"interval must be >= 1 step, got {interval}")
        self.variables = list(variables)
        self.interval = interval
        self.names: list[str] = []
        self.low = self.high = np.zeros((0, 0))
        self._rows = 0
        self._t0 = self._dt = 0.0

    def step_variables(self, sim) -> list[str]:
        exchanged = set(sim.output_names)
        self.names = [v for v in self.variables if v in exchanged]
        bins = sim.n_steps // self.interval + 2
        self.low = np.full((bins, len(self.names)), np.inf)
        self.high = np.full((bins, len(self.names)), -np.inf)
        self._t0, self._dt = sim.start, self.interval * sim.step
        return self.names

    def on_steps(self, sim, n_first: int, values: np.ndarray) -> None:
        if not self.names:
            return
        b = (np.arange(n_first, n_first + len(values)) + self.interval - 1) // self.interval
        np.minimum.at(self.low, b, values)
        np.maximum.at(self.high, b, values)
        self._rows = max(self._rows, int(b[-1]) + 1)

    def table(self) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
        """(row times [s], {name: (least, largest)}) of the rows seen so far."""
        t = self._t0 + np.arange(self._rows) * self._dt
        return t, {name: (self.low[:self._rows, k], self.high[:self._rows, k])
                   for k, name in enumerate(self.names)}
