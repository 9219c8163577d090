"""The Python half of the project's FMI layer: what the native shim calls in a slave.

``install_shim`` ships this file in each FMU as ``resources/pumacosim_runtime_<digest>.py``
(stdlib only: it runs in the FMU's interpreter, wherever that is). The shim
(``cosim/building/native``) enforces the FMI calling rules, keeps the FMU's time and its
states, and calls into one :class:`Slave` per instance: the explicit link between the C
layer and the Python slave. It replaces pythonfmu's C++ layer on Linux; the Python slave
API is pythonfmu's (``Fmi2Slave``: ``do_step``, ``get_real`` ... ``_get_fmu_state``, the
log queue), so any pythonfmu slave runs on it.

One fast path: a slave built on the project's ``slave_support`` declares each Real in a
list (``slave._real_slots``: value reference -> (list, index, settable)); the shim reads
and writes those lists itself in the initialized state (``Slave.slots``) and calls every
other method here.
"""
from __future__ import annotations

import inspect
import os
import sys


def _purge_other_extractions(resources: str, module: str) -> None:
    """Forget the modules of another extraction of this FMU.

    pythonfmu imports the slave module named in ``resources/slavemodule.txt`` after
    putting this instance's ``resources`` first on ``sys.path``; the module cache is the
    process's. When the same FMU is extracted twice (fmpy's ``simulate_fmu`` extracts to
    a new temporary folder each time and deletes it afterwards), the second instance
    would get the first extraction's modules, whose files may be gone. So every module
    loaded from another extraction's ``resources`` folder is dropped: the new instance
    imports its own copy; instances of the other extraction keep the objects they hold.
    """
    old = getattr(sys.modules.get(module), "__file__", None)
    if not isinstance(old, str):
        return
    old = os.path.dirname(os.path.realpath(old))
    if old == os.path.realpath(resources):
        return
    for name, mod in list(sys.modules.items()):
        try:
            path = getattr(mod, "__file__", None)
        except Exception:      # a module whose attribute access fails: not ours
            continue
        if isinstance(path, str) and os.path.realpath(path).startswith(old + os.sep):
            del sys.modules[name]


def slave_class(module):
    """The ``Fmi2Slave`` subclass defined in ``module``."""
    from pythonfmu import Fmi2Slave

    found = [cls for cls in vars(module).values() if inspect.isclass(cls)
             and issubclass(cls, Fmi2Slave) and cls is not Fmi2Slave
             and cls.__module__ == module.__name__]
    if len(found) != 1:
        raise TypeError(f"{module.__name__} defines {len(found)} Fmi2Slave classes, "
                        "not exactly one")
    return found[0]


DISCARD = 2     # fmi2Discard


class Slave:
    """One instance's Python slave, as the shim sees it.

    Every FMI call the shim does not serve itself is one method here; an exception
    becomes fmi2Fatal in the shim, with its text.
    """

    def __init__(self, resources: str, instance_name: str, visible: bool):
        if resources not in sys.path[:1]:
            sys.path.insert(0, resources)
        with open(os.path.join(resources, "slavemodule.txt")) as f:
            module_name = f.readline().strip()
        _purge_other_extractions(resources, module_name)
        module = __import__(module_name)
        self.slave = slave_class(module)(instance_name=instance_name, resources=resources,
                                         visible=visible)
        self.do_step = self.slave.do_step
        self.log_queue = self.slave.log_queue
        self.refusal = int(getattr(self.slave, "refusal_status", DISCARD))
        """The fmi2Status of a doStep the slave refused (``do_step`` returned False):
        fmi2Discard as pythonfmu answers, unless the slave declares another
        (``refusal_status``; the project's slaves: fmi2Error, see slave_support)."""
        slots = getattr(self.slave, "_real_slots", {})
        self.slots = tuple((vr, values, k, settable)
                           for vr, (values, k, settable) in slots.items())
        """(value reference, list, index, settable) of every Real the shim may serve;
        settable: an input without an on_set hook."""

    def drain_log(self) -> list[tuple[int, str, str]]:
        """The pending log messages as (status, category, text), the queue emptied."""
        queue = self.log_queue
        messages = [(int(m.status), m.category or "", str(m.msg)) for m in queue]
        del queue[:len(messages)]
        return messages

    def setup_experiment(self, start: float, stop: float | None, tolerance: float | None):
        """fmi2SetupExperiment: ``start`` [s], ``stop`` and ``tolerance`` or None."""
        self.slave.setup_experiment(start, stop, tolerance)

    def enter_initialization_mode(self):
        """fmi2EnterInitializationMode."""
        self.slave.enter_initialization_mode()

    def exit_initialization_mode(self):
        """fmi2ExitInitializationMode; False: the slave refused its start values."""
        return self.slave.exit_initialization_mode()

    def terminate(self):
        """fmi2Terminate."""
        self.slave.terminate()

    def get_real(self, vrs: list[int]) -> list[float]:
        """fmi2GetReal of ``vrs`` (those the layer does not read from the lists)."""
        return [float(x) for x in self.slave.get_real(vrs)]

    def get_integer(self, vrs: list[int]) -> list[int]:
        """fmi2GetInteger of ``vrs``."""
        return [int(x) for x in self.slave.get_integer(vrs)]

    def get_boolean(self, vrs: list[int]) -> list[int]:
        """fmi2GetBoolean of ``vrs``, as 0 and 1."""
        return [int(bool(x)) for x in self.slave.get_boolean(vrs)]

    def get_string(self, vrs: list[int]) -> list[bytes]:
        """fmi2GetString of ``vrs``, UTF-8 bytes (the layer keeps them alive)."""
        return [str(x).encode() for x in self.slave.get_string(vrs)]

    def set_real(self, vrs: list[int], values: list[float]):
        """fmi2SetReal (those the layer does not write to the lists)."""
        self.slave.set_real(vrs, values)

    def set_integer(self, vrs: list[int], values: list[int]):
        """fmi2SetInteger."""
        self.slave.set_integer(vrs, values)

    def set_boolean(self, vrs: list[int], values: list[int]):
        """fmi2SetBoolean (0 or 1 from C)."""
        self.slave.set_boolean(vrs, [bool(v) for v in values])

    def set_string(self, vrs: list[int], values: list[bytes]):
        """fmi2SetString (UTF-8 bytes from C)."""
        self.slave.set_string(vrs, [v.decode() for v in values])

    def get_state(self):
        """fmi2GetFMUstate: the slave's state object."""
        return self.slave._get_fmu_state()

    def set_state(self, state):
        """fmi2SetFMUstate."""
        self.slave._set_fmu_state(state)

    def state_to_bytes(self, state) -> bytes:
        """fmi2SerializeFMUstate: the slave class's bytes of ``state``."""
        return type(self.slave)._fmu_state_to_bytes(state)

    def state_from_bytes(self, data: bytes):
        """fmi2DeSerializeFMUstate: a state from the slave class's bytes."""
        return type(self.slave)._fmu_state_from_bytes(data)
