"""In-memory FMUs for the master's tests (as libcosim's ``tests/mock_slave.hpp``).

A :class:`FakeModel` is a few variables and a ``step``; :class:`FakeBackend` gives the
master instances of such models. Their FMI functions are ctypes callbacks, so the
compiled stepping loop calls them exactly as it calls a real binary, and nothing is
built. Each instance notes every call that reaches it in ``calls``.

Models (the same as the pythonfmu FMUs in tests/tiny_fmus, whose runs the integration
tests compare):

* ``Counter``: ``y = n**2`` after its n-th doStep, ``n``, and the (t, h) of that step;
* ``Affine``: ``y = k*u + c`` of the input held during the step (k = c = 1);
* ``Holder``: ``j = i`` and ``y = u`` (an Integer and a Real path);
* ``Faulty``: ``y = u``, answering Discard, Error or Fatal, or giving NaN, from the first
  step at or after ``discard_at``, ``error_at``, ``fatal_at``, ``nan_at``;
* ``Inverter``: ``nb = not b`` (Booleans) and ``e_out = e`` (an Enumeration, items 1, 2)
  of the inputs held during the step;
* ``Ender``: ``y = u + 1``; the first step from t >= ``end_at`` answers Discard with
  fmi2Terminated = true and fmi2LastSuccessfulTime = t + ``end_fraction`` * h (1: the
  whole step was made, y updated; less: it stopped inside the step, y kept).

Every model answers fmi2GetBooleanStatus(fmi2Terminated) and
fmi2GetRealStatus(fmi2LastSuccessfulTime) from ``terminated`` and ``time``.

FMI 3.0 models (:class:`FakeModel3`, instances :class:`FakeInstance3` behind the raw
FMI 3.0 functions, with ``nValues`` and fmi3DoStep's four outputs). They answer fmi3Error
to a get after a set in Step Mode without a doStep between (FMI 3.0.2 section 4.2.1), so
the tests see the master keep that rule:

* ``Counter3``, ``Affine3``: ``Counter`` and ``Affine`` as FMI 3.0 Float64 and Int32;
* ``Ender3``: ``y = u + 1``; the first step from t >= ``end_at`` sets terminateSimulation
  (and answers fmi3OK, the step made);
* ``Flagger3``: ``y = u``; from the first step at or after ``flag_at`` it sets
  eventHandlingNeeded (``flag`` 1) or earlyReturn (``flag`` 2), from ``discard_at`` it
  answers fmi3Discard, from ``error_at`` fmi3Error;
* ``Vector3``: Float64 arrays ``u`` (3) in and ``y = 2 u`` out, a tunable parameter array
  ``k`` (3) added, ``y = 2 u + k``;
* ``Typed3``: an output and an input of each of Float32, Int8, UInt16, Int64, Boolean and
  an Enumeration (items 1, 2), each output the value its input held in the step.
"""
from __future__ import annotations

import itertools
import math
from ctypes import (CFUNCTYPE, POINTER, c_bool, c_char_p, c_double, c_float, c_int, c_int8,
                    c_int64, c_size_t, c_uint, c_uint16, c_void_p)
from pathlib import Path

from puma_cosim.master.fmi import Instance
from puma_cosim.master.model_description import (DefaultExperiment, Dimension, Interface, Item,
                                                 ModelDescription, ModelVariable, SimpleType)
from puma_cosim.master.fmi3 import Fmi3Instance

OK, WARNING, DISCARD, ERROR, FATAL = range(5)

_LIFECYCLE = CFUNCTYPE(c_int, c_void_p)
_SIGNATURES = {
    "fmi2SetupExperiment": CFUNCTYPE(c_int, c_void_p, c_int, c_double, c_double, c_int,
                                     c_double),
    "fmi2EnterInitializationMode": _LIFECYCLE, "fmi2ExitInitializationMode": _LIFECYCLE,
    "fmi2Terminate": _LIFECYCLE, "fmi2Reset": _LIFECYCLE,
    "fmi2FreeInstance": CFUNCTYPE(None, c_void_p),
    "fmi2DoStep": CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int),
    "fmi2GetReal": CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)),
    "fmi2SetReal": CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)),
    **{f"fmi2{op}{t}": CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int))
       for op in ("Get", "Set") for t in ("Integer", "Boolean")},
    "fmi2SetString": CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(c_char_p)),
    "fmi2GetBooleanStatus": CFUNCTYPE(c_int, c_void_p, c_int, POINTER(c_int)),
    "fmi2GetRealStatus": CFUNCTYPE(c_int, c_void_p, c_int, POINTER(c_double)),
}
TERMINATED, LAST_SUCCESSFUL_TIME = 3, 2


