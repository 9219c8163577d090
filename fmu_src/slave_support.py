"""What every puma-cosim slave shares: variables with units, and FMI call discipline.

Shipped inside each FMU next to the slave script. Only pythonfmu and the
standard library are imported here.

Variables are declared with :func:`declare`, which binds the FMI scalar
``name[k]`` (1-based) to element ``k - 1`` of a Python list attribute of the
slave, and records a unit, a description and an optional range that the
model description carries (pythonfmu writes none of these by itself).

The native shim (``cosim/native/fmu_shim.c``) serves fmi2GetReal, fmi2SetReal
of inputs and fmi2DoStep of an initialized slave without pythonfmu: it reads
and writes the declared lists itself and calls ``do_step`` directly (see
:func:`shim_interface`). A slave therefore keeps its declared lists (updates
them in place, never rebinds them), and its ``get_real`` may do more than read
them only after a value was set through pythonfmu (the shim takes pythonfmu's
path then, until the next doStep).

:class:`StepDiscipline` checks each ``fmi2DoStep`` before the model runs: the
slave must be initialized and not terminated, the step size positive and
finite, and the communication point equal to the slave's own time. A refused
step is logged and answered with fmi2Discard (pythonfmu can return nothing
in between fmi2OK, fmi2Discard and fmi2Fatal); the slave's state is untouched.
"""

from __future__ import annotations

import math
import threading
import weakref
from typing import Callable, Sequence
from xml.etree.ElementTree import Element

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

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
        slots[var.value_reference] = (values, k, kind != Fmi2Causality.output and on_set is None,
                                      kind == Fmi2Causality.input and on_set is None)


# --- batched Real access ------------------------------------------------------------------
# pythonfmu's Fmi2Slave.get_real / set_real loop over the value references and call one
# closure per variable. The slaves use these two instead (``get_real = fast_get_real``):
# every Real declared with :func:`declare` lives at a slot (list, index), and for each
# pattern of value references asked for, a straight-line function reading or writing
# those slots is generated once and reused. Any value reference outside the tables (or
# a setter with an ``on_set`` hook, or an output) takes pythonfmu's own path, so errors
# and hooks behave exactly as before.
_PATTERNS_KEPT = 64


def _slots(slave: Fmi2Slave) -> dict:
    slots = slave.__dict__.get("_real_slots")
    if slots is None:
        slots = slave._real_slots = {}
        slave._real_getters = {}
        slave._real_setters = {}
        _constructed.slave = weakref.ref(slave)
    return slots


# --- the native shim's view of a slave ----------------------------------------------------
_constructed = threading.local()   # the slave whose variables were declared last, per thread
                                   # (a weak reference: an unclaimed slave is not kept alive)


def shim_interface(instance_name: str):
    """What the native shim needs to serve the slave constructed last in this thread.

    Called by the shim right after pythonfmu instantiated (or reset) the slave
    ``instance_name``, in the same thread. Returns None unless that slave was
    constructed since the last call, else
    ``(do_step, log_queue, drain_log, slots)``: the bound ``do_step``, pythonfmu's
    list of pending log messages, a function emptying it into
    ``[(status, category, message)]``, and one ``(vr, list, index, settable)``
    per Real, ``settable`` for inputs without an ``on_set`` hook.
    """
    ref = getattr(_constructed, "slave", None)
    _constructed.slave = None
    slave = ref() if ref is not None else None
    if slave is None or slave.instance_name != instance_name:
        return None
    queue = slave.log_queue

    def drain_log() -> list[tuple[int, str, str]]:
        messages = [(int(m.status), m.category or "", str(m.msg)) for m in queue]
        del queue[:len(messages)]
        return messages

    slots = tuple((vr, values, k, settable_input)
                  for vr, (values, k, _, settable_input) in slave._real_slots.items())
    return slave.do_step, queue, drain_log, slots


def _runs(slots: dict, vrs: tuple) -> list[tuple[int, int, int, int]] | None:
    """``vrs`` as runs (list number, first index, position in vrs, length), or None."""
    lists: list = []
    runs: list[list[int]] = []
    for pos, vr in enumerate(vrs):
        slot = slots.get(vr)
        if slot is None:
            return None
        values, k = slot[0], slot[1]
        ident = next((j for j, held in enumerate(lists) if held is values), None)
        if ident is None:
            ident = len(lists)
            lists.append(values)
        last = runs[-1] if runs else None
        if last and last[0] == ident and last[1] + last[3] == k and last[2] + last[3] == pos:
            last[3] += 1
        else:
            runs.append([ident, k, pos, 1])
    return lists, [tuple(r) for r in runs]


