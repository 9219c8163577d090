"""FMI 3.0 Co-Simulation instances: the FMI 3.0 side of :mod:`puma_cosim.master.fmi`.

The master runs an FMI 3.0 FMU as it runs an FMI 2.0 one (FMI 3.0.2, the sections
cited):

* ``fmi3InstantiateCoSimulation`` with ``eventModeUsed = false``, ``earlyReturnAllowed
  = false``, no required intermediate variables and no intermediate update callback
  (section 2.3.1): the FMU handles its events inside ``fmi3DoStep`` and steps to the
  communication point asked, never returning early;
* ``fmi3EnterInitializationMode(no tolerance, startTime, stopTime)`` and
  ``fmi3ExitInitializationMode``, which enters Step Mode (sections 2.3.2, 2.3.3);
* ``fmi3DoStep`` with its four outputs, which the stepping loop writes into the
  instance's :class:`StepOutputs` (section 4.2.1): ``terminateSimulation = true`` ends
  the run normally (:mod:`puma_cosim.master.requested_end`); ``eventHandlingNeeded``
  or ``earlyReturn``, which an FMU so instantiated must not signal, is a failure
  (:func:`protocol_problem`);
* ``fmi3Terminate`` and ``fmi3FreeInstance``; the state follows
  :mod:`puma_cosim.master.fmi_rules` (fmi3Error leads to Terminated, section 2.3.1).

Values go through the ``fmi3Get``/``fmi3Set`` function of each type with ``nValues``
(section 2.2.7.2), Enumerations through the Int64 ones, arrays whole
(:mod:`puma_cosim.master.arrays`). In Step Mode "calling fmi3Get{VariableType} is not
allowed after fmi3Set{VariableType} without calling fmi3DoStep in between" (section
4.2.1): the master keeps the values of the settable arrays (read once at the end of
initialization, then what it set), so that setting one element of an array between two
steps never gets the array.

What the master does not run (:func:`unsupported`) is refused before any FMU is loaded.
"""
from __future__ import annotations

import os
from ctypes import Structure, c_bool, c_double, c_uint

from puma_cosim.master.arrays import Element
from puma_cosim.master.fmi import Callbacks, Extracted, FmiStatus, Instance
from puma_cosim.master.fmi_library import fmi3IntermediateUpdateCallback, fmi3LogMessageCallback
from puma_cosim.master.fmi_rules import State


class StepOutputs(Structure):
    """The output arguments of an instance's last ``fmi3DoStep`` (section 4.2.1); the
    compiled stepping loop's ``step3_outputs`` (``cosim/master/native/exchange.c``)."""

    _fields_ = [("event_handling_needed", c_bool), ("terminate_simulation", c_bool),
                ("early_return", c_bool), ("last_successful_time", c_double)]

    def stops(self) -> bool:
        """Does the step end the stepping (any of the three flags set)?"""
        return self.event_handling_needed or self.terminate_simulation or self.early_return


def protocol_problem(outputs: StepOutputs) -> str | None:
    """What an ``fmi3DoStep`` that answered OK or Warning signalled although the master
    instantiated the FMU not to (None if nothing)."""
    if outputs.event_handling_needed:
        return ("returned eventHandlingNeeded = true, but the master instantiated it with "
                "eventModeUsed = false, under which it must not be signalled (FMI 3.0.2 "
                "section 4.2.1)")
    if outputs.early_return:
        return (f"returned earlyReturn = true (at t={outputs.last_successful_time!r}), but the "
                "master instantiated it with earlyReturnAllowed = false, under which it must "
                "not return early (FMI 3.0.2 section 2.3.1)")
    return None


STRUCTURAL_PARAMETER = (
    "a structural parameter can be changed only in Configuration or Reconfiguration Mode "
    "(FMI 3.0.2 sections 2.3.6, 2.3.7 and 2.4.7.4), which this master does not use; it keeps "
    "its start value, which sizes the arrays that depend on it")
"""Why the master does not set structural parameters (at any time)."""


def unsupported(md) -> str | None:
    """Why the master does not run the FMI 3.0 FMU of model description ``md``, or None.

    It runs Co-Simulation FMUs without Event Mode. Refused: an FMU without
    ``<CoSimulation>`` (Model Exchange or Scheduled Execution only), and one with
    clocks, for which "eventModeUsed = fmi3True is required" (section 2.3.1; "if the FMU
    has clocks, then hasEventMode must be true", section 4.4). ``hasEventMode = true``
    alone asks nothing: the master instantiates with ``eventModeUsed = false``, "to force
    the FMU to detect and handle events internally" (section 4.4).
    """
    if md.coSimulation is None:
        offers = [name for name, part in (("Model Exchange", md.modelExchange),
                                          ("Scheduled Execution", md.scheduledExecution)) if part]
        return (f"an FMI 3.0 {' and '.join(offers) or 'FMU'} FMU without Co-Simulation: "
                "this master runs Co-Simulation FMUs only")
    clocks = [v.name for v in md.modelVariables if v.type == "Clock" and v.alias is None]
    if clocks:
        return (f"an FMI 3.0 Co-Simulation FMU with clocks ({', '.join(clocks)}), which needs "
                "Event Mode (eventModeUsed = true, FMI 3.0.2 section 2.3.1): this master runs "
                "Co-Simulation without Event Mode")
    return None


