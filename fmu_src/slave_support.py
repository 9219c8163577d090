"""What every puma-cosim slave shares: variables with units, and FMI call discipline.

Shipped inside each FMU next to the slave script. Only pythonfmu, the standard library,
the FMI calling rules (``cosim/master/fmi_rules.py``, vendored) and the FMU's copy of
``components.clock_kernel`` are imported here.

Variables are declared with :func:`declare`, which binds the FMI scalar
``name[k]`` (1-based) to element ``k - 1`` of a Python list attribute of the
slave, and records a unit, a description and an optional range that the
model description carries (pythonfmu writes none of these by itself).

The project's native FMI layer (``cosim/building/native``, through
``cosim/building/runtime.py``) reads and writes the declared lists of an initialized
slave itself (``slave._real_slots``) and calls ``do_step`` directly. A slave therefore
keeps its declared lists (updates them in place, never rebinds them), and its
``get_real`` may do more than read them only after a value was set through Python (the
layer calls ``get_real`` then, until the next doStep).

:class:`StepDiscipline` checks each ``fmi2DoStep`` before the model runs, by the rules
of ``fmi_rules``: the slave must be initialized and not terminated, the step size
positive and finite, and the communication point equal to the slave's own time. A
refused step (those, or a slave's own refusal: a non-finite input, a state turning
non-finite) is logged, the slave's state untouched, and ``do_step`` returns False.
The project's native layer answers it with **fmi2Error** (the slave declares
``refusal_status``): no retry of the same step can succeed, and a master that retries
a discarded step (fmpy's ``simulate_fmu``, for one) would otherwise never stop. Under
pythonfmu's own binary (Windows) it is fmi2Discard with fmi2Terminated = true, the
only refusal pythonfmu can give. The native layer checks the calling rules before a
call reaches the slave; the Python check is what pythonfmu's binary gets.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence
from xml.etree.ElementTree import Element

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

import fmi_rules   # cosim/master/fmi_rules.py, vendored next to this module
from components.clock_kernel import Clock

CAUSALITY = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
    "local": Fmi2Causality.local,
}


class UnitReal(Real):
    """A pythonfmu ``Real`` that also writes ``unit``, ``min`` and ``max``."""

    def __init__(self, name: str, unit: str, minimum: float | None = None,
                 maximum: float | None = None, **kwargs):
        super().__init__(name, **kwargs)
        self.extra = {"unit": unit}
        if minimum is not None:
            self.extra["min"] = f"{minimum:.16g}"
        if maximum is not None:
            self.extra["max"] = f"{maximum:.16g}"

    def to_xml(self) -> Element:
        node = super().to_xml()
        node.find("Real").attrib.update(self.extra)
        return node


def declare(slave: Fmi2Slave, name: str, values: list, causality: str, unit: str,
            description: str, minimum: float | None = None,
            maximum: float | None = None, on_set: Callable[[], None] | None = None) -> None:
    """Register ``name[1..n]`` bound to the list ``values`` (n = len(values)).

    Inputs are continuous, parameters fixed with an exact start value, outputs
    continuous and calculated. ``on_set`` is called after a value is set
    (e.g. to mark derived data stale).
    """
    kind = CAUSALITY[causality]
    variability = (Fmi2Variability.fixed if kind == Fmi2Causality.parameter
                   else Fmi2Variability.continuous)
    initial = Fmi2Initial.exact if kind == Fmi2Causality.parameter else None
    names = [name] if len(values) == 1 else [f"{name}[{k + 1}]" for k in range(len(values))]
    values[:] = [float(v) for v in values]   # what fmi2GetReal hands out is always a float
    slots = _slots(slave)
    for k, full in enumerate(names):
        def get(k=k):
            return values[k]

        def put(value, k=k):
            values[k] = float(value)
            if on_set is not None:
                on_set()

        var = UnitReal(
            full, unit, minimum, maximum, causality=kind, variability=variability,
            initial=initial, description=description if len(names) == 1
            else f"{description} ({k + 1})",
            getter=get, setter=None if kind == Fmi2Causality.output else put)
        slave.register_variable(var)
        slots[var.value_reference] = (values, k, kind == Fmi2Causality.input and on_set is None)


def _slots(slave: Fmi2Slave) -> dict:
    """The slave's declared Reals: value reference -> (list, index, settable), settable
    for inputs without an ``on_set`` hook (what the native layer may write itself)."""
    slots = slave.__dict__.get("_real_slots")
    if slots is None:
        slots = slave._real_slots = {}
    return slots


def declare_integer(slave: Fmi2Slave, name: str, holder: list, description: str,
                    minimum: int = 1, on_set: Callable[[], None] | None = None) -> None:
    """Register an Integer parameter bound to ``holder[0]``."""
    def put(value):
        holder[0] = int(value)
        if on_set is not None:
            on_set()

    slave.register_variable(Integer(
        name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
        initial=Fmi2Initial.exact, description=f"{description} (min {minimum})",
        getter=lambda: holder[0], setter=put))


def declare_boolean(slave: Fmi2Slave, name: str, holder: list, description: str) -> None:
    """Register a Boolean parameter bound to ``holder[0]``."""
    def put(value):
        holder[0] = bool(value)

    slave.register_variable(Boolean(
        name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
        initial=Fmi2Initial.exact, description=description,
        getter=lambda: holder[0], setter=put))


class StepDiscipline(Clock):
    """Tracks the slave's own time and lifecycle, and refuses wrong doSteps.

    The time, the flags and the usual step are those of the compiled
    ``components.clock_kernel.Clock``; a slave sets ``advance`` (its kernel connected to
    its lists) and, by :meth:`take_do_step`, hands :meth:`step` to the host as its doStep
    (no Python frame in the usual step)."""

    def __init__(self, slave: Fmi2Slave):
        super().__init__(fmi_rules.TIME_TOLERANCE)
        self.slave = slave
        slave.refusal_status = fmi_rules.ERROR    # what the native layer answers a refusal

    def take_do_step(self, checked: Callable[[float, float], bool]) -> None:
        """Be the slave's doStep: hosts call :meth:`step` (an instance attribute that
        shadows the slave's own ``do_step``, which pythonfmu's base class requires), and a
        step that is not the usual one goes to ``checked(t, h)``."""
        self.checked = checked
        self.slave.do_step = self.step

    def initialize(self, start: Callable[[], None]) -> bool:
        """fmi2ExitInitializationMode: run ``start``. A ValueError (a parameter against
        its rules) is logged and refuses the call (False: fmi2Error under the native
        layer), and every doStep is then refused for the same reason."""
        try:
            start()
        except ValueError as error:
            self.refused_start = str(error)
            self.log_error(self.refused_start)
            return False
        finally:
            self.initialized = True
        return True

    def start(self, start_time: float) -> None:
        self.time = float(start_time)

    def refuse(self, t: float, h: float) -> str | None:
        """The reason the step (t, h) must not be taken, or None (stale derived data is
        no reason: the slave's checked path derives it anew)."""
        if self.refused_start is not None:
            return f"the start values were refused: {self.refused_start}"
        if not self.initialized:
            return "fmi2DoStep called before the initialization mode was left"
        if self.terminated:
            return "fmi2DoStep called after fmi2Terminate"
        if not (math.isfinite(h) and h > 0.0):
            return f"step size h = {h!r} must be positive and finite"
        if not (t == self.time or fmi_rules.same_time(t, self.time)):
            return (f"communication point t = {t!r} differs from the FMU's own time "
                    f"{self.time!r}")
        return None

    def log_error(self, message: str) -> None:
        self.slave.log(message, Fmi2Status.error)

    def state(self) -> dict:
        return {"time": self.time, "initialized": self.initialized,
                "terminated": self.terminated, "refused_start": self.refused_start}

    def restore(self, state: dict) -> None:
        self.time = state["time"]
        self.initialized = state["initialized"]
        self.terminated = state["terminated"]
        self.refused_start = state.get("refused_start")


def save_lists(owner: object, names: Sequence[str]) -> dict:
    """Copies of the list attributes ``names`` of ``owner`` (JSON-able)."""
    return {name: list(getattr(owner, name)) for name in names}


def load_lists(owner: object, saved: dict) -> None:
    """Write saved lists back in place, so bound variables stay bound."""
    for name, values in saved.items():
        getattr(owner, name)[:] = values
