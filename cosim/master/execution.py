"""Fixed-step FMI 2.0 co-simulation: the lifecycle of a run, its hooks and failure policy.

Semantics (see ``docs/master.md``): communication points are ``t_n = t0 + n*h``, computed,
never accumulated. ``doStep(t_n, h)`` of an FMU reads the inputs it holds and yields its
outputs at ``t_{n+1}``. Under Jacobi every input holds, during the step from ``t_n``, the
connected output at ``t_n``; under Gauss-Seidel it holds the newest value, i.e. the output
at ``t_{n+1}`` when its source steps earlier in the order, else at ``t_n``
(``puma_cosim.master.algorithms``).

One step, in roles (as libcosim's ``execution::step``)::

    manipulators (write)  ->  the algorithm's step plan  ->  observers (read)

:class:`Simulation` keeps the lifecycle (load, instantiate, initialize, step, close),
the hooks (``puma_cosim.master.hooks``), the failure policy (:meth:`Simulation._fail`) and
stop requests; the algorithm's plan of FMI calls is repeated by the compiled stepping
loop (``puma_cosim.master.stepping``) between hook calls.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from puma_cosim.errors import CosimError
from puma_cosim.master import hooks, stepping
from puma_cosim.master.algorithms import ALGORITHMS, algorithm as make_algorithm, propagation_calls
from puma_cosim.master.fmi import (KIND_OF, Backend, FmiCallError, FmiStatus, FmuFiles, Instance,
                                   LogCallback, fmi_callbacks, print_log)
from puma_cosim.master.fmi_rules import TIME_TOLERANCE, State, same_time
from puma_cosim.master.ordering import default_order, order_notes
from puma_cosim.master.stepping import Plan
from puma_cosim.master.system import System, Value
from puma_cosim.master.validate import ERROR, enumeration_items, read_model_descriptions, validate
from puma_cosim.master.wiring import Wiring

_MESSAGES_KEPT = 50
_STEPS_PER_CALL = 256   # steps per native call at most: signals are seen between calls
_TAP_ROWS = 2048        # steps the step observers get at once (at most)


class SimulationError(CosimError):
    """The system or the run settings are unusable (raised before any FMU is stepped)."""


class RunStatus(StrEnum):
    """How a run (or initialization) ended."""

    OK = "ok"
    ENDED = "ended"          # an FMU asked to end the simulation (fmi2Terminated)
    STOPPED = "stopped"
    DISCARD = "discard"
    ERROR = "error"
    FATAL = "fatal"
    NONFINITE = "nonfinite"


@dataclass(frozen=True)
class RunResult:
    """Outcome of :meth:`Simulation.run` (or of a partial advance).

    Attributes
    ----------
    status : how it ended (``stopped``: by :meth:`Simulation.request_stop`; ``ended``:
        an FMU asked to end the simulation)
    time : last communication point with consistent results [s]
    steps : communication steps completed since ``start``
    message : empty when OK; otherwise names instance, variable or call, and time
    ended_by : the instance that ended the simulation (status ``ended``)
    """

    status: RunStatus
    time: float
    steps: int
    message: str = ""
    ended_by: str | None = None

    @property
    def ok(self) -> bool:
        """True when the run reached its target, or ended normally at an FMU's request."""
        return self.status in (RunStatus.OK, RunStatus.ENDED)


def _fmu_defaults(mds, attribute: str) -> dict[str, float | None]:
    """``{instance: DefaultExperiment.<attribute>}`` of each model description."""
    found = {}
    for name, md in mds.items():
        value = getattr(md.defaultExperiment, attribute, None) if md.defaultExperiment else None
        found[name] = float(value) if value not in (None, "") else None
    return found


def steps_between(t_from: float, t_to: float, step: float) -> int:
    """Number of steps of ``step`` from ``t_from`` to ``t_to``; SimulationError unless integral.

    Integral means within :data:`fmi_rules.TIME_TOLERANCE` relative of an integer.
    """
    x = (t_to - t_from) / step
    n = round(x)
    if not math.isfinite(x) or abs(x - n) > TIME_TOLERANCE * max(1.0, abs(x)):
        raise SimulationError(f"{t_to - t_from!r} s is not a whole number of {step!r} s steps")
    return n


