"""The FMI calls of one communication step as a plan, and two ways to repeat it.

:class:`Plan` holds the calls of one step in order (see ``cosim/master/native/exchange.c``):
set (gathered from the output arrays), doStep, get (into the output arrays), each with
the signature of its FMI version (FMI 3.0: ``nValues``, and fmi3DoStep's outputs into
the instance's :class:`~puma_cosim.master.fmi3.StepOutputs`). The master
builds one plan per algorithm and one for the initial propagation. :func:`run_native`
repeats a plan in compiled C, one ctypes call for many steps; :func:`run_python` does
the same in Python and is used where no C compiler is available. Both give the same
samples bit for bit (tests/master/test_stepping.py). Both append every completed step's
tapped outputs to the plan's :class:`TapBuffer`, which the master drains for its
every-step observers.

The library (``native/exchange.c``, and ``native/rows.c``, which the recorder writes its
rows with) is compiled on first use with the machine's ``cc`` into the cache folder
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
from puma_cosim.master.fmi import FmiCallError, FmiStatus
from puma_cosim.master.fmi3 import protocol_problem
from puma_cosim.master.kinds import STORAGE, STORAGE_CODES

logger = logging.getLogger(__name__)

SET, STEP, GET = 0, 1, 2
DONE, FAILED, NONFINITE = 0, 1, 2
NATIVE = Path(__file__).parent / "native"
SOURCES = (NATIVE / "exchange.c", NATIVE / "rows.c")
"""The library's sources; rows.c includes the vendored Ryu (``native/ryu``)."""
CFLAGS = ("-shared", "-fPIC", "-O2", "-ffp-contract=off", "-fvisibility=hidden")


@dataclass
class Call:
    """One FMI call of a step. ``values`` is what a set passes / where a get writes;
    a set with ``source`` first gathers ``values[:] = source[index]`` (converted to the
    type of ``values``; then ``values *= factor; values += offset`` if ``factor`` is not
    None). ``fmi3``: FMI 3.0's signature (``nValues`` after the values); ``outputs``:
    where an fmi3DoStep writes its outputs."""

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
    fmi3: bool = False
    outputs: object = None           # fmi3.StepOutputs of a STEP of FMI 3.0

    def __post_init__(self):
        self.n = 0 if self.values is None else len(self.values)
        self.nvr = 0 if self.vr is None else len(self.vr)
        self.buffer = None if self.values is None else _as_ctypes(self.values)
        if self.outputs is not None:         # pointers to its four fields
            o = self.outputs
            self.output_refs = tuple(
                ctypes.pointer(ctype.from_buffer(o, getattr(type(o), field).offset))
                for field, ctype in (("event_handling_needed", ctypes.c_bool),
                                     ("terminate_simulation", ctypes.c_bool),
                                     ("early_return", ctypes.c_bool),
                                     ("last_successful_time", ctypes.c_double)))

    def stops(self, status: int) -> bool:
        """Does the stepping stop after this call answered ``status``: worse than
        fmi2Warning, or an fmi3DoStep that set one of its flags?"""
        return status > 1 or (self.outputs is not None and self.outputs.stops())


def _as_ctypes(values: np.ndarray):
    """A ctypes view of ``values`` (NumPy's bool as ctypes' one-byte bool)."""
    if values.dtype == np.bool_:
        return (ctypes.c_bool * len(values)).from_buffer(values)
    return np.ctypeslib.as_ctypes(values)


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
        """FmiCallError for the failed call, if one failed; an fmi3DoStep that stopped
        with a flag it must not set counts as fmi3Error (:func:`fmi3.protocol_problem`)."""
        call = self.failed
        if call is None:
            return
        if self.status <= FmiStatus.WARNING and call.outputs is not None:
            problem = protocol_problem(call.outputs) or "returned terminateSimulation = true"
            raise FmiCallError(call.instance, call.function, FmiStatus.ERROR, problem)
        raise FmiCallError(call.instance, call.function, self.status)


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
    """The calls of one step; ``check``, ``check32``: the Float64 (Real) and Float32
    outputs tested for finiteness; ``taps``: the :class:`TapBuffer` of the outputs at
    ``tap`` (indices into ``check``), ``rows`` steps long."""

    def __init__(self, calls: list[Call], check: np.ndarray | None,
                 tap: np.ndarray | None = None, rows: int = 1,
                 check32: np.ndarray | None = None):
        self.calls = calls
        self.check = check
        self.check32 = check32 if check32 is not None and len(check32) else None
        self.taps = TapBuffer(tap, rows)
        self._native = None

    def native_args(self) -> tuple:
        """The calls as the C structs of exchange.c with the other fixed arguments of
        ``exchange_run`` (built once; they keep the buffers alive)."""
        if self._native is None:
            ops = (_Op * max(1, len(self.calls)))()
            for op, call in zip(ops, self.calls):
                op.kind = call.kind + (_FMI3_KINDS if call.fmi3 else 0)
                op.fn = ctypes.cast(call.fn, c_void_p)
                op.component = call.component
                op.vr = ctypes.cast(call.vr, POINTER(c_uint)) if call.vr is not None else None
                op.nvr = call.nvr
                op.n = call.n
                op.values = ctypes.cast(call.buffer, c_void_p) if call.buffer is not None else None
                if call.values is not None:
                    op.type = _CODE[call.values.dtype]
                if call.source is not None:
                    op.source_type = _CODE[call.source.dtype]
                    same = op.type == op.source_type
                    op.gather = (0 if same and op.type == STORAGE_CODES["Float64"] else
                                 1 if same and op.type == STORAGE_CODES["Int32"] else 2)
                    op.source = call.source.ctypes.data
                    op.index = call.index.ctypes.data
                    if call.factor is not None:
                        op.factor = call.factor.ctypes.data
                        op.offset = call.offset.ctypes.data
                if call.outputs is not None:
                    op.outputs = ctypes.addressof(call.outputs)
            check, check32, tap = self.check, self.check32, self.taps.index
            self._native = (ops, len(self.calls), None if check is None else check.ctypes.data,
                            0 if check is None else len(check),
                            None if check32 is None else check32.ctypes.data,
                            0 if check32 is None else len(check32), tap.ctypes.data, len(tap),
                            c_int64(), c_int64(), c_int32())
        return self._native


