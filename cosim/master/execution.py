"""Fixed-step FMI 2.0 co-simulation master: Jacobi and Gauss-Seidel.

Semantics (see ``docs/master.md``): communication points are ``t_n = t0 + n*h``, computed,
never accumulated. ``doStep(t_n, h)`` of an FMU reads the inputs it holds and yields its
outputs at ``t_{n+1}``. Under Jacobi every input holds, during the step from ``t_n``, the
connected output at ``t_n``; under Gauss-Seidel it holds the newest value, i.e. the output
at ``t_{n+1}`` when its source steps earlier in the order, else at ``t_n``.

Roles: the algorithm steps; observers ``f(sim, n, t)`` only read (called after
initialization with n = 0 and after every step, or every ``interval``-th); manipulators
``f(sim, n, t)`` only write (called before the step from ``t_n``; they may set parameters
and unconnected inputs). The FMI calls of a step are a plan (``cosim.master.stepping``) that
compiled C repeats between hook calls.
"""
from __future__ import annotations

import ctypes
import heapq
import math
import shutil
import sys
from collections import defaultdict, deque
from ctypes import byref, c_double, c_int, c_uint
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import fmpy
import numpy as np
from fmpy import calloc, extract, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from cosim.master import stepping as exchange
from cosim.master.stepping import Call, Plan
from cosim.master.fmi import FmiCallError, FmiStatus
from cosim.master.ssp import System, Value
from cosim.master.validate import ERROR, read_model_descriptions, validate

ALGORITHMS = ("jacobi", "gauss-seidel")
Hook = Callable[["Simulation", int, float], None]
LogCallback = Callable[[str, str, str, str], None]
"""``log(instance, status, category, message)``; status is ``OK``, ``WARNING``, ..."""