def _compile(slots: dict, vrs: tuple, setter: bool):
    found = _runs(slots, vrs)
    if found is None or (setter and not all(slots[vr][2] for vr in vrs)):
        return None
    lists, runs = found
    env = {f"L{j}": values for j, values in enumerate(lists)}
    if setter:
        body = "\n".join(f"    L{j}[{k}:{k + n}] = map(float, v[{p}:{p + n}])" if n > 1
                         else f"    L{j}[{k}] = float(v[{p}])" for j, k, p, n in runs)
        code = f"def access(v):\n{body}\n"
    else:
        items = ", ".join(f"*L{j}[{k}:{k + n}]" if n > 1 else f"L{j}[{k}]"
                          for j, k, p, n in runs)
        code = f"def access():\n    return [{items}]\n"
    exec(code, env)
    return env["access"]


def fast_get_real(slave: Fmi2Slave, vrs) -> list:
    """fmi2GetReal: the values of ``vrs``, as pythonfmu's ``get_real`` gives them."""
    key = tuple(vrs)
    getters = slave._real_getters
    access = getters.get(key)
    if access is None:
        access = _compile(slave._real_slots, key, setter=False)
        if access is None:
            return Fmi2Slave.get_real(slave, vrs)
        if len(getters) < _PATTERNS_KEPT:
            getters[key] = access
    return access()


def fast_set_real(slave: Fmi2Slave, vrs, values) -> None:
    """fmi2SetReal: as pythonfmu's ``set_real``."""
    key = tuple(vrs)
    if len(values) != len(key):
        return Fmi2Slave.set_real(slave, vrs, values)
    setters = slave._real_setters
    access = setters.get(key)
    if access is None:
        access = _compile(slave._real_slots, key, setter=True)
        if access is None:
            return Fmi2Slave.set_real(slave, vrs, values)
        if len(setters) < _PATTERNS_KEPT:
            setters[key] = access
    access(values)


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


def first_non_finite(names: Sequence[str], values: Sequence[float]) -> str | None:
    """The name of the first value that is NaN or infinite, else None."""
    for name, value in zip(names, values):
        if not math.isfinite(value):
            return name
    return None


class StepDiscipline:
    """Tracks the slave's own time and lifecycle, and refuses wrong doSteps."""

    def __init__(self, slave: Fmi2Slave):
        self.slave = slave
        self.time = 0.0
        self.initialized = False
        self.terminated = False

    def start(self, start_time: float) -> None:
        self.time = float(start_time)

    def refuse(self, t: float, h: float) -> str | None:
        """The reason the step (t, h) must not be taken, or None."""
        if not self.initialized:
            return "fmi2DoStep called before the initialization mode was left"
        if self.terminated:
            return "fmi2DoStep called after fmi2Terminate"
        if not (math.isfinite(h) and h > 0.0):
            return f"step size h = {h!r} must be positive and finite"
        if not math.isfinite(t) or abs(t - self.time) > 1e-9 * max(1.0, abs(self.time)):
            return (f"communication point t = {t!r} differs from the FMU's own time "
                    f"{self.time!r}")
        return None

    def log_error(self, message: str) -> None:
        self.slave.log(message, Fmi2Status.error)

    def state(self) -> dict:
        return {"time": self.time, "initialized": self.initialized,
                "terminated": self.terminated}

    def restore(self, state: dict) -> None:
        self.time = state["time"]
        self.initialized = state["initialized"]
        self.terminated = state["terminated"]


def save_lists(owner: object, names: Sequence[str]) -> dict:
    """Copies of the list attributes ``names`` of ``owner`` (JSON-able)."""
    return {name: list(getattr(owner, name)) for name in names}


def load_lists(owner: object, saved: dict) -> None:
    """Write saved lists back in place, so bound variables stay bound."""
    for name, values in saved.items():
        getattr(owner, name)[:] = values