class Fmi3Instance(Instance):
    """One FMI 3.0 Co-Simulation instance (the module docstring): :meth:`function`,
    :meth:`_instantiate` and :meth:`_release` to provide, as for :class:`Instance`.

    ``step_outputs``: where its ``fmi3DoStep`` writes its outputs.
    """

    FMI_VERSION = 3
    DO_STEP = "fmi3DoStep"

    def __init__(self, name: str, md):
        super().__init__(name, md)
        self.step_outputs = StepOutputs()
        self._experiment: tuple[float, float] = (0.0, 0.0)
        self._known: dict[int, list] = {}     # Step Mode: values of settable arrays
        self._arrays: set[int] = set()        # their value references
        self.log_callback = None

    def message_callback(self, callbacks: Callbacks):
        """This instance's ``fmi3LogMessageCallback`` (kept alive by the instance)."""
        labels = [s.name for s in FmiStatus]

        def log(environment, status, category, message):
            label = labels[status] if 0 <= status < len(labels) else str(status)
            callbacks.on_message(self.name, label,
                                 category.decode(errors="replace") if category else "",
                                 message.decode(errors="replace") if message else "")
        self.log_callback = fmi3LogMessageCallback(log)
        return self.log_callback

    def setup_experiment(self, start: float, stop: float) -> None:
        """Keep start and stop time [s] for fmi3EnterInitializationMode."""
        self._experiment = (start, stop)

    def enter_initialization(self) -> None:
        """fmi3EnterInitializationMode(no tolerance, startTime, stopTime)."""
        start, stop = self._experiment
        self.call("fmi3EnterInitializationMode", False, 0.0, start, True, stop)

    def exit_initialization(self) -> None:
        """fmi3ExitInitializationMode (to Step Mode); then the values of the settable
        arrays, read once."""
        self.call("fmi3ExitInitializationMode")
        settable = [v for v in self.variables.values() if isinstance(v, Element)
                    and v.alias is None and (v.causality == "input" or (
                        v.causality == "parameter" and v.variability == "tunable"))]
        self._known = {}
        self._arrays = {v.valueReference for v in settable}
        for how, (vrs, sizes, _) in self._layout(settable).items():
            self._remember(vrs, sizes, self._get_values(how, vrs, sizes))

    def end_requested(self, status: int, t_next: float) -> tuple[bool, float | None]:
        """After this instance's fmi3DoStep to ``t_next`` [s] answered ``status``: does it
        ask to end the simulation (``terminateSimulation``), and at which time [s]?

        Without early return the FMU got to the communication point ``t_next``, whatever
        ``lastSuccessfulTime`` says (section 4.2.1: it "may deviate" from it, e.g. for a
        fixed-step integrator); after fmi3Discard the outputs are undefined: no."""
        out = self.step_outputs
        if status > FmiStatus.WARNING or not out.terminate_simulation or protocol_problem(out):
            return False, None
        return True, t_next

    def _values_call(self, function: str, vrs: list, values, n: int) -> None:
        refs = (c_uint * len(vrs))(*vrs)
        if isinstance(values, tuple):        # Binary: value sizes, values
            self.call(function, refs, len(vrs), *values, n)
        else:
            self.call(function, refs, len(vrs), values, n)

    def _current_values(self, how, vrs: list, sizes: list) -> list:
        if self.state is State.INITIALIZED and all(vr in self._known for vr in vrs):
            return [value for vr in vrs for value in self._known[vr]]
        return super()._current_values(how, vrs, sizes)

    def _set_values(self, how, vrs: list, sizes: list, values: list) -> None:
        super()._set_values(how, vrs, sizes, values)
        if self.state is State.INITIALIZED:
            self._remember(vrs, sizes, values)

    def _remember(self, vrs: list, sizes: list, values: list) -> None:
        start = 0
        for vr, n in zip(vrs, sizes):
            if vr in self._arrays:
                self._known[vr] = list(values[start:start + n])
            start += n


class Fmu3Instance(Extracted, Fmi3Instance):
    """An instance of an FMI 3.0 FMU extracted to ``unzipdir``."""

    def _instantiate(self, callbacks: Callbacks):
        """fmi3InstantiateCoSimulation: invisible, logging on, no event mode, no early
        return, no intermediate update; the resource path with its trailing separator,
        NULL without a resources folder (section 2.3.1)."""
        resources = os.path.join(self.unzipdir, "resources")
        path = (resources + os.sep).encode() if os.path.isdir(resources) else None
        return self.function("fmi3InstantiateCoSimulation")(
            self.name.encode(), self.md.guid.encode(), path, False, True, False, False,
            None, 0, None, self.message_callback(callbacks), fmi3IntermediateUpdateCallback())
