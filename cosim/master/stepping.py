"""The FMI calls of one communication step as a plan, and two ways to repeat it.

:class:`Plan` holds the calls of one step in order (see ``cosim/master/native/exchange.c``):
set (gathered from the output arrays), doStep, get (into the output arrays). The master
builds one plan per algorithm and one for the initial propagation. :func:`run_native`
repeats a plan in compiled C, one ctypes call for many steps; :func:`run_python` does
the same in Python and is used where no C compiler is available. Both give the same
samples bit for bit (tests/master/test_stepping.py). Both append every completed step's
tapped outputs to the plan's :class:`TapBuffer`, which the master drains for its
every-step observers.

The library is compiled on first use with the machine's ``cc`` into the cache folder
(:func:`puma_cosim.cache.root`), one file per source digest; a failure to compile or load it
is remembered for the rest of the process.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import logging
import tempfile
from ctypes import (POINTER, Structure, byref, c_double, c_int32, c_int64, c_size_t, c_uint,
                    c_void_p)
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from puma_cosim import cache
from puma_cosim.master.fmi import FmiCallError

logger = logging.getLogger(__name__)

SET, STEP, GET = 0, 1, 2
DONE, FAILED, NONFINITE = 0, 1, 2
SOURCE = Path(__file__).parent / "native" / "exchange.c"
CFLAGS = ("-shared", "-fPIC", "-O2", "-ffp-contract=off", "-fvisibility=hidden")


@dataclass
class Call:
    """One FMI call of a step. ``values`` is what a set passes / where a get writes;
    a set with ``source`` first gathers ``values[:] = source[index]`` (then
    ``values *= factor; values += offset`` if ``factor`` is not None)."""

    kind: int
    instance: str
    function: str
    fn: object                       # ctypes function of the FMU
    component: int
    vr: ctypes.Array | None = None
    values: np.ndarray | None = None
    source: np.ndarray | None = None
    index: np.ndarray | None = None
    factor: np.ndarray | None = None
    offset: np.ndarray | None = None

    def __post_init__(self):
        self.n = 0 if self.values is None else len(self.values)
        self.buffer = None if self.values is None else np.ctypeslib.as_ctypes(self.values)


@dataclass
class Outcome:
    """``steps`` completed; then ``failed``: the call that answered worse than fmi2Warning
    (with its ``status``), or ``nonfinite``: the next step left a non-finite output."""

    steps: int
    failed: Call | None = None
    status: int = 0
    nonfinite: bool = False

    @property
    def ok(self) -> bool:
        """Every step asked for was completed."""
        return self.failed is None and not self.nonfinite

    def raise_failure(self) -> None:
        """FmiCallError for the failed call, if one failed."""
        if self.failed is not None:
            raise FmiCallError(self.failed.instance, self.failed.function, self.status)


class TapBuffer:
    """The every-step observers' rows not yet handed on: after each completed step, the
    Real outputs at ``index`` (positions in the plan's ``check`` array) in the next free
    row of :attr:`rows` (``rows`` of them).

    A row is added by :meth:`append` (the Python loop), or written by the compiled loop
    at :meth:`next_row_address` and counted by :meth:`written`; :meth:`drain` hands the
    rows on and empties the buffer. Nothing else changes how many rows are filled; a run
    never writes more rows than are :attr:`free`. Without an index nothing is kept.
    """

    def __init__(self, index: np.ndarray | None = None, rows: int = 1):
        self.index = np.zeros(0, np.intp) if index is None else np.asarray(index, np.intp)
        self.rows = np.zeros((rows, len(self.index)))
        self._filled = 0
        self._address = self.rows.ctypes.data
        self._row_bytes = 8 * len(self.index)

    @property
    def free(self) -> int:
        """Steps a run may still tap before the buffer must be drained (any number
        without an index)."""
        return len(self.rows) - self._filled if len(self.index) else 1 << 62

    def append(self, values: np.ndarray) -> None:
        """One completed step: ``values[index]`` into the next free row."""
        if len(self.index):
            self.rows[self._filled] = values[self.index]
            self._filled += 1

    def next_row_address(self) -> int:
        """Address of the next free row: where the compiled loop writes the rows of the
        steps it completes, one after the other."""
        return self._address + self._filled * self._row_bytes

    def written(self, steps: int) -> None:
        """The compiled loop wrote ``steps`` rows from :meth:`next_row_address` on."""
        if len(self.index):
            self._filled += steps

    def drain(self) -> np.ndarray:
        """The filled rows, oldest first (a view, valid until the next step); the buffer
        is empty again."""
        rows, self._filled = self.rows[:self._filled], 0
        return rows


class Plan:
    """The calls of one step; ``check``: the Real outputs tested for finiteness;
    ``taps``: the :class:`TapBuffer` of the outputs at ``tap`` (indices into ``check``),
    ``rows`` steps long."""

    def __init__(self, calls: list[Call], check: np.ndarray | None,
                 tap: np.ndarray | None = None, rows: int = 1):
        self.calls = calls
        self.check = check
        self.taps = TapBuffer(tap, rows)
        self._native = None

    def native_args(self) -> tuple:
        """The calls as the C structs of exchange.c with the other fixed arguments of
        ``exchange_run`` (built once; they keep the buffers alive)."""
        if self._native is None:
            ops = (_Op * max(1, len(self.calls)))()
            for op, call in zip(ops, self.calls):
                op.kind = call.kind
                op.real = int(call.values is None or call.values.dtype == np.float64)
                op.fn = ctypes.cast(call.fn, c_void_p)
                op.component = call.component
                op.vr = ctypes.cast(call.vr, POINTER(c_uint)) if call.vr is not None else None
                op.n = call.n
                op.values = ctypes.cast(call.buffer, c_void_p) if call.buffer is not None else None
                if call.source is not None:
                    op.source = call.source.ctypes.data
                    op.index = call.index.ctypes.data
                    if call.factor is not None:
                        op.factor = call.factor.ctypes.data
                        op.offset = call.offset.ctypes.data
            check, tap = self.check, self.taps.index
            self._native = (ops, len(self.calls), None if check is None else check.ctypes.data,
                            0 if check is None else len(check), tap.ctypes.data, len(tap),
                            c_int64(), c_int64(), c_int32())
        return self._native


class _Op(Structure):
    _fields_ = [("kind", c_int32), ("real", c_int32), ("fn", c_void_p), ("component", c_void_p),
                ("vr", POINTER(c_uint)), ("n", c_size_t), ("values", c_void_p),
                ("source", c_void_p), ("index", c_void_p), ("factor", c_void_p),
                ("offset", c_void_p)]


def _make(call: Call, t: float, h: float) -> int:
    """Make one call of the step from ``t``; its fmi2Status."""
    if call.kind == STEP:
        return call.fn(call.component, t, h, 1)
    if call.source is not None:
        call.values[:] = call.source[call.index]
        if call.factor is not None:
            call.values *= call.factor
            call.values += call.offset
    return call.fn(call.component, call.vr, call.n, call.buffer)


def _completed(plan: Plan) -> bool:
    """After a step's calls: False if an output is non-finite, else the step's row tapped."""
    if plan.check is not None and not np.isfinite(plan.check).all():
        return False
    plan.taps.append(plan.check)
    return True


def run_python(plan: Plan, t0: float, h: float, n_from: int, n_to: int) -> Outcome:
    """Steps ``n_from .. n_to - 1`` of ``plan``, each doStep at ``t0 + n*h``."""
    for n in range(n_from, n_to):
        t = t0 + n * h
        for call in plan.calls:
            status = _make(call, t, h)
            if status > 1:
                return Outcome(n - n_from, call, status)
        if not _completed(plan):
            return Outcome(n - n_from, nonfinite=True)
    return Outcome(n_to - n_from)


def finish_step(plan: Plan, after: Call, t: float, h: float, accept) -> Outcome:
    """The calls of the step from ``t`` that follow ``after`` (which failed), then the
    step's finiteness check and row; a call answering worse than fmi2Warning ends it
    unless ``accept(call, status)``. One step on success."""
    first = next(k for k, call in enumerate(plan.calls) if call is after) + 1
    for call in plan.calls[first:]:
        status = _make(call, t, h)
        if status > 1 and not accept(call, status):
            return Outcome(0, call, status)
    if not _completed(plan):
        return Outcome(0, nonfinite=True)
    return Outcome(1)


def run_native(plan: Plan, t0: float, h: float, n_from: int, n_to: int) -> Outcome:
    """As :func:`run_python`, in one call of the compiled loop.

    The call keeps the GIL: Python FMUs take it for nearly all of a step anyway, and
    handing it back and forth for each of a step's calls costs about 3 % of paper-a.
    Other threads and signal handlers run between calls (the master makes one call per
    at most 256 steps) and, where a Python FMU runs in this interpreter, inside its calls.
    """
    ops, nops, check, ncheck, tap, ntap, done, failed, status = plan.native_args()
    rc = _library().exchange_run(ops, nops, t0, h, n_from, n_to, check, ncheck, tap, ntap,
                                 plan.taps.next_row_address(), byref(done), byref(failed),
                                 byref(status))
    plan.taps.written(done.value)
    if rc == FAILED:
        return Outcome(done.value, plan.calls[failed.value], status.value)
    return Outcome(done.value, nonfinite=rc == NONFINITE)


def runner():
    """:func:`run_native` if the library compiles and loads here (once per machine), else
    :func:`run_python` (with a warning on the logger ``puma_cosim.master.stepping``)."""
    try:
        _library()
        return run_native
    except RuntimeError as exc:
        logger.warning("%s; the master steps in Python instead (slower, same results)", exc)
        return run_python


_LIB = None   # the loaded library, or the RuntimeError that prevented it


def _library():
    global _LIB
    if _LIB is None:
        try:
            lib = ctypes.PyDLL(str(_compiled()))   # holds the GIL: see run_native
        except OSError as exc:
            _LIB = RuntimeError(f"cannot load the compiled stepping loop ({exc})")
        except RuntimeError as exc:
            _LIB = exc
        else:
            lib.exchange_run.restype = ctypes.c_int
            lib.exchange_run.argtypes = [POINTER(_Op), c_size_t, c_double, c_double, c_int64,
                                         c_int64, c_void_p, c_size_t, c_void_p, c_size_t,
                                         c_void_p, POINTER(c_int64), POINTER(c_int64),
                                         POINTER(c_int32)]
            _LIB = lib
    if isinstance(_LIB, RuntimeError):
        raise _LIB
    return _LIB


def _compiled() -> Path:
    """``exchange-<digest>.so`` in the cache, compiled if missing (atomically)."""
    source = SOURCE.read_bytes()
    digest = hashlib.sha256(source + " ".join(CFLAGS).encode()).hexdigest()[:16]
    root = cache.root()
    path = root / f"exchange-{digest}.so"
    if path.is_file():
        return path
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler (cc) to build cosim/master/native/exchange.c")
    root.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="exchange-", suffix=".so", dir=root)
    os.close(fd)
    try:
        proc = subprocess.run([cc, *CFLAGS, "-o", tmp, str(SOURCE)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {SOURCE.name} failed: {proc.stderr.strip()}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