def _times(system: System, start, stop, step, mds, log) -> tuple[float, float, float, int]:
    """(start, stop, step, steps) of a run: from the arguments, else the system's default
    experiment, else the FMUs' own (``DefaultExperiment`` of each model description:
    the smallest stepSize, a stopTime they all agree on), said in the log."""
    de = system.default_experiment
    start = float(de.start if start is None else start)
    step = de.step if step is None else step
    stop = de.stop if stop is None else stop
    if step is None:
        sizes = _fmu_defaults(mds, "stepSize")
        if not sizes or None in sizes.values():
            raise SimulationError(
                "no communication step: none given, none in the system's default experiment "
                "and not every FMU's DefaultExperiment has a stepSize ("
                + ", ".join(f"{n}: {v if v is not None else 'none'}" for n, v in sizes.items())
                + ")")
        step = min(sizes.values())
        log("master", "INFO", "experiment", f"communication step {step!r} s: the smallest "
            "DefaultExperiment stepSize of the FMUs (" + ", ".join(
                f"{n}: {v!r}" for n, v in sizes.items()) + ")")
    if not step > 0:
        raise SimulationError(f"communication step must be > 0, got {step!r}")
    if stop is None:
        stops = _fmu_defaults(mds, "stopTime")
        if not stops or None in stops.values() or len(set(stops.values())) > 1:
            raise SimulationError("no stop time: none given, none in the system's default "
                                  "experiment, and the FMUs' DefaultExperiment stopTime "
                                  "do not give one")
        stop = next(iter(stops.values()))
        log("master", "INFO", "experiment", f"stop time {stop!r} s: the FMUs' "
            "DefaultExperiment stopTime")
    step, stop = float(step), float(stop)
    if not all(map(math.isfinite, (step, stop, start))):
        raise SimulationError(f"start {start!r} s, stop {stop!r} s and step "
                              f"{step!r} s must be finite")
    if stop < start:
        raise SimulationError(f"stop time {stop!r} s is before start time {start!r} s")
    if stop > start and step > stop - start:
        raise SimulationError(f"the step {step!r} s is longer than the run from "
                              f"{start!r} s to {stop!r} s")
    return start, stop, step, steps_between(start, stop, step)