# exchange kind -> (ctypes element, numpy dtype, FMI getter, FMI setter)
_KINDS = {
    "Real": (c_double, np.float64, "fmi2GetReal", "fmi2SetReal"),
    "Integer": (c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
    "Boolean": (c_int, np.int32, "fmi2GetBoolean", "fmi2SetBoolean"),
}
_KIND_OF = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
_MESSAGES_KEPT = 50
_STEPS_PER_CALL = 256   # steps per native call at most: signals are seen between calls
_TAP_ROWS = 2048        # steps the step observers get at once (at most)


def _interval(hook) -> int:
    """Steps between calls of an observer or manipulator (its ``interval``, default 1)."""
    k = getattr(hook, "interval", None)
    return int(k) if k else 1


def _sees_every_step(observer) -> bool:
    """An observer that declares ``step_variables(sim)`` and ``on_steps(sim, n, values)``:
    it gets every communication step's values of those exchanged Real outputs, in blocks
    (``values[k]`` is step ``n + k``), instead of being called as ``f(sim, n, t)``."""
    return hasattr(observer, "step_variables") and hasattr(observer, "on_steps")


class SimulationError(RuntimeError):
    """The system or the run settings are unusable (raised before any FMU is stepped)."""


class RunStatus(StrEnum):
    """How a run (or initialization) ended."""

    OK = "ok"
    DISCARD = "discard"
    ERROR = "error"
    FATAL = "fatal"
    NONFINITE = "nonfinite"


@dataclass(frozen=True)
class RunResult:
    """Outcome of :meth:`Simulation.run` (or of a partial advance).

    Attributes
    ----------
    status : how it ended
    time : last communication point with consistent results [s]
    steps : communication steps completed since ``start``
    message : empty when OK; otherwise names instance, variable or call, and time
    """

    status: RunStatus
    time: float
    steps: int
    message: str = ""

    @property
    def ok(self) -> bool:
        """True when the run reached its target."""
        return self.status is RunStatus.OK


def print_log(instance: str, status: str, category: str, message: str) -> None:
    """Default log callback: FMU messages of status WARNING and worse go to stderr."""
    if status != "OK":
        print(f"[{status}] {instance}: {message}", file=sys.stderr)


def steps_between(t_from: float, t_to: float, step: float) -> int:
    """Number of steps of ``step`` from ``t_from`` to ``t_to``; SimulationError unless integral.

    Integral means within 1e-9 relative of an integer.
    """
    x = (t_to - t_from) / step
    n = round(x)
    if not math.isfinite(x) or abs(x - n) > 1e-9 * max(1.0, abs(x)):
        raise SimulationError(f"{t_to - t_from!r} s is not a whole number of {step!r} s steps")
    return n


def default_order(system: System) -> list[str]:
    """Gauss-Seidel order: Kahn topological order of the output-feeds-input graph.

    Among ready components the one earliest in the system's component order goes first;
    when only cycles remain, the remaining component earliest in that order is taken
    (its incoming connections then see values of t_n).
    """
    names = list(system.components)
    rank = {n: i for i, n in enumerate(names)}
    succ: dict[str, set[str]] = defaultdict(set)
    indeg = dict.fromkeys(names, 0)
    for c in system.connections:
        a, b = c.start_element, c.end_element
        if a != b and a in indeg and b in indeg and b not in succ[a]:  # unknown: validation's
            succ[a].add(b)
            indeg[b] += 1
    ready = [rank[n] for n in names if indeg[n] == 0]
    heapq.heapify(ready)
    done: list[str] = []
    remaining = set(names)
    while remaining:
        if not ready:  # only cycles left: break at the earliest remaining component
            heapq.heappush(ready, min(rank[n] for n in remaining))
        name = names[heapq.heappop(ready)]
        if name not in remaining:
            continue
        remaining.discard(name)
        done.append(name)
        for b in succ[name]:
            indeg[b] -= 1
            if indeg[b] == 0 and b in remaining:
                heapq.heappush(ready, rank[b])
    return done


def order_notes(system: System, order: Sequence[str]) -> list[str]:
    """What a Gauss-Seidel ``order`` means for feedback loops, one line per cycle.

    For every cycle of the output-feeds-input graph (self-loops aside), the note
    names its instances and the connections that run against ``order``: their
    inputs hold the source's value of t_n, not t_{n+1}. Empty for an acyclic system
    stepped in a topological order.
    """
    position = {name: i for i, name in enumerate(order)}
    succ: dict[str, set[str]] = defaultdict(set)
    for c in system.connections:
        if c.start_element != c.end_element and c.start_element in position \
                and c.end_element in position:
            succ[c.start_element].add(c.end_element)
    notes = []
    for cycle in _cycles(list(system.components), succ):
        members = set(cycle)
        back = [str(c) for c in system.connections
                if c.start_element in members and c.end_element in members
                and c.start_element != c.end_element
                and position[c.start_element] > position[c.end_element]]
        first = min(cycle, key=position.__getitem__)
        notes.append(f"gauss-seidel: {', '.join(sorted(cycle, key=position.__getitem__))} "
                     f"form a feedback cycle; the order {', '.join(order)} breaks it at "
                     f"'{first}': {'; '.join(back)} hold{'s' if len(back) == 1 else ''} "
                     "the source's value of t_n")
    return [note.replace("\r", "\\r").replace("\n", "\\n") for note in notes]  # one line


def _cycles(names: list[str], succ: Mapping[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (iterative Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in names:
        if root in index:
            continue
        work = [(root, iter(sorted(succ.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(succ.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(component)
    return found


def fmi_callbacks(on_message: LogCallback) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks whose logger calls ``on_message(instance, status, category, text)``.

    Keep the returned structure alive as long as any instance made with it.
    """
    labels = [s.name for s in FmiStatus]

    def logger(env, instance, status, category, message):
        name = instance.decode(errors="replace") if instance else "?"
        label = labels[status] if 0 <= status < len(labels) else str(status)
        cat = category.decode(errors="replace") if category else ""
        text = message.decode(errors="replace") if message else ""
        on_message(name, label, cat, text)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    from fmpy.logging import addLoggerProxy  # formats the variadic message in C
    addLoggerProxy(byref(callbacks))
    return callbacks


def extract_for_here(fmu) -> str:
    """Extract ``fmu`` into a new temporary folder, without other platforms' binaries
    and the documentation (a third less to write for our FMUs)."""
    mine = f"binaries/{fmpy.platform}/"
    return extract(str(fmu), include=lambda name: name.startswith(mine) or not (
        name.startswith("binaries/") or name.startswith("documentation/")))


class ExtractedFmus:
    """FMU archives extracted once and kept, for runs that reuse them (``cosim.study.sweep``).

    A :class:`Simulation` whose ``extracted`` is set takes its unzip folders from here
    and does not delete them on close; the FMUs' Python modules, imported by the first
    instance, stay valid for the next runs. :meth:`close` deletes the folders.
    """

    def __init__(self) -> None:
        self.dirs: dict[str, str] = {}

    def folder(self, fmu) -> str:
        """The unzip folder of ``fmu`` (extracted on first use)."""
        key = str(Path(fmu).resolve())
        if key not in self.dirs:
            self.dirs[key] = extract_for_here(key)
        return self.dirs[key]

    def close(self) -> None:
        for d in self.dirs.values():
            shutil.rmtree(d, ignore_errors=True)
        self.dirs.clear()


class _Slave:
    """One FMU instance: raw FMI functions, precomputed value-reference arrays, state."""

    def __init__(self, name: str, md, unzipdir: str):
        self.name = name
        self.md = md
        self.variables = {v.name: v for v in md.modelVariables}
        self.unzipdir = unzipdir
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, instanceName=name,
                             modelIdentifier=md.coSimulation.modelIdentifier)
        self.component = None
        self.callable = True  # False after Error (then only fmi2FreeInstance) or Fatal
        self.freeable = True  # False after Fatal: no call at all
        self.initialized = False
        self.gets: list[dict] = []   # keyword arguments of its get Calls (exchange.Call)
        self.sets: list[dict] = []   # ... and of its set Calls

    def instantiate(self, callbacks: fmi2CallbackFunctions) -> None:
        """fmi2Instantiate as co-simulation slave, invisible, with logging on."""
        resources = Path(self.unzipdir, "resources").as_uri().encode()
        self.component = self.fmu.fmi2Instantiate(
            self.name.encode(), 1, self.md.guid.encode(), resources, byref(callbacks), 0, 1)
        if not self.component:
            self.callable = False
            raise FmiCallError(self.name, "fmi2Instantiate", FmiStatus.ERROR)

    def fn(self, name: str):
        """The FMI function ``name`` (ctypes, argtypes set by fmpy)."""
        return getattr(self.fmu.dll, name)

    def calls(self, kind: int) -> list[Call]:
        """This instance's calls of one step of ``kind`` (exchange.SET, STEP, GET)."""
        if kind == exchange.STEP:
            return [Call(exchange.STEP, self.name, "fmi2DoStep", self.fn("fmi2DoStep"),
                         self.component)]
        specs = self.sets if kind == exchange.SET else self.gets
        return [Call(kind, self.name, spec["function"], self.fn(spec["function"]), self.component,
                     **{k: v for k, v in spec.items() if k != "function"}) for spec in specs]

    def call(self, name: str, *args) -> None:
        """Call an FMI function on this instance; FmiCallError for Discard and worse."""
        status = getattr(self.fmu.dll, name)(self.component, *args)
        if status > FmiStatus.WARNING:
            raise FmiCallError(self.name, name, status)

    def set_values(self, kind: str, vrs: Sequence[int], values: Sequence[Value]) -> None:
        """Set variables of FMI type ``kind`` (Real, Integer, Boolean, String)."""
        n = len(vrs)
        vr = (c_uint * n)(*vrs)
        if kind == "String":
            buf = (ctypes.c_char_p * n)(*(str(v).encode() for v in values))
            self.call("fmi2SetString", vr, n, buf)
        else:
            ctype, _, _, setter = _KINDS[kind]
            self.call(setter, vr, n, (ctype * n)(*values))

    def get_values(self, kind: str, vrs: Sequence[int]) -> list:
        """Values of variables of exchange kind ``kind``."""
        n = len(vrs)
        ctype, _, getter, _ = _KINDS[kind]
        buf = (ctype * n)()
        self.call(getter, (c_uint * n)(*vrs), n, buf)
        return list(buf)


class Simulation:
    """A fixed-step co-simulation of an FMI 2.0 system.

    Parameters
    ----------
    system : the system (instances, connections, start values)
    step : communication step h [s]; None takes ``system.default_experiment.step``
    stop : stop time [s]; None takes ``system.default_experiment.stop``
    start : start time t0 [s]; None takes ``system.default_experiment.start``
    algorithm : ``"jacobi"`` or ``"gauss-seidel"``
    order : Gauss-Seidel stepping order (all instance names); default :func:`default_order`
    overrides : start values ``{"instance.variable": value}`` applied after the SSP bindings
    observers : read-only hooks ``f(sim, n, t)``, after initialization and each step;
        an optional ``close()`` is called by :meth:`close`
    manipulators : write-only hooks ``f(sim, n, t)``, before the step from ``t_n``
    log : FMU log callback, see :data:`LogCallback`; default :func:`print_log`
    runner : how a step's plan is repeated, :func:`exchange.run_native` (default, where a
        C compiler is available) or :func:`exchange.run_python`; the samples are the same

    Hooks are called every step unless they have an attribute ``interval`` (steps): then
    only at the n with ``n % interval == 0`` (the master runs the steps in between in one
    native call).

    Raises
    ------
    SimulationError
        the system has validation errors (all listed), or step/stop/order are unusable.
    """

    def __init__(self, system: System, step: float | None = None, stop: float | None = None,
                 start: float | None = None, algorithm: str = "jacobi",
                 order: Sequence[str] | None = None, overrides: Mapping[str, Value] | None = None,
                 observers: Iterable[Hook] = (), manipulators: Iterable[Hook] = (),
                 log: LogCallback = print_log, runner=None):
        de = system.default_experiment
        self.system = system
        self.start = float(de.start if start is None else start)
        self.step = de.step if step is None else step
        self.stop = de.stop if stop is None else stop
        if self.step is None or not self.step > 0:
            raise SimulationError(f"communication step must be > 0, got {self.step!r}")
        if self.stop is None:
            raise SimulationError("no stop time given and the system has no default stopTime")
        self.step, self.stop = float(self.step), float(self.stop)
        if not all(map(math.isfinite, (self.step, self.stop, self.start))):
            raise SimulationError(f"start {self.start!r} s, stop {self.stop!r} s and step "
                                  f"{self.step!r} s must be finite")
        if self.stop < self.start:
            raise SimulationError(f"stop time {self.stop!r} s is before start time "
                                  f"{self.start!r} s")
        if self.stop > self.start and self.step > self.stop - self.start:
            raise SimulationError(f"the step {self.step!r} s is longer than the run from "
                                  f"{self.start!r} s to {self.stop!r} s")
        self.n_steps = steps_between(self.start, self.stop, self.step)
        if algorithm not in ALGORITHMS:
            raise SimulationError(f"unknown algorithm '{algorithm}', expected one of {ALGORITHMS}")
        self.algorithm = algorithm
        self.overrides = dict(overrides or {})
        self.observers = tuple(observers)
        self.manipulators = tuple(manipulators)
        self.log = log
        self.runner = runner
        self.model_descriptions = read_model_descriptions(system)
        problems = validate(system, self.model_descriptions, self.overrides)
        errors = [str(p) for p in problems if p.severity == ERROR]
        if errors:
            raise SimulationError(f"invalid system: {errors[0]}" if len(errors) == 1 else
                                  "invalid system:\n  " + "\n  ".join(errors))
        for p in problems:
            log("master", "WARNING", "validation", p.message)
        names = list(system.components)
        if order is None:
            order = default_order(system)
        elif sorted(order) != sorted(names):
            raise SimulationError(f"order {list(order)} must name each instance once: {names}")
        self.order = list(order)
        if algorithm == "gauss-seidel":
            for note in order_notes(system, self.order):
                log("master", "WARNING", "order", note)
        self.messages: dict[str, deque] = {n: deque(maxlen=_MESSAGES_KEPT) for n in names}
        """Recent FMU log messages ``(status, category, message)`` per instance."""
        self.n = 0
        """Communication steps completed; the current time is ``start + n*step``."""
        self.result: RunResult | None = None
        """Set once the run has ended (failed, or :meth:`close` called)."""
        self._slaves: list[_Slave] = []
        self._driven: set[str] = {c.target for c in system.connections}
        self._y: dict[str, np.ndarray] = {}
        self._out_index: dict[str, tuple[str, int]] = {}
        self._callbacks = self._make_callbacks()
        self._closed = False
        self._failed_during = ""
        self._step_observers: list = []
        self._step_plan: Plan | None = None
        self.extracted: ExtractedFmus | None = None
        """Set before :meth:`initialize` to take the FMUs from (and leave them in) a cache."""

    # ------------------------------------------------------------------ public API

    @property
    def time(self) -> float:
        """Current communication point ``start + n*step`` [s]."""
        return self.start + self.n * self.step

    @property
    def output_names(self) -> list[str]:
        """``instance.variable`` of every exchanged (Real, Integer, Boolean) output."""
        return list(self._out_index)

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def initialize(self) -> RunResult:
        """Instantiate, set start values, initialize and propagate; observers see n = 0."""
        if self._slaves or self._closed:
            raise SimulationError("initialize() was already called")
        self._failed_during = "during initialization"
        try:
            self._load()
        except Exception as exc:  # fmpy raises bare Exception for a missing/unloadable binary
            name = list(self.system.components)[min(len(self._slaves),
                                                     len(self.system.components) - 1)]
            reason = " ".join(str(exc).split()) or type(exc).__name__
            return self._end(RunStatus.ERROR, f"instance '{name}': cannot load the FMU "
                             f"{self.system.components[name]} ({reason})")
        t0 = self.start
        try:
            for s in self._slaves:
                s.instantiate(self._callbacks)
                s.call("fmi2SetupExperiment", 0, 0.0, t0, 1, self.stop)  # no tolerance
            self._make_plans()
            self._apply_start_values()
            for s in self._slaves:
                s.call("fmi2EnterInitializationMode")
            for _ in self._slaves:  # repeated so that chains of outputs settle
                self._propagate()
            for s in self._slaves:
                s.call("fmi2ExitInitializationMode")
                s.initialized = True
            self._propagate()
        except FmiCallError as exc:
            return self._fail(exc)
        self._failed_during = ""
        bad = self._nonfinite()
        if bad:
            return self._end(RunStatus.NONFINITE, f"non-finite value at t={t0!r}: {bad}")
        plan = self._step_plan
        if plan.tap.size:
            plan.taps[0] = self._y["Real"][plan.tap]
            plan.filled = 1
        self._deliver_steps()
        for obs in self.observers:
            if not _sees_every_step(obs):
                obs(self, 0, t0)
        return RunResult(RunStatus.OK, t0, 0)

    def step_to(self, t_end: float) -> RunResult:
        """Advance from the current time to communication point ``t_end`` [s] (on the grid).

        Returns the failure result if the run has already ended by a failure.
        """
        if self.result is not None and not self.result.ok:
            return self.result
        if not self._slaves or self._closed:
            raise SimulationError("step_to() needs an initialized, open simulation")
        target = steps_between(self.start, t_end, self.step)
        if target < self.n:
            raise SimulationError(f"t={t_end!r} lies before the current time {self.time!r}")
        t0, h = self.start, self.step
        observers = [(obs, _interval(obs)) for obs in self.observers
                     if not _sees_every_step(obs)]
        manipulators = [(m, _interval(m)) for m in self.manipulators]
        every = [k for _, k in observers + manipulators]
        n = self.n
        try:
            while n < target:
                for m, k in manipulators:
                    if n % k == 0:
                        m(self, n, t0 + n * h)
                plan = self._step_plan
                if not plan.free:
                    self._deliver_steps()
                upto = min([target, n + _STEPS_PER_CALL, n + plan.free]
                           + [n - n % k + k for k in every])
                done = self.runner(plan, t0, h, n, upto)
                n = self.n = n + done.steps
                if not done.ok:
                    self._deliver_steps()
                done.raise_failure()
                if done.nonfinite:
                    return self._end(RunStatus.NONFINITE, f"non-finite value at "
                                     f"t={t0 + (n + 1) * h!r}: {self._nonfinite()}")
                for obs, k in observers:
                    if n % k == 0:
                        obs(self, n, t0 + n * h)
        except FmiCallError as exc:
            return self._fail(exc)
        finally:
            self._deliver_steps()
        return RunResult(RunStatus.OK, self.time, self.n)

    def run(self) -> RunResult:
        """Initialize, step to ``stop`` and close; the result of the whole run."""
        try:
            if self.initialize().ok:
                self.step_to(self.stop)
        finally:
            self.close()
        return self.result

    def close(self) -> None:
        """Terminate and free every instance that may still be called; close observers."""
        if self._closed:
            return
        self._closed = True
        if self.result is None:
            self.result = RunResult(RunStatus.OK, self.time, self.n)
        for s in self._slaves:
            if s.component and s.callable and s.initialized:
                try:
                    s.call("fmi2Terminate")
                except FmiCallError as exc:
                    self.log(s.name, exc.status.name, "master", str(exc))
            if s.component and s.freeable:
                s.fn("fmi2FreeInstance")(s.component)
                s.component = None
                s.fmu.freeLibrary()
        if self.result.status is not RunStatus.FATAL:  # libraries stay loaded after Fatal
            kept = set() if self.extracted is None else set(self.extracted.dirs.values())
            for d in {s.unzipdir for s in self._slaves} - kept:
                shutil.rmtree(d, ignore_errors=True)
        for obs in self.observers:
            close = getattr(obs, "close", None)
            if close is not None:
                close()

    def reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        """A function returning the current values of ``names`` (``instance.variable``) as floats.

        Exchanged outputs come from the master's buffers (no FMI call); other variables
        are read with one batched get call per instance and type.
        """
        out = np.empty(len(names))
        from_buffer: dict[str, tuple[list[int], list[int]]] = defaultdict(lambda: ([], []))
        direct: dict[tuple[str, str], tuple[list[int], list[int]]] = defaultdict(lambda: ([], []))
        for i, name in enumerate(names):
            if name in self._out_index:
                kind, pos = self._out_index[name]
                from_buffer[kind][0].append(i)
                from_buffer[kind][1].append(pos)
            else:
                slave, var = self._variable(name)
                kind = _KIND_OF.get(var.type)
                if kind is None:
                    raise SimulationError(f"cannot read {name}: {var.type} variables are not supported")
                direct[(slave.name, kind)][0].append(i)
                direct[(slave.name, kind)][1].append(var.valueReference)
        buffered = [(np.array(i), np.array(p), self._y[k]) for k, (i, p) in from_buffer.items()]
        slaves = {s.name: s for s in self._slaves}
        calls = [(np.array(i), slaves[n], k, vrs) for (n, k), (i, vrs) in direct.items()]

        def read() -> np.ndarray:
            for idx, pos, y in buffered:
                out[idx] = y[pos]
            for idx, slave, kind, vrs in calls:
                out[idx] = slave.get_values(kind, vrs)
            return out.copy()
        return read

    def get(self, name: str) -> float:
        """Current value of one variable ``instance.variable`` (slow path)."""
        return float(self.reader([name])()[0])

    def set(self, name: str, value: Value) -> None:
        """Set ``instance.variable`` now (for manipulators); connected inputs are refused."""
        if name in self._driven:
            raise SimulationError(f"cannot set {name}: it is driven by a connection")
        slave, var = self._variable(name)
        slave.set_values(_KIND_OF.get(var.type, var.type), [var.valueReference], [value])

    def unit(self, name: str) -> str:
        """Declared unit of ``instance.variable`` ('' if none)."""
        var = self._variable(name)[1]
        return (var.unit or (var.declaredType.unit if var.declaredType else None)) or ""

    # ------------------------------------------------------------------ algorithms

    def _make_plans(self) -> None:
        """The calls of one step under the algorithm, and of one propagation."""
        check = self._y.get("Real")
        check = check if check is not None and len(check) else None
        sets = [c for s in self._slaves for c in s.calls(exchange.SET)]
        gets = [c for s in self._slaves for c in s.calls(exchange.GET)]
        if self.algorithm == "jacobi":   # inputs hold the outputs at t_n for every FMU
            calls = sets + [c for s in self._slaves for c in s.calls(exchange.STEP)] + gets
        else:                            # in order: newest outputs, step, read
            calls = [c for s in self._ordered for kind in (exchange.SET, exchange.STEP, exchange.GET)
                     for c in s.calls(kind)]
        self._step_plan = Plan(calls, check, self._tap_columns(), _TAP_ROWS)
        self._propagation = Plan(gets + sets, None)
        if self.runner is None:
            self.runner = exchange.runner()

    def _tap_columns(self) -> np.ndarray:
        """Positions in the Real output array of every step observer's variables (their
        union, in first-asked order); each observer's columns into it are kept."""
        union: dict[str, int] = {}
        self._step_observers = []
        for obs in self.observers:
            if not _sees_every_step(obs):
                continue
            names = list(obs.step_variables(self))
            for name in names:
                kind = self._out_index.get(name, (None,))[0]
                if kind != "Real":
                    raise SimulationError(f"{name} is not an exchanged Real output: "
                                          "it cannot be observed every step")
                union.setdefault(name, len(union))
            self._step_observers.append((obs, np.array([union[m] for m in names], np.intp)))
        return np.array([self._out_index[m][1] for m in union], np.intp)

    def _deliver_steps(self) -> None:
        """Hand the tapped rows (the steps up to ``n``) to the step observers."""
        plan = self._step_plan
        if plan is None or not plan.filled:
            return
        rows, plan.filled = plan.taps[:plan.filled], 0
        for obs, columns in self._step_observers:
            obs.on_steps(self, self.n - len(rows) + 1, rows[:, columns])

    def _propagate(self) -> None:
        """Every output read, then every input set from them."""
        self.runner(self._propagation, self.start, self.step, 0, 1).raise_failure()

    def _nonfinite(self) -> str:
        y = self._y.get("Real")
        if y is None or np.isfinite(y).all():
            return ""
        return ", ".join(f"{name} = {float(y[i])!r}" for name, (kind, i) in self._out_index.items()
                         if kind == "Real" and not math.isfinite(y[i]))

    def _variable(self, name: str):
        inst, _, var_name = name.partition(".")
        slave = next((s for s in self._slaves if s.name == inst), None)
        if slave is None:
            raise SimulationError(f"unknown instance in '{name}' (or not initialized)")
        var = slave.variables.get(var_name)
        if var is None:
            raise SimulationError(f"instance '{inst}' has no variable '{var_name}'")
        return slave, var

    def _load(self) -> None:
        """Extract each FMU once, load every instance and build the exchange tables."""
        unzipped: dict = {}
        for name, fmu in self.system.components.items():
            if fmu not in unzipped:
                unzipped[fmu] = (extract_for_here(fmu) if self.extracted is None
                                 else self.extracted.folder(fmu))
            self._slaves.append(_Slave(name, self.model_descriptions[name], unzipped[fmu]))
        by_name = {s.name: s for s in self._slaves}
        self._ordered = [by_name[n] for n in self.order]
        outputs: dict[str, list[tuple[_Slave, object]]] = defaultdict(list)
        for s in self._slaves:
            for var in s.md.modelVariables:
                kind = _KIND_OF.get(var.type)
                if var.causality == "output" and kind:
                    self._out_index[f"{s.name}.{var.name}"] = (kind, len(outputs[kind]))
                    outputs[kind].append((s, var))
        for kind, entries in outputs.items():
            _, dtype, getter, _ = _KINDS[kind]
            y = self._y[kind] = np.zeros(len(entries), dtype)
            for s in self._slaves:
                mine = [(self._out_index[f"{s.name}.{v.name}"][1], v) for o, v in entries if o is s]
                if mine:
                    first, n = mine[0][0], len(mine)
                    s.gets.append({"function": getter, "values": y[first:first + n],
                                   "vr": (c_uint * n)(*(v.valueReference for _, v in mine))})
        inputs: dict[tuple[str, str], list] = defaultdict(list)
        for c in self.system.connections:
            dst = by_name[c.end_element]
            var = dst.variables[c.end_connector]
            inputs[(dst.name, _KIND_OF[var.type])].append((var.valueReference, c))
        for (name, kind), items in inputs.items():
            items.sort(key=lambda item: item[0])  # by value reference: one run per vector
            s = by_name[name]
            _, dtype, _, setter = _KINDS[kind]
            n = len(items)
            arr = np.zeros(n, dtype)
            src = np.array([self._out_index[c.source][1] for _, c in items], dtype=np.intp)
            factor = np.array([c.factor for _, c in items])
            offset = np.array([c.offset for _, c in items])
            if np.all(factor == 1.0) and np.all(offset == 0.0):
                factor = offset = None
            y = self._y[kind]
            spec = {"function": setter, "vr": (c_uint * n)(*(vr for vr, _ in items))}
            if factor is None and np.array_equal(src, np.arange(src[0], src[0] + n)):
                spec["values"] = y[src[0]:src[0] + n]      # the sources themselves: no gather
            else:
                spec.update(values=arr, source=y, index=src, factor=factor, offset=offset)
            s.sets.append(spec)

    def _apply_start_values(self) -> None:
        values: dict[str, dict[str, Value]] = {n: dict(v) for n, v in self.system.parameters.items()}
        for full, value in self.overrides.items():
            inst, _, var = full.partition(".")
            values.setdefault(inst, {})[var] = value
        for s in self._slaves:
            grouped: dict[str, tuple[list, list]] = defaultdict(lambda: ([], []))
            for var_name, value in values.get(s.name, {}).items():
                var = s.variables[var_name]
                kind = _KIND_OF.get(var.type, var.type)
                grouped[kind][0].append(var.valueReference)
                grouped[kind][1].append(value)
            for kind, (vrs, vals) in grouped.items():
                s.set_values(kind, vrs, vals)

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        def on_message(name: str, label: str, category: str, text: str) -> None:
            if name in self.messages:
                self.messages[name].append((label, category, text))
            self.log(name, label, category, text)

        return fmi_callbacks(on_message)

    def _fail(self, exc: FmiCallError) -> RunResult:
        """Record an FMI failure: stop at the last good time and mark unusable instances.

        Discard: every instance may still be terminated and freed. Error: the failing
        instance is only freed. Fatal (or Pending, which this master cannot handle):
        no instance is called again.
        """
        status = {FmiStatus.DISCARD: RunStatus.DISCARD, FmiStatus.ERROR: RunStatus.ERROR}.get(
            exc.status, RunStatus.FATAL)
        for s in self._slaves:
            if status is RunStatus.FATAL or (status is RunStatus.ERROR and s.name == exc.instance):
                s.callable = False
                s.freeable = status is RunStatus.ERROR
        logged = [m for lvl, _, m in self.messages.get(exc.instance, ()) if lvl != "OK"]
        detail = f": {logged[-1]}" if logged else ""
        when = self._failed_during or f"in the step from t={self.time!r}"
        return self._end(status, f"{exc} {when}{detail}")

    def _end(self, status: RunStatus, message: str) -> RunResult:
        self.result = RunResult(status, self.time, self.n, message)
        self.log("master", "ERROR" if status is not RunStatus.DISCARD else "DISCARD", "master", message)
        return self.result