class FakeModel:
    """A model: ``VARIABLES`` = (name, type, causality, start) rows; :meth:`step` changes
    ``self.v`` (name -> value) and answers an fmi2Status."""

    VARIABLES: tuple = ()
    EXPERIMENT: dict = {}       # the model description's DefaultExperiment, if any

    def __init__(self):
        self.v = {name: start for name, _, _, start in self.VARIABLES}
        self.time = 0.0
        self.terminated = False

    def step(self, t: float, h: float) -> int:
        return OK


class Counter(FakeModel):
    VARIABLES = (("y", "Real", "output", 0.0), ("n", "Integer", "output", 0),
                 ("t_seen", "Real", "output", -1.0), ("h_seen", "Real", "output", -1.0))

    def step(self, t, h):
        self.v["n"] += 1
        self.v.update(y=float(self.v["n"] ** 2), t_seen=t, h_seen=h)
        return OK


class Affine(FakeModel):
    VARIABLES = (("u", "Real", "input", 0.0), ("y", "Real", "output", 0.0),
                 ("k", "Real", "parameter", 1.0), ("c", "Real", "parameter", 1.0))

    def step(self, t, h):
        self.v["y"] = self.v["k"] * self.v["u"] + self.v["c"]
        return OK


class Holder(FakeModel):
    VARIABLES = (("i", "Integer", "input", 0), ("j", "Integer", "output", 0),
                 ("u", "Real", "input", 0.0), ("y", "Real", "output", 0.0))

    def step(self, t, h):
        self.v.update(j=self.v["i"], y=self.v["u"])
        return OK


class Faulty(FakeModel):
    VARIABLES = (("u", "Real", "input", 0.0), ("y", "Real", "output", 0.0),
                 *((f"{what}_at", "Real", "parameter", 1e300)
                   for what in ("discard", "error", "fatal", "nan")))

    def step(self, t, h):
        for status, name in ((DISCARD, "discard_at"), (ERROR, "error_at"), (FATAL, "fatal_at")):
            if t >= self.v[name]:
                return status
        self.v["y"] = math.nan if t >= self.v["nan_at"] else self.v["u"]
        return OK


class Ender(FakeModel):
    VARIABLES = (("u", "Real", "input", 0.0), ("y", "Real", "output", 0.0),
                 ("end_at", "Real", "parameter", 1e300), ("end_fraction", "Real", "parameter", 1.0))

    def step(self, t, h):
        if t >= self.v["end_at"]:
            self.terminated = True
            self.time = t + self.v["end_fraction"] * h
            if self.v["end_fraction"] == 1.0:
                self.v["y"] = self.v["u"] + 1.0
            return DISCARD
        self.v["y"] = self.v["u"] + 1.0
        self.time = t + h
        return OK


class Inverter(FakeModel):
    VARIABLES = (("b", "Boolean", "input", False), ("nb", "Boolean", "output", False),
                 ("e", "Enumeration", "input", 1), ("e_out", "Enumeration", "output", 1))

    def step(self, t, h):
        self.v.update(nb=not self.v["b"], e_out=self.v["e"])
        return OK


class FakeModel3(FakeModel):
    """An FMI 3.0 model: ``VARIABLES`` rows with FMI 3.0 types, a list as start value
    makes an array; :meth:`step` may set ``flags`` (event, terminate, early)."""

    FMI_VERSION = 3

    def __init__(self):
        super().__init__()
        self.v = {name: list(start) if isinstance(start, list) else start
                  for name, _, _, start in self.VARIABLES}
        self.flags = {"event": False, "terminate": False, "early": False}


