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
* ``Ender``: ``y = u + 1``; the first step from t >= ``end_at`` answers Discard with
  fmi2Terminated = true and fmi2LastSuccessfulTime = t + ``end_fraction`` * h (1: the
  whole step was made, y updated; less: it stopped inside the step, y kept).

Every model answers fmi2GetBooleanStatus(fmi2Terminated) and
fmi2GetRealStatus(fmi2LastSuccessfulTime) from ``terminated`` and ``time``.
"""
from __future__ import annotations

import itertools
import math
from ctypes import CFUNCTYPE, POINTER, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

from fmpy.model_description import (CoSimulation, DefaultExperiment, ModelDescription,
                                     ScalarVariable)

from puma_cosim.master.fmi import Instance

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


MODELS = {cls.__name__: cls for cls in (Counter, Affine, Holder, Faulty, Ender)}


def model_description(cls: type[FakeModel]) -> ModelDescription:
    md = ModelDescription(fmiVersion="2.0", modelName=cls.__name__,
                          instantiationToken="{fake}",
                          coSimulation=CoSimulation(modelIdentifier=cls.__name__))
    if cls.EXPERIMENT:
        md.defaultExperiment = DefaultExperiment(**cls.EXPERIMENT)
    for vr, (name, kind, causality, start) in enumerate(cls.VARIABLES):
        md.modelVariables.append(ScalarVariable(
            name=name, valueReference=vr, type=kind, causality=causality,
            variability="tunable" if causality == "parameter" else
            "discrete" if kind == "Integer" else "continuous",
            initial="exact" if causality == "parameter" else None,
            start=None if causality == "output" else str(start)))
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
        inst = self.instances[name] = FakeInstance(name, self.models[Path(fmu).name](), md)
        return inst

    def close(self, keep_files: bool = False) -> None:
        self.closed = True