_CODE = {np.dtype(dtype): STORAGE_CODES[kind] for kind, (_, dtype) in STORAGE.items()}
"""NumPy dtype -> the storage type's number in exchange.c."""
_FMI3_KINDS = 3     # EXCHANGE_SET3 - EXCHANGE_SET: an FMI 3.0 call's kind in exchange.c


class _Op(Structure):
    _fields_ = [("kind", c_int32), ("gather", c_int32), ("fn", c_void_p), ("component", c_void_p),
                ("vr", POINTER(c_uint)), ("nvr", c_size_t), ("n", c_size_t),
                ("values", c_void_p), ("type", c_int32), ("source_type", c_int32),
                ("source", c_void_p), ("index", c_void_p), ("factor", c_void_p),
                ("offset", c_void_p), ("outputs", c_void_p)]


def _make(call: Call, t: float, h: float) -> int:
    """Make one call of the step from ``t``; its fmi2Status (fmi3Status)."""
    if call.kind == STEP:
        if call.outputs is not None:
            return call.fn(call.component, t, h, True, *call.output_refs)
        return call.fn(call.component, t, h, 1)
    if call.source is not None:
        call.values[:] = call.source[call.index]
        if call.factor is not None:
            call.values *= call.factor
            call.values += call.offset
    if call.fmi3:
        return call.fn(call.component, call.vr, call.nvr, call.buffer, call.n)
    return call.fn(call.component, call.vr, call.n, call.buffer)


def _completed(plan: Plan) -> bool:
    """After a step's calls: False if an output is non-finite, else the step's row tapped."""
    if plan.check is not None and not np.isfinite(plan.check).all():
        return False
    if plan.check32 is not None and not np.isfinite(plan.check32).all():
        return False
    plan.taps.append(plan.check)
    return True


def run_python(plan: Plan, t0: float, h: float, n_from: int, n_to: int) -> Outcome:
    """Steps ``n_from .. n_to - 1`` of ``plan``, each doStep at ``t0 + n*h``."""
    for n in range(n_from, n_to):
        t = t0 + n * h
        for call in plan.calls:
            status = _make(call, t, h)
            if status > 1 or (call.outputs is not None and call.outputs.stops()):
                return Outcome(n - n_from, call, status)
        if not _completed(plan):
            return Outcome(n - n_from, nonfinite=True)
    return Outcome(n_to - n_from)


def finish_step(plan: Plan, after: Call, t: float, h: float, accept) -> Outcome:
    """The calls of the step from ``t`` that follow ``after`` (which failed), then the
    step's finiteness check and row; a call that stops the stepping (:meth:`Call.stops`)
    ends it unless ``accept(call, status)``. One step on success."""
    first = next(k for k, call in enumerate(plan.calls) if call is after) + 1
    for call in plan.calls[first:]:
        status = _make(call, t, h)
        if call.stops(status) and not accept(call, status):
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
    ops, nops, check, ncheck, check32, ncheck32, tap, ntap, done, failed, status = \
        plan.native_args()
    rc = library().exchange_run(ops, nops, t0, h, n_from, n_to, check, ncheck, check32,
                                 ncheck32, tap, ntap, plan.taps.next_row_address(),
                                 byref(done), byref(failed), byref(status))
    plan.taps.written(done.value)
    if rc == FAILED:
        return Outcome(done.value, plan.calls[failed.value], status.value)
    return Outcome(done.value, nonfinite=rc == NONFINITE)


def runner():
    """:func:`run_native` if the library compiles and loads here (once per machine), else
    :func:`run_python` (with a warning on the logger ``puma_cosim.master.stepping``)."""
    try:
        library()
        return run_native
    except RuntimeError as exc:
        logger.warning("%s; the master steps in Python instead (slower, same results)", exc)
        return run_python


_LIB = None   # the loaded library, or the RuntimeError that prevented it


def library():
    """The compiled library (ctypes), compiled and loaded on first use; RuntimeError if it
    cannot be, here (no compiler, say)."""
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
                                         c_void_p, c_size_t, c_void_p, POINTER(c_int64),
                                         POINTER(c_int64), POINTER(c_int32)]
            lib.rows_csv.restype = c_size_t
            lib.rows_csv.argtypes = [c_void_p, c_size_t, c_size_t, c_void_p]
            lib.rows_value_max.restype = c_size_t
            lib.rows_value_max.argtypes = []
            _LIB = lib
    if isinstance(_LIB, RuntimeError):
        raise _LIB
    return _LIB


def _compiled() -> Path:
    """``exchange-<digest>.so`` in the cache, compiled if missing (atomically)."""
    digest = hashlib.sha256(" ".join(CFLAGS).encode())
    for source in (*SOURCES, *sorted((NATIVE / "ryu").iterdir())):
        digest.update(source.name.encode() + b"\0" + source.read_bytes())
    digest = digest.hexdigest()[:16]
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
        proc = subprocess.run([cc, *CFLAGS, "-I", str(NATIVE), "-o", tmp, *map(str, SOURCES)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling {' and '.join(s.name for s in SOURCES)} failed: "
                               f"{proc.stderr.strip()}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