class Counter3(FakeModel3):
    VARIABLES = (("y", "Float64", "output", 0.0), ("n", "Int32", "output", 0))

    def step(self, t, h):
        self.v["n"] += 1
        self.v["y"] = float(self.v["n"] ** 2)
        return OK


class Affine3(FakeModel3):
    VARIABLES = (("u", "Float64", "input", 0.0), ("y", "Float64", "output", 0.0),
                 ("k", "Float64", "parameter", 1.0), ("c", "Float64", "parameter", 1.0))

    def step(self, t, h):
        self.v["y"] = self.v["k"] * self.v["u"] + self.v["c"]
        return OK


class Ender3(FakeModel3):
    VARIABLES = (("u", "Float64", "input", 0.0), ("y", "Float64", "output", 0.0),
                 ("end_at", "Float64", "parameter", 1e300))

    def step(self, t, h):
        self.v["y"] = self.v["u"] + 1.0
        self.flags["terminate"] = t >= self.v["end_at"]
        return OK


class Flagger3(FakeModel3):
    VARIABLES = (("u", "Float64", "input", 0.0), ("y", "Float64", "output", 0.0),
                 ("flag_at", "Float64", "parameter", 1e300), ("flag", "Int32", "parameter", 1),
                 ("discard_at", "Float64", "parameter", 1e300),
                 ("error_at", "Float64", "parameter", 1e300))

    def step(self, t, h):
        if t >= self.v["discard_at"]:
            return DISCARD
        if t >= self.v["error_at"]:
            return ERROR
        self.v["y"] = self.v["u"]
        if t >= self.v["flag_at"]:
            self.flags["event" if self.v["flag"] == 1 else "early"] = True
        return OK


class Vector3(FakeModel3):
    VARIABLES = (("u", "Float64", "input", [0.0, 0.0, 0.0]),
                 ("y", "Float64", "output", [0.0, 0.0, 0.0]),
                 ("k", "Float64", "parameter", [0.0, 0.0, 0.0]))

    def step(self, t, h):
        self.v["y"] = [2 * u + k for u, k in zip(self.v["u"], self.v["k"])]
        return OK


class Typed3(FakeModel3):
    TYPES = ("Float32", "Int8", "UInt16", "Int64", "Boolean", "Enumeration")
    VARIABLES = tuple(row for t in TYPES for row in (
        (f"{t}_in", t, "input", False if t == "Boolean" else 1 if t == "Enumeration" else 0),
        (f"{t}_out", t, "output", False if t == "Boolean" else 1 if t == "Enumeration" else 0)))

    def step(self, t, h):
        for name in self.TYPES:
            self.v[f"{name}_out"] = self.v[f"{name}_in"]
        return OK


MODELS = {cls.__name__: cls for cls in (Counter, Affine, Holder, Faulty, Ender, Inverter, Counter3,
                                        Affine3, Ender3, Flagger3, Vector3, Typed3)}

_OPTIONS = SimpleType(name="Options", type="Enumeration",
                      items=[Item(name="one", value="1"), Item(name="two", value="2")])


def model_description(cls: type[FakeModel]) -> ModelDescription:
    version = getattr(cls, "FMI_VERSION", 2)
    md = ModelDescription(fmiVersion=f"{version}.0", modelName=cls.__name__,
                          guid="{fake}", coSimulation=Interface(modelIdentifier=cls.__name__))
    if cls.EXPERIMENT:
        md.defaultExperiment = DefaultExperiment(**cls.EXPERIMENT)
    for vr, (name, kind, causality, start) in enumerate(cls.VARIABLES):
        array = isinstance(start, list)
        text = " ".join(map(str, start)) if array else str(start).lower() \
            if isinstance(start, bool) else str(start)
        md.modelVariables.append(ModelVariable(
            name=name, valueReference=vr, type=kind, causality=causality,
            variability="tunable" if causality == "parameter" else
            "discrete" if kind == "Integer" or version == 3 and kind not in (
                "Float64", "Float32") else "continuous",
            initial="exact" if causality in ("parameter", "input") and version == 3 else
            "exact" if causality == "parameter" else None,
            start=None if causality == "output" else text,
            declaredType=_OPTIONS if kind == "Enumeration" else None,
            dimensions=[Dimension(start=len(start), valueReference=None)] if array else [],
            shape=(len(start),) if array else ()))
    return md