class Simulation:
    """A fixed-step co-simulation of an FMI 2.0 system.

    Parameters
    ----------
    system : the system (instances, connections, start values)
    step : communication step h [s]; None takes ``system.default_experiment.step``
    stop : stop time [s]; None takes ``system.default_experiment.stop``
    start : start time t0 [s]; None takes ``system.default_experiment.start``
    algorithm : ``"jacobi"`` or ``"gauss-seidel"``
    order : Gauss-Seidel stepping order (all instance names); default
        :func:`puma_cosim.master.ordering.default_order`
    overrides : start values ``{"instance.variable": value}`` applied after the SSP bindings
    observers : :class:`~puma_cosim.master.hooks.Observer` or
        :class:`~puma_cosim.master.hooks.StepObserver` objects, or functions ``f(sim, n, t)``;
        more may be added to :attr:`observers` before :meth:`initialize`
    manipulators : :class:`~puma_cosim.master.hooks.Manipulator` objects or functions
    log : FMU log callback, see :data:`puma_cosim.master.fmi.LogCallback`
    runner : how a step's plan is repeated, :func:`stepping.run_native` (default, where a
        C compiler is available) or :func:`stepping.run_python`; the samples are the same
    backend : where model descriptions and instances come from; default the FMU files
        (:class:`puma_cosim.master.fmi.FmuFiles`)

    Raises
    ------
    SimulationError
        the system has validation errors (all listed), or step/stop/order are unusable.
    FmuFileError
        an FMU file is missing or unreadable.
    """

    def __init__(self, system: System, step: float | None = None, stop: float | None = None,
                 start: float | None = None, algorithm: str = "jacobi",
                 order: Sequence[str] | None = None, overrides: Mapping[str, Value] | None = None,
                 observers: Iterable = (), manipulators: Iterable = (),
                 log: LogCallback = print_log, runner=None, backend: Backend | None = None):
        self.system = system
        self.backend = backend or FmuFiles()
        self.model_descriptions = read_model_descriptions(system, self.backend)
        self.start, self.stop, self.step, self.n_steps = _times(
            system, start, stop, step, self.model_descriptions, log)
        if algorithm not in ALGORITHMS:
            raise SimulationError(f"unknown algorithm '{algorithm}', expected one of {ALGORITHMS}")
        self.algorithm = algorithm
        self.overrides = dict(overrides or {})
        self.observers = tuple(observers)
        self.manipulators = tuple(manipulators)
        self.log = log
        self.runner = runner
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
        """Set once the run has ended (failed, stopped, or :meth:`close` called)."""
        self.instances: list[Instance] = []
        self.wiring: Wiring | None = None
        self._callbacks = fmi_callbacks(self._on_message)
        self._closed = False
        self._failed_during = ""
        self._stop_requested = ""
        self._observers: list[hooks.Observer] = []
        self._step_observers: list[tuple[hooks.StepObserver, np.ndarray]] = []
        self._step_plan: Plan | None = None
        self._propagation: Plan | None = None

    # ------------------------------------------------------------------ public API

    @property
    def time(self) -> float:
        """Current communication point ``start + n*step`` [s]."""
        return self.start + self.n * self.step

    @property
    def output_names(self) -> list[str]:
        """``instance.variable`` of every exchanged (Real, Integer, Boolean) output."""
        return [] if self.wiring is None else self.wiring.output_names

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def initialize(self) -> RunResult:
        """Instantiate, set start values, initialize and propagate; observers see n = 0."""
        if self.instances or self._closed:
            raise SimulationError("initialize() was already called")
        self._failed_during = "during initialization"
        try:
            self._load()
        except Exception as exc:  # fmpy raises bare Exception for a missing/unloadable binary
            names = list(self.system.components)
            name = names[min(len(self.instances), len(names) - 1)]
            reason = " ".join(str(exc).split()) or type(exc).__name__
            return self._end(RunStatus.ERROR, f"instance '{name}': cannot load the FMU "
                             f"{self.system.components[name]} ({reason})")
        t0 = self.start
        try:
            for inst in self.instances:
                inst.instantiate(self._callbacks)
                inst.call("fmi2SetupExperiment", 0, 0.0, t0, 1, self.stop)  # no tolerance
            self.wiring = Wiring(self.instances, self.system.connections)
            self._make_plans()
            self._apply_start_values()
            for inst in self.instances:
                inst.call("fmi2EnterInitializationMode")
            for _ in self.instances:  # repeated so that chains of outputs settle
                self._propagate()
            for inst in self.instances:
                inst.call("fmi2ExitInitializationMode")
            self._propagate()
        except FmiCallError as exc:
            return self._fail(exc)
        self._failed_during = ""
        bad = self.wiring.nonfinite()
        if bad:
            return self._end(RunStatus.NONFINITE, f"non-finite value at t={t0!r}: {bad}")
        plan = self._step_plan
        if plan.tap.size:
            plan.taps[0] = self.wiring.arrays["Real"][plan.tap]
            plan.filled = 1
        self._deliver_steps()
        for obs in self._observers:
            obs.observe(self, 0, t0)
        return RunResult(RunStatus.OK, t0, 0)

    def step_to(self, t_end: float) -> RunResult:
        """Advance from the current time to communication point ``t_end`` [s] (on the grid).

        Returns the result of a run that has already ended (failed, stopped, or ended by
        an FMU); stops early, with status ``stopped``, at the first hook call after
        :meth:`request_stop`, and with status ``ended`` where an FMU asks to end the
        simulation (:meth:`_end_requested`).
        """
        if self.result is not None and self.result.status is not RunStatus.OK:
            return self.result
        if not self.instances or self._closed:
            raise SimulationError("step_to() needs an initialized, open simulation")
        target = steps_between(self.start, t_end, self.step)
        if target < self.n:
            raise SimulationError(f"t={t_end!r} lies before the current time {self.time!r}")
        t0, h = self.start, self.step
        observers = [(obs, hooks.interval(obs)) for obs in self._observers]
        manipulators = [(m, hooks.interval(m)) for m in self.manipulators]
        every = [k for _, k in observers + manipulators]
        n, plan = self.n, self._step_plan
        try:
            while n < target:
                if self._stop_requested:
                    return self._end(RunStatus.STOPPED, self._stop_requested)
                for m, k in manipulators:
                    if n % k == 0:
                        m.manipulate(self, n, t0 + n * h)
                if not plan.free:
                    self._deliver_steps()
                upto = min([target, n + _STEPS_PER_CALL, n + plan.free]
                           + [n - n % k + k for k in every])
                done = self.runner(plan, t0, h, n, upto)
                n = self.n = n + done.steps
                if not done.ok:
                    self._after_failed_step(done)
                    ended = self._end_requested(done, observers)
                    if ended is not None:
                        return ended
                    self._deliver_steps()
                done.raise_failure()
                if done.nonfinite:
                    return self._end(RunStatus.NONFINITE, f"non-finite value at "
                                     f"t={t0 + (n + 1) * h!r}: {self.wiring.nonfinite()}")
                for obs, k in observers:
                    if n % k == 0:
                        obs.observe(self, n, t0 + n * h)
        except FmiCallError as exc:
            return self._fail(exc)
        finally:
            self._deliver_steps()
        if self._stop_requested and n < self.n_steps:
            return self._end(RunStatus.STOPPED, self._stop_requested)
        return RunResult(RunStatus.OK, self.time, self.n)

    def request_stop(self, reason: str = "stop requested") -> None:
        """Stop at the next hook call, after the results of the current step are handed
        to the observers (safe to call from a signal handler or an observer)."""
        self._stop_requested = reason or "stop requested"

    def run(self) -> RunResult:
        """Initialize, step to ``stop`` and close; the result of the whole run."""
        try:
            if self.initialize().ok:
                self.step_to(self.stop)
        finally:
            self.close()
        return self.result

    def close(self) -> None:
        """Terminate and free every instance that may still be called; close the hooks."""
        if self._closed:
            return
        self._closed = True
        if self.result is None:
            self.result = RunResult(RunStatus.OK, self.time, self.n)
        for inst in self.instances:
            if inst.state is State.INITIALIZED and inst.may("fmi2Terminate"):
                try:
                    inst.call("fmi2Terminate")
                except FmiCallError as exc:
                    self.log(inst.name, exc.status.name, "master", str(exc))
            inst.free()
        # after fmi2Fatal the libraries stay loaded, and so their folders
        self.backend.close(keep_files=self.result.status is RunStatus.FATAL)
        if self.instances:                       # the hooks were sorted by _load
            closing = [*self._observers, *(obs for obs, _ in self._step_observers)]
        else:
            closing = [hooks.observer(h) for h in self.observers]
        for obs in closing:
            obs.close()

    def reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        """A function returning the current values of ``names`` (``instance.variable``) as floats.

        Exchanged outputs come from the master's arrays (no FMI call); other variables
        are read with one batched get call per instance and type.
        """
        out = np.empty(len(names))
        from_arrays: dict[str, tuple[list[int], list[int]]] = {}
        direct: dict[tuple[str, str], tuple[list[int], list[int]]] = {}
        for i, name in enumerate(names):
            if name in self.wiring.position:
                kind, pos = self.wiring.position[name]
                idx, where = from_arrays.setdefault(kind, ([], []))
            else:
                inst, var = self._variable(name)
                kind = KIND_OF.get(var.type)
                if kind is None:
                    raise SimulationError(f"cannot read {name}: {var.type} variables are not supported")
                idx, where = direct.setdefault((inst.name, kind), ([], []))
                pos = var.valueReference
            idx.append(i)
            where.append(pos)
        arrays = [(np.array(i), np.array(p), self.wiring.arrays[k])
                  for k, (i, p) in from_arrays.items()]
        by_name = {inst.name: inst for inst in self.instances}
        calls = [(np.array(i), by_name[n], k, vrs) for (n, k), (i, vrs) in direct.items()]

        def read() -> np.ndarray:
            for idx, pos, y in arrays:
                out[idx] = y[pos]
            for idx, inst, kind, vrs in calls:
                out[idx] = inst.get_values(kind, vrs)
            return out.copy()
        return read

    def get(self, name: str) -> float:
        """Current value of one variable ``instance.variable`` (slow path)."""
        return float(self.reader([name])()[0])

    def set(self, name: str, value: Value) -> None:
        """Set ``instance.variable`` now (for manipulators); connected inputs are refused."""
        if name in self.wiring.driven:
            raise SimulationError(f"cannot set {name}: it is driven by a connection")
        inst, var = self._variable(name)
        inst.set_values(KIND_OF.get(var.type, var.type), [var.valueReference], [value])

    def unit(self, name: str) -> str:
        """Declared unit of ``instance.variable`` ('' if none)."""
        var = self._variable(name)[1]
        return (var.unit or (var.declaredType.unit if var.declaredType else None)) or ""

    # ------------------------------------------------------------------ the parts

    def _load(self) -> None:
        """An instance of each component from the backend, and the hooks."""
        for name, fmu in self.system.components.items():
            self.instances.append(self.backend.instance(name, fmu, self.model_descriptions[name]))
        self._observers = []
        for hook in self.observers:
            hook = hooks.observer(hook)
            if isinstance(hook, hooks.StepObserver):
                self._step_observers.append((hook, None))
            else:
                self._observers.append(hook)
        self.manipulators = tuple(hooks.manipulator(m) for m in self.manipulators)

    def _make_plans(self) -> None:
        """The calls of one step under the algorithm, and of one propagation."""
        check = self.wiring.arrays.get("Real")
        check = check if check is not None and len(check) else None
        calls = make_algorithm(self.algorithm, self.order).step_calls(self.wiring, self.instances)
        self._step_plan = Plan(calls, check, self._tap_columns(), _TAP_ROWS)
        self._propagation = Plan(propagation_calls(self.wiring, self.instances), None)
        if self.runner is None:
            self.runner = stepping.runner()

    def _tap_columns(self) -> np.ndarray:
        """Positions in the Real output array of every step observer's variables (their
        union, in first-asked order); each observer's columns into it are kept."""
        union: dict[str, int] = {}
        observers = [obs for obs, _ in self._step_observers]
        self._step_observers = []
        for obs in observers:
            names = list(obs.step_variables(self))
            for name in names:
                if self.wiring.position.get(name, (None,))[0] != "Real":
                    raise SimulationError(f"{name} is not an exchanged Real output: "
                                          "it cannot be observed every step")
                union.setdefault(name, len(union))
            self._step_observers.append((obs, np.array([union[m] for m in names], np.intp)))
        return np.array([self.wiring.position[m][1] for m in union], np.intp)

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
        done = self.runner(self._propagation, self.start, self.step, 0, 1)
        if not done.ok:
            self._after_failed_step(done)
        done.raise_failure()

    def _after_failed_step(self, done) -> None:
        """The instance whose call failed in the stepping loop follows its state."""
        if done.failed is not None:
            self._instance(done.failed.instance).answered(done.failed.function, done.status)

    def _instance(self, name: str) -> Instance:
        return next(i for i in self.instances if i.name == name)

    def _end_requested(self, done, observers) -> RunResult | None:
        """The run's end if the failed call of ``done`` is an FMU asking to end it.

        FMI 2.0.5 section 4.2.3: a doStep that answers fmi2Discard with
        ``fmi2Terminated`` = true ends the simulation at ``fmi2LastSuccessfulTime``. If
        that is the step's end t_{n+1}, the step counts: its other calls are made (the
        other FMUs step, every output is read), and t_{n+1} is the run's last
        communication point; otherwise (the FMU stopped inside the step) the results end
        at t_n, where the other FMUs have values too. Either way every observer sees the
        last point, whatever its interval, and the status is ``ended``.
        """
        call = done.failed
        if call is None or call.kind != stepping.STEP or done.status != FmiStatus.DISCARD:
            return None
        wants, last = self._instance(call.instance).end_requested()
        if not wants:
            return None
        t_n, t_next = self.time, self.start + (self.n + 1) * self.step
        enders = [call.instance]

        def also_ending(other, status) -> bool:
            if other.kind != stepping.STEP or status != FmiStatus.DISCARD:
                return False
            inst = self._instance(other.instance)
            inst.answered(other.function, status)
            w, t = inst.end_requested()
            if w and t is not None and same_time(t_next, t):
                enders.append(other.instance)
                return True
            return False

        whole = last is not None and same_time(t_next, last)
        if whole:
            rest = stepping.finish_step(self._step_plan, call, t_n, self.step, also_ending)
            if rest.failed is not None:
                self._after_failed_step(rest)
                self._deliver_steps()
                return self._fail(FmiCallError(rest.failed.instance, rest.failed.function,
                                               rest.status))
            if rest.nonfinite:
                self._deliver_steps()
                return self._end(RunStatus.NONFINITE, f"non-finite value at t={t_next!r}: "
                                 f"{self.wiring.nonfinite()}")
            self.n += 1
        self._deliver_steps()
        for obs, k in observers:       # t_n was observed already where on the interval
            if whole or self.n % k:
                obs.observe(self, self.n, self.time)
        who = " and ".join(f"'{name}'" for name in enders)
        if whole:
            how = f"at t={self.time!r} (fmi2Terminated after the step from t={t_n!r})"
        elif last is not None and same_time(t_n, last):
            how = f"at t={t_n!r} (fmi2Terminated, the step from t={t_n!r} not made)"
        else:
            at = "" if last is None else f" at t={last!r}"
            how = (f"{at} inside the step from t={t_n!r} (fmi2Terminated); results end at "
                   f"t={t_n!r}").lstrip()
        message = f"instance {who} ended the simulation {how}"
        message += self._last_words(enders[0])
        self.result = RunResult(RunStatus.ENDED, self.time, self.n, message, enders[0])
        self.log("master", "OK", "master", message)
        return self.result

    def _variable(self, name: str):
        inst_name, _, var_name = name.partition(".")
        inst = next((i for i in self.instances if i.name == inst_name), None)
        if inst is None:
            raise SimulationError(f"unknown instance in '{name}' (or not initialized)")
        var = inst.variables.get(var_name)
        if var is None:
            raise SimulationError(f"instance '{inst_name}' has no variable '{var_name}'")
        return inst, var

    def _apply_start_values(self) -> None:
        values: dict[str, dict[str, Value]] = {n: dict(v) for n, v in self.system.parameters.items()}
        for full, value in self.overrides.items():
            inst, _, var = full.partition(".")
            values.setdefault(inst, {})[var] = value
        for inst in self.instances:
            grouped: dict[str, tuple[list, list]] = {}
            for var_name, value in values.get(inst.name, {}).items():
                var = inst.variables[var_name]
                if var.type == "Enumeration" and isinstance(value, str):
                    value = enumeration_items(var)[value]      # an item name (SSP 1.0)
                vrs, vals = grouped.setdefault(KIND_OF.get(var.type, var.type), ([], []))
                vrs.append(var.valueReference)
                vals.append(value)
            for kind, (vrs, vals) in grouped.items():
                inst.set_values(kind, vrs, vals)

    def _on_message(self, name: str, label: str, category: str, text: str) -> None:
        if name in self.messages:
            self.messages[name].append((label, category, text))
        self.log(name, label, category, text)

    def _fail(self, exc: FmiCallError) -> RunResult:
        """Record an FMI failure: stop at the last good time.

        Discard: every instance may still be terminated and freed. Error: the failing
        instance is only freed (its state says so). Fatal (or Pending, which this master
        cannot serve): the computations of every instance are corrupted (FMI 2.0.5
        section 2.1.3): no instance is called again.
        """
        status = {FmiStatus.DISCARD: RunStatus.DISCARD, FmiStatus.ERROR: RunStatus.ERROR}.get(
            exc.status, RunStatus.FATAL)
        if status is RunStatus.FATAL:
            for inst in self.instances:
                inst.state = State.FATAL if inst.state is not None else None
        when = self._failed_during or f"in the step from t={self.time!r}"
        return self._end(status, f"{exc} {when}{self._last_words(exc.instance)}")

    def _last_words(self, name: str) -> str:
        """``": <message>"``: the instance's last logged message worse than OK, if any."""
        logged = [m for lvl, _, m in self.messages.get(name, ()) if lvl != "OK"]
        return f": {logged[-1]}" if logged else ""

    def _end(self, status: RunStatus, message: str) -> RunResult:
        self.result = RunResult(status, self.time, self.n, message)
        if status is not RunStatus.STOPPED:
            self.log("master", "ERROR" if status is not RunStatus.DISCARD else "DISCARD",
                     "master", message)
        return self.result
