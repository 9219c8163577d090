"""Fixed-step co-simulation of FMI 2.0 and 3.0 FMUs: the construction and the lifecycle
of a run.

Semantics (see ``docs/master.md``): communication points are ``t_n = t0 + n*h``, computed,
never accumulated. ``doStep(t_n, h)`` of an FMU reads the inputs it holds and yields its
outputs at ``t_{n+1}``. Under Jacobi every input holds, during the step from ``t_n``, the
connected output at ``t_n``; under Gauss-Seidel it holds the newest value, i.e. the output
at ``t_{n+1}`` when its source steps earlier in the order, else at ``t_n``
(``puma_cosim.master.algorithms``).

One step, in roles (as libcosim's ``execution::step``)::

    manipulators (write)  ->  the algorithm's step plan  ->  observers (read)

:class:`Simulation` keeps the lifecycle (load, instantiate, initialize, step, close),
calls the hooks (``puma_cosim.master.hooks``) and serves stop requests; the algorithm's
plan of FMI calls is repeated by the compiled stepping loop
(``puma_cosim.master.stepping``) between hook calls. The parts it uses, one module each:
the run's times (``run_times``) and result (``run_result``), access to variables by
name (``variables``), the failure policy (``failure_policy``) and an FMU's request to
end the simulation (``requested_end``).
"""
from __future__ import annotations

from collections import deque
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from puma_cosim.errors import one_line
from puma_cosim.master import arrays, failure_policy, hooks, stepping, variables
from puma_cosim.master.algorithms import ALGORITHMS, algorithm as make_algorithm, propagation_calls
from puma_cosim.master.fmi import (Backend, Callbacks, FmiCallError, FmuFiles, Instance,
                                   LogCallback, log_message)
from puma_cosim.master.ordering import default_order, order_notes
from puma_cosim.master.requested_end import end_request
from puma_cosim.master.run_result import RunResult, RunStatus, SimulationError
from puma_cosim.master.run_times import run_times, steps_between
from puma_cosim.master.stepping import Plan
from puma_cosim.master.system import System, Value
from puma_cosim.master.validate import ERROR, read_model_descriptions, validate
from puma_cosim.master.wiring import Wiring

_MESSAGES_KEPT = 50
_STEPS_PER_CALL = 256   # steps per native call at most: stop requests are seen between calls
_TAP_ROWS = 2048        # steps the step observers get at once (at most)