_HANDLES = itertools.count(1)


class FakeInstance(Instance):
    """An instance of a :class:`FakeModel`; ``calls`` lists (function, args) received."""

    def __init__(self, name: str, model: FakeModel, md):
        super().__init__(name, md)
        self.model = model
        self.calls: list[tuple] = []
        self.names = [v.name for v in md.modelVariables]
        self._functions = {fn: _SIGNATURES[fn](getattr(self, "_" + fn[4:]))
                           for fn in _SIGNATURES if hasattr(self, "_" + fn[4:])}

    def function(self, name: str):
        return self._functions[name]

    def _instantiate(self, callbacks):
        self.calls.append(("fmi2Instantiate",))
        return next(_HANDLES)

    # the FMI functions, called through ctypes
    def _note(self, fn, *args):
        self.calls.append((fn, *args))
        return OK

    def _SetupExperiment(self, c, tol_defined, tol, t0, stop_defined, stop):
        return self._note("fmi2SetupExperiment", t0, stop)

    def _EnterInitializationMode(self, c):
        return self._note("fmi2EnterInitializationMode")

    def _ExitInitializationMode(self, c):
        return self._note("fmi2ExitInitializationMode")

    def _Terminate(self, c):
        return self._note("fmi2Terminate")

    def _Reset(self, c):
        return self._note("fmi2Reset")

    def _FreeInstance(self, c):
        self._note("fmi2FreeInstance")

    def _DoStep(self, c, t, h, no_set_prior):
        self.calls.append(("fmi2DoStep", t, h))
        return self.model.step(t, h)

    def _values(self, vr, n):
        return [self.names[vr[k]] for k in range(n)]

    def _get(self, fn, vr, n, out, cast):
        self.calls.append((fn,))
        for k, name in enumerate(self._values(vr, n)):
            out[k] = cast(self.model.v[name])
        return OK

    def _set(self, fn, vr, n, values, cast):
        self.calls.append((fn,))
        for k, name in enumerate(self._values(vr, n)):
            self.model.v[name] = cast(values[k])
        return OK

    def _GetReal(self, c, vr, n, out):
        return self._get("fmi2GetReal", vr, n, out, float)

    def _SetReal(self, c, vr, n, values):
        return self._set("fmi2SetReal", vr, n, values, float)

    def _GetInteger(self, c, vr, n, out):
        return self._get("fmi2GetInteger", vr, n, out, int)

    def _SetInteger(self, c, vr, n, values):
        return self._set("fmi2SetInteger", vr, n, values, int)

    def _GetBoolean(self, c, vr, n, out):
        return self._get("fmi2GetBoolean", vr, n, out, int)

    def _SetBoolean(self, c, vr, n, values):
        return self._set("fmi2SetBoolean", vr, n, values, bool)

    def _SetString(self, c, vr, n, values):
        return self._set("fmi2SetString", vr, n, values, lambda b: b.decode())

    def _GetBooleanStatus(self, c, kind, out):
        self.calls.append(("fmi2GetBooleanStatus", kind))
        if kind != TERMINATED:
            return DISCARD
        out[0] = int(self.model.terminated)
        return OK

    def _GetRealStatus(self, c, kind, out):
        self.calls.append(("fmi2GetRealStatus", kind))
        if kind != LAST_SUCCESSFUL_TIME:
            return DISCARD
        out[0] = self.model.time
        return OK


_C3 = {"Float64": c_double, "Float32": c_float, "Int8": c_int8, "UInt16": c_uint16,
       "Int32": c_int, "Int64": c_int64, "Boolean": c_bool}
_VALUES3 = {t: CFUNCTYPE(c_int, c_void_p, POINTER(c_uint), c_size_t, POINTER(ctype), c_size_t)
            for t, ctype in _C3.items()}
