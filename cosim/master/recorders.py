"""Stream results to CSV: an observer for :class:`puma_cosim.master.Simulation`.

Format: ``results.csv`` has one header line, ``time`` then ``instance.variable`` per
recorded variable, and one row per recorded communication point; every value is written
as ``repr`` writes it (shortest string that round-trips), so reading it back is bit-exact.
Units go to the sidecar ``results.units.json`` (``{column: unit}``, '' when none; ``time``
is s). The rows are written by the master's compiled library (``native/rows.c``, Ryu's
digits: 15 times faster than ``repr``) where it compiles, else by ``repr``: the same text.
"""
from __future__ import annotations

import ctypes
import io
import json
import os
import time as _time
from pathlib import Path
from typing import Sequence

import numpy as np

from puma_cosim.errors import CosimError
from puma_cosim.files import write_atomic
from puma_cosim.master import stepping
from puma_cosim.master.hooks import Observer, StepObserver

RECORD_PERIOD = 1e-3
"""s: the default spacing of recorded rows (every 1 ms of simulated time)."""
_NEVER = 1 << 62       # steps: an observer interval no run reaches


def interval_for(step: float, period: float = RECORD_PERIOD) -> int:
    """Steps of ``step`` [s] between rows ``period`` [s] apart (at least 1)."""
    return max(1, round(period / step))


class RecordingError(CosimError):
    """A results file could not be written (disk full, say); it was cut back to its last
    whole row. ``time``: that row's time [s] (None: no row was kept)."""

    def __init__(self, path: Path, error: OSError, time: float | None, header: bool):
        self.path, self.time = path, time
        kept = (f"it ends at its last whole row, t = {time!r} s" if time is not None
                else "it holds its header only" if header else "nothing was written")
        super().__init__(f"cannot write {path}: {error.strerror or error}; {kept}")