class Simulation:
    """A fixed-step co-simulation of a system of FMI 2.0 and 3.0 Co-Simulation FMUs.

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
        (``x`` for every element of a vector ``x[1..n]``: :func:`variables.vector_shorthand`)
    observers : :class:`~puma_cosim.master.hooks.Observer` or
        :class:`~puma_cosim.master.hooks.StepObserver` objects, or functions ``f(sim, n, t)``;
        more may be added to :attr:`observers` before :meth:`initialize`
    manipulators : :class:`~puma_cosim.master.hooks.Manipulator` objects or functions
    log : FMU log callback, see :data:`puma_cosim.master.fmi.LogCallback`; default
        :func:`puma_cosim.master.fmi.log_message` (the ``logging`` module)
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
                 log: LogCallback = log_message, runner=None, backend: Backend | None = None):
        self.system = system
        self.backend = backend or FmuFiles()
        self.model_descriptions = read_model_descriptions(system, self.backend)
        self.start, self.stop, self.step, self.n_steps = run_times(
            system, start, stop, step, self.model_descriptions, log)
        if algorithm not in ALGORITHMS:
            raise SimulationError(f"unknown algorithm '{algorithm}', expected one of {ALGORITHMS}")
        self.algorithm = algorithm
        self.overrides = variables.vector_shorthand(dict(overrides or {}),
                                                    self.model_descriptions)
        self.observers = tuple(observers)
        self.manipulators = tuple(manipulators)
        self.log = log
        self.runner = runner
        problems = validate(system, self.model_descriptions, self.overrides)
        errors = [one_line(p.message) for p in problems if p.severity == ERROR]
        if errors:
            raise SimulationError(f"invalid system: {errors[0]}" if len(errors) == 1 else
                                  "invalid system:\n  " + "\n  ".join(errors))
        for p in problems:
            log("master", "WARNING", "validation", p.message)
        named = {name: {v.name: v for v in md.modelVariables}
                 for name, md in self.model_descriptions.items()}
        self.connections = arrays.canonical_connections(
            arrays.element_connections(system.connections, named)[0], named)
        """The system's connections, a whole-array one as one per element, an alias by
        its variable's name."""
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
        self._callbacks = Callbacks(self._on_message)
        self._closed = False
        self._failed_during = ""
        self._stop_requested = ""
        self._stop_every = 1
        self._observers: list[hooks.Observer] = []
        self._step_observers: list[tuple[hooks.StepObserver, np.ndarray]] = []
        self._step_plan: Plan | None = None
        self._propagation: Plan | None = None
        self._settling: Plan | None = None

    # ------------------------------------------------------------------ public API

    @property
    def time(self) -> float:
        """Current communication point ``start + n*step`` [s]."""
        return self.start + self.n * self.step

    @property
    def output_names(self) -> list[str]:
        """``instance.variable`` of every exchanged output (numbers, Booleans,
        Enumerations; an FMI 3.0 array as its elements ``y[1]``, ...)."""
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
        self._take_hooks()                   # a hook that is none: TypeError, no FMU loaded
        try:
            self._load()
        except Exception as exc:  # a binary missing, unloadable, lacking a function, ...
            names = list(self.system.components)
            name = names[min(len(self.instances), len(names) - 1)]
            reason = " ".join(str(exc).split()) or type(exc).__name__
            return self._end(RunStatus.ERROR, f"instance '{name}': cannot load the FMU "
                             f"{self.system.components[name]} ({reason})")
        t0 = self.start
        try:
            for inst in self.instances:
                inst.instantiate(self._callbacks)
                inst.setup_experiment(t0, self.stop)
            self.wiring = Wiring(self.instances, self.connections)
            self._make_plans()
            variables.apply_start_values(self.instances, self.system.parameters, self.overrides)
            for inst in self.instances:
                inst.enter_initialization()
            for _ in self.instances:  # repeated so that chains of outputs settle
                self._propagate(self._propagation)
            for inst in self.instances:
                inst.exit_initialization()
            self._propagate(self._settling)
        except FmiCallError as exc:
            return self._fail(exc)
        self._failed_during = ""
        bad = self.wiring.nonfinite()
        if bad:
            return self._end(RunStatus.NONFINITE, failure_policy.nonfinite(t0, bad))
        plan = self._step_plan
        plan.taps.append(plan.check)             # the step observers' row of n = 0
        self._deliver_steps()
        for obs in self._observers:
            obs.observe(self, 0, t0)
        return RunResult(RunStatus.OK, t0, 0)

    def step_to(self, t_end: float) -> RunResult:
        """Advance from the current time to communication point ``t_end`` [s] (on the grid).

        Returns the result of a run that has already ended (failed, stopped, or ended by
        an FMU); stops early, with status ``stopped``, at the first hook call or the end
        of the first block of steps (at most 256) after :meth:`request_stop` (or at the
        next multiple of the steps it names), and with
        status ``ended`` where an FMU asks to end the simulation
        (:mod:`puma_cosim.master.requested_end`).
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
        taps = plan.taps
        try:
            while n < target:
                if self._stop_requested and n % self._stop_every == 0:
                    return self._end(RunStatus.STOPPED, self._stop_requested)
                for m, k in manipulators:
                    if n % k == 0:
                        m.manipulate(self, n, t0 + n * h)
                if not taps.free:
                    self._deliver_steps()
                bounds = [target, n + _STEPS_PER_CALL, n + taps.free] + [n - n % k + k
                                                                         for k in every]
                if self._stop_requested:                 # on to the next multiple, then stop
                    bounds.append(n - n % self._stop_every + self._stop_every)
                upto = min(bounds)
                done = self.runner(plan, t0, h, n, upto)
                n = self.n = n + done.steps
                if not done.ok:
                    failure_policy.follow_failed_call(done, self._instance)
                    ended = self._end_requested(done, observers)
                    if ended is not None:
                        return ended
                    self._deliver_steps()
                done.raise_failure()
                if done.nonfinite:
                    return self._end(RunStatus.NONFINITE, failure_policy.nonfinite(
                        t0 + (n + 1) * h, self.wiring.nonfinite()))
                due = [obs for obs, k in observers if n % k == 0]
                if due:
                    self._deliver_steps()            # the step observers are at n too
                    for obs in due:
                        obs.observe(self, n, t0 + n * h)
        except FmiCallError as exc:
            return self._fail(exc)
        finally:
            self._deliver_steps()
        if self._stop_requested and n < self.n_steps:
            return self._end(RunStatus.STOPPED, self._stop_requested)
        return RunResult(RunStatus.OK, self.time, self.n)

    def request_stop(self, reason: str = "stop requested", every: int = 1) -> None:
        """Stop at the next hook call or the end of the current block of steps, after the
        results of the steps made are handed to the observers; with ``every`` > 1, at the
        next communication point n that is a multiple of ``every`` steps (a recorder's
        next row, say). Safe to call from a signal handler, even one that runs inside an
        FMU's call, or from an observer; a later request replaces ``every``."""
        self._stop_every = max(1, int(every))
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
            try:
                inst.terminate()
            except FmiCallError as exc:
                self.log(inst.name, exc.status.name, "master", str(exc))
            inst.free()
        # after fmi2Fatal the libraries stay loaded, and so their folders
        self.backend.close(keep_files=self.result.status is RunStatus.FATAL)
        roles = [h for h in self.observers if isinstance(h, (hooks.Observer, hooks.StepObserver))]
        for obs in sorted(roles, key=lambda h: isinstance(h, hooks.StepObserver)):
            obs.close()                          # (a plain function has nothing to close)

    def every_step(self, names: Sequence[str]) -> bool:
        """Whether step observers can be given ``names`` (``instance.variable``): exchanged
        Real outputs (Float64 in FMI 3.0), which the compiled loop keeps every step."""
        position = {} if self.wiring is None else self.wiring.position
        return all(position.get(name, (None,))[0] == "Float64" for name in names)

    def reader(self, names: Sequence[str]) -> Callable[[], np.ndarray]:
        """A function returning the current values of ``names`` (``instance.variable``) as floats.

        Exchanged outputs come from the master's arrays (no FMI call); other variables
        are read with one batched get call per instance and type.
        """
        return variables.reader(self.instances, self.wiring, names)

    def get(self, name: str) -> float:
        """Current value of one variable ``instance.variable`` (slow path)."""
        return float(self.reader([name])()[0])

    def set(self, name: str, value: Value) -> None:
        """Set ``instance.variable`` now (for manipulators); connected inputs are refused."""
        variables.set_value(self.instances, self.wiring, name, value)

    def unit(self, name: str) -> str:
        """Declared unit of ``instance.variable`` ('' if none)."""
        return variables.unit(self.instances, name)

    # ------------------------------------------------------------------ the parts

    def _load(self) -> None:
        """An instance of each component from the backend."""
        for name, fmu in self.system.components.items():
            self.instances.append(self.backend.instance(name, fmu, self.model_descriptions[name]))

    def _take_hooks(self) -> None:
        """The observers and manipulators by role (TypeError for one that is neither)."""
        sorted_hooks = [hooks.observer(hook) for hook in self.observers]
        self.manipulators = tuple(hooks.manipulator(m) for m in self.manipulators)
        self._observers = [h for h in sorted_hooks if isinstance(h, hooks.Observer)]
        self._step_observers = [(h, None) for h in sorted_hooks
                                if isinstance(h, hooks.StepObserver)]

    def _make_plans(self) -> None:
        """The calls of one step under the algorithm, of one propagation, and of the one
        after initialization: outputs read, the inputs of FMI 2.0 instances set (an FMI
        3.0 instance's are set just before its first doStep: in Step Mode, a get after a
        set needs a doStep between, FMI 3.0.2 section 4.2.1)."""
        check = self.wiring.arrays.get("Float64")
        check = check if check is not None and len(check) else None
        calls = make_algorithm(self.algorithm, self.order).step_calls(self.wiring, self.instances)
        self._step_plan = Plan(calls, check, self._tap_columns(), _TAP_ROWS,
                               self.wiring.arrays.get("Float32"))
        self._propagation = Plan(propagation_calls(self.wiring, self.instances), None)
        self._settling = Plan(propagation_calls(
            self.wiring, self.instances, [i for i in self.instances if i.FMI_VERSION == 2]), None)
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
                if not self.every_step([name]):
                    raise SimulationError(f"{name} is not an exchanged Real output (Float64 "
                                          "in FMI 3.0): it cannot be observed every step")
                union.setdefault(name, len(union))
            self._step_observers.append((obs, np.array([union[m] for m in names], np.intp)))
        return np.array([self.wiring.position[m][1] for m in union], np.intp)

    def _deliver_steps(self) -> None:
        """Hand the tapped rows (the steps up to ``n``) to the step observers."""
        if self._step_plan is None:
            return
        rows = self._step_plan.taps.drain()
        if not len(rows):
            return
        for obs, columns in self._step_observers:
            obs.on_steps(self, self.n - len(rows) + 1, rows[:, columns])

    def _propagate(self, plan: Plan) -> None:
        """A propagation ``plan``: outputs read, then inputs set from them."""
        done = self.runner(plan, self.start, self.step, 0, 1)
        if not done.ok:
            failure_policy.follow_failed_call(done, self._instance)
        done.raise_failure()

    def _instance(self, name: str) -> Instance:
        return next(i for i in self.instances if i.name == name)

    def _end_requested(self, done, observers) -> RunResult | None:
        """The run's end if the failed call of ``done`` is an FMU asking to end it
        (:mod:`puma_cosim.master.requested_end`): the step is finished where the FMU got
        to its end, and every observer sees the last point, whatever its interval."""
        request = end_request(done, self._instance, self.time,
                              self.start + (self.n + 1) * self.step)
        if request is None:
            return None
        if request.whole:
            rest = stepping.finish_step(self._step_plan, done.failed, request.t_n, self.step,
                                        request.also_ending(self._instance))
            if rest.failed is not None:
                failure_policy.follow_failed_call(rest, self._instance)
                self._deliver_steps()
                return self._fail(FmiCallError(rest.failed.instance, rest.failed.function,
                                               rest.status))
            if rest.nonfinite:
                self._deliver_steps()
                return self._end(RunStatus.NONFINITE, failure_policy.nonfinite(
                    request.t_next, self.wiring.nonfinite()))
            self.n += 1
        self._deliver_steps()
        for obs, k in observers:       # t_n was observed already where on the interval
            if request.whole or self.n % k:
                obs.observe(self, self.n, self.time)
        first = request.enders[0]
        message = request.message() + failure_policy.last_words(self.messages, first)
        self.result = RunResult(RunStatus.ENDED, self.time, self.n, message, first)
        self.log("master", "OK", "master", message)
        return self.result

    def _on_message(self, name: str, label: str, category: str, text: str) -> None:
        if name in self.messages:
            self.messages[name].append((label, category, text))
        self.log(name, label, category, text)

    def _fail(self, exc: FmiCallError) -> RunResult:
        """Record an FMI failure (:mod:`puma_cosim.master.failure_policy`): stop at the
        last good time."""
        status = failure_policy.status_after(exc, self.instances)
        when = self._failed_during or f"in the step from t={self.time!r}"
        return self._end(status, f"{exc} {when}"
                         f"{failure_policy.last_words(self.messages, exc.instance)}")

    def _end(self, status: RunStatus, message: str) -> RunResult:
        self.result = RunResult(status, self.time, self.n, message)
        label = failure_policy.reported_as(status)
        if label is not None:
            self.log("master", label, "master", message)
        return self.result