_SIGNATURES3 = {
    "fmi3EnterInitializationMode": CFUNCTYPE(c_int, c_void_p, c_bool, c_double, c_double,
                                             c_bool, c_double),
    "fmi3ExitInitializationMode": _LIFECYCLE, "fmi3Terminate": _LIFECYCLE,
    "fmi3FreeInstance": CFUNCTYPE(None, c_void_p),
    "fmi3DoStep": CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_bool, POINTER(c_bool),
                            POINTER(c_bool), POINTER(c_bool), POINTER(c_double)),
    **{f"fmi3{op}{t}": sig for t, sig in _VALUES3.items() for op in ("Get", "Set")},
}


class FakeInstance3(Fmi3Instance):
    """An instance of a :class:`FakeModel3`; ``calls`` lists (function, args) received.
    A get after a set in Step Mode without a doStep between answers fmi3Error."""

    def __init__(self, name: str, model: FakeModel3, md):
        super().__init__(name, md)
        self.model = model
        self.calls: list[tuple] = []
        self.names = {vr: row[0] for vr, row in enumerate(model.VARIABLES)}
        self.stepping = False            # in Step Mode
        self.set_since_step = False
        self._functions = {}
        for fn, signature in _SIGNATURES3.items():
            if fn.startswith(("fmi3Get", "fmi3Set")):
                op, kind = fn[4:7], fn[7:]
                self._functions[fn] = signature(self._accessor(fn, op, kind))
            else:
                self._functions[fn] = signature(getattr(self, "_" + fn[4:]))

    def function(self, name: str):
        return self._functions[name]

    def _instantiate(self, callbacks):
        self.calls.append(("fmi3InstantiateCoSimulation",))
        return next(_HANDLES)

    def _note(self, fn, *args):
        self.calls.append((fn, *args))
        return OK

    def _EnterInitializationMode(self, c, tol_defined, tol, t0, stop_defined, stop):
        return self._note("fmi3EnterInitializationMode", t0, stop)

    def _ExitInitializationMode(self, c):
        self.stepping = True
        return self._note("fmi3ExitInitializationMode")

    def _Terminate(self, c):
        return self._note("fmi3Terminate")

    def _FreeInstance(self, c):
        self._note("fmi3FreeInstance")

    def _DoStep(self, c, t, h, no_set_prior, event, terminate, early, last):
        self.calls.append(("fmi3DoStep", t, h))
        self.set_since_step = False
        status = self.model.step(t, h)
        flags = self.model.flags
        event[0], terminate[0], early[0] = flags["event"], flags["terminate"], flags["early"]
        last[0] = t + h
        return status

    def _accessor(self, fn, op, kind):
        cast = {"Float64": float, "Float32": float, "Boolean": bool}.get(kind, int)

        def access(c, vr, nvr, values, n_values):
            self.calls.append((fn, n_values))
            if op == "Get" and self.stepping and self.set_since_step:
                self.calls.append(("get after set",))
                return ERROR
            k = 0
            for i in range(nvr):
                name = self.names[vr[i]]
                current = self.model.v[name]
                if isinstance(current, list):
                    if op == "Get":
                        for j, x in enumerate(current):
                            values[k + j] = cast(x)
                    else:
                        self.model.v[name] = [cast(values[k + j]) for j in range(len(current))]
                    k += len(current)
                else:
                    if op == "Get":
                        values[k] = cast(current)
                    else:
                        self.model.v[name] = cast(values[k])
                    k += 1
            if op == "Set" and self.stepping:
                self.set_since_step = True
            return OK if k == n_values else ERROR
        return access


class FakeBackend:
    """A :class:`puma_cosim.master.fmi.Backend` of fake FMUs: a component's "FMU file" is the
    name of its model (``Path("Counter")``). ``instances`` keeps every instance made."""

    def __init__(self, models: dict | None = None):
        self.models = models or MODELS
        self.instances: dict[str, FakeInstance] = {}
        self.closed = False

    def model_description(self, fmu: Path):
        return model_description(self.models[Path(fmu).name])

    def instance(self, name: str, fmu: Path, md) -> FakeInstance:
        model = self.models[Path(fmu).name]()
        kind = FakeInstance3 if getattr(model, "FMI_VERSION", 2) == 3 else FakeInstance
        inst = self.instances[name] = kind(name, model, md)
        return inst

    def close(self, keep_files: bool = False) -> None:
        self.closed = True