class Recorder(Observer, StepObserver):
    """Writes every ``interval``-th communication point (n = 0 included) to CSV.

    Where every recorded variable is an exchanged Real output, the recorder is a step
    observer: its rows are picked from the values of every step that the compiled loop
    keeps for the step observers, so the loop need not stop for them (paper-a at the
    CLI's 1 ms rows: 80 stops instead of 2000). Otherwise it is an observer called at
    its rows, reading its variables there. Both write the same rows (tests/master).

    Rows are kept in memory and written in blocks, the first one (with the file and its
    units sidecar) at the first write; a block that cannot be written whole
    (disk full) is cut off again, so the file always ends at a whole row, and
    :class:`RecordingError` says so.

    Parameters
    ----------
    path : CSV file to write (parent folders are created)
    variables : ``instance.variable`` names; None records every exchanged output
    interval : record when ``n % interval == 0`` [steps], and at the last point of a run
        an FMU ended
    flush_seconds : write to disk at least this often [s wall time] ...
    flush_rows : ... and after this many rows; always on :meth:`close`
    """

    def __init__(self, path: str | Path, variables: Sequence[str] | None = None,
                 interval: int = 1, flush_seconds: float = 0.5, flush_rows: int = 1000):
        if interval < 1:
            raise ValueError(f"interval must be >= 1 step, got {interval}")
        self.path = Path(path)
        self.variables = None if variables is None else list(variables)
        self.every = interval
        self.flush_seconds = flush_seconds
        self.flush_rows = flush_rows
        self._fd = None
        self._read = None              # the observer's reading of the variables
        self._tapped = False           # the rows come from on_steps
        self._last = None              # (n, values) of the last step seen there
        self._units: dict[str, str] = {}
        self._header = ""              # the header line, until it is written
        self._rows = np.zeros((0, 0))  # time and values of the rows kept, _kept of them
        self._kept = 0
        self._written = 0              # bytes of whole rows on disk
        self._written_t = None         # time of the last of them
        self._pending_t = None
        self._last_flush = None        # monotonic time of the last write, or of the first row

    @property
    def interval(self) -> int:
        """Steps between the master's observer calls: the rows', or, with the rows taken
        from the steps, as many as never come (it is still called at n = 0 and at an
        FMU's end of the run, as every observer is)."""
        return _NEVER if self._tapped else self.every

    @property
    def units_path(self) -> Path:
        """The units sidecar, ``<stem>.units.json`` beside the CSV."""
        return self.path.with_name(self.path.stem + ".units.json")

    def step_variables(self, sim) -> list[str]:
        names = sim.output_names if self.variables is None else self.variables
        self._units = {"time": "s", **{name: sim.unit(name) for name in names}}
        self._header = ",".join(["time", *names]) + "\n"
        self._rows = np.zeros((max(1, self.flush_rows), 1 + len(names)))
        self._tapped = sim.every_step(names)
        self._read = None if self._tapped else sim.reader(names)
        return names if self._tapped else []

    def on_steps(self, sim, n: int, values: np.ndarray) -> None:
        if not self._tapped:
            return
        self._last = (n + len(values) - 1, values[-1])
        first = -n % self.every
        rows = values[first::self.every]
        times = sim.start + np.arange(n + first, n + len(values), self.every) * sim.step
        for k in range(0, len(rows), len(self._rows)):
            self._keep(times[k:k + len(self._rows)], rows[k:k + len(self._rows)])

    def observe(self, sim, n: int, t: float) -> None:
        if not self._tapped:
            self._keep(np.array([t]), self._read()[None, :])
        elif n % self.every and self._last is not None and self._last[0] == n:
            self._keep(np.array([t]), self._last[1][None, :])    # the end an FMU asked

    def _keep(self, times: np.ndarray, rows: np.ndarray) -> None:
        """Rows of ``times`` [s] and ``rows`` (at most :attr:`flush_rows` of them), written
        when enough are kept or enough time went by."""
        if self._kept + len(rows) > len(self._rows):
            self.flush()
        block = self._rows[self._kept:self._kept + len(rows)]
        block[:, 0] = times
        block[:, 1:] = rows
        self._kept += len(rows)
        self._pending_t = float(times[-1])
        now = _time.monotonic()
        if self._last_flush is None:   # nothing on disk before the first write
            self._last_flush = now
        if self._kept >= len(self._rows) or now - self._last_flush >= self.flush_seconds:
            self.flush(now)

    def _create(self) -> None:
        """The units sidecar and the CSV file, at the first write."""
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(self.units_path, json.dumps(self._units, indent=1) + "\n")
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        except OSError as error:
            self._header, self._kept = "", 0
            raise RecordingError(Path(error.filename or self.path), error, None, False) from None

    def flush(self, now: float | None = None) -> None:
        """Write the kept rows to disk; RecordingError if they do not fit."""
        self._last_flush = _time.monotonic() if now is None else now
        if not self._kept:             # (the header goes with the first rows)
            return
        if self._fd is None:
            self._create()
        data = self._header.encode() + csv_rows(self._rows[:self._kept])
        self._header, self._kept = "", 0
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as error:
            try:
                os.ftruncate(self._fd, self._written)
            except OSError:
                pass
            raise RecordingError(self.path, error, self._written_t, self._written > 0) from None
        self._written += len(data)
        self._written_t = self._pending_t

    def close(self) -> None:
        """Write what is kept and close the file (called by ``Simulation.close``);
        idempotent."""
        try:
            self.flush()
        finally:
            fd, self._fd = self._fd, None
            if fd is not None:
                os.close(fd)


def csv_rows(rows: np.ndarray) -> bytes:
    """``rows`` (2-D, float64) as CSV lines, each value as ``repr`` writes it."""
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    try:
        lib = stepping.library()
    except RuntimeError:        # no compiler here: the same text, from repr
        return "".join(",".join(map(repr, row)) + "\n" for row in rows.tolist()).encode()
    out = bytearray(lib.rows_value_max() * rows.size + len(rows))
    n = lib.rows_csv(rows.ctypes.data, rows.shape[0], rows.shape[1],
                     (ctypes.c_char * len(out)).from_buffer(out))
    return bytes(memoryview(out)[:n])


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
        starts = np.flatnonzero(np.diff(b, prepend=b[0] - 1))    # each row's first step here
        rows = b[starts]                          # ascending, each once (ufunc.at: 5x slower)
        self.low[rows] = np.minimum(self.low[rows], np.minimum.reduceat(values, starts))
        self.high[rows] = np.maximum(self.high[rows], np.maximum.reduceat(values, starts))
        self._rows = max(self._rows, int(b[-1]) + 1)

    def table(self) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, np.ndarray]]]:
        """(row times [s], {name: (least, largest)}) of the rows seen so far."""
        t = self._t0 + np.arange(self._rows) * self._dt
        return t, {name: (self.low[:self._rows, k], self.high[:self._rows, k])
                   for k, name in enumerate(self.names)}
