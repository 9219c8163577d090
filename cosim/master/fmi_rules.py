"""The FMI 2.0 and 3.0 co-simulation calling rules, once, for both sides of the interface.

The master follows them when it calls an FMU (``puma_cosim.master.fmi``), the project's FMUs
enforce them when they are called: the native shim through the C header
:func:`c_header` writes from this table at build time
(``cosim/building/native/fmi_rules.h``), the slaves' Python runtime by importing a
vendored copy of this module (``fmu_src/slave_support.py``). Only the standard library
is used, so the module can travel inside an FMU.

States (FMI 2.0.5 section 4.2.4, the co-simulation state machine, condensed):

=================  ==================================================================
INSTANTIATED       after fmi2Instantiate and fmi2Reset; fmi2SetupExperiment keeps it
INITIALIZATION     after fmi2EnterInitializationMode
INITIALIZED        after fmi2ExitInitializationMode: stepping (stepComplete, and
                   stepFailed after fmi2Discard: the slave kept its state and time)
TERMINATED         after fmi2Terminate
ERROR              after a call answered fmi2Error (section 2.1.3: only getters, state
                   restore, reset and fmi2FreeInstance remain)
FATAL              after fmi2Fatal: no further call, fmi2FreeInstance included
=================  ==================================================================

FMI 3.0 Co-Simulation without event mode and intermediate update (FMI 3.0.2 sections
2.3 and 4.2.4) has the same states under other names: Instantiated, Initialization
Mode, Step Mode (INITIALIZED) and Terminated; fmi3Error leads to TERMINATED ("If any
function called in super state FMU State Settable returns fmi3Error, the FMU enters
state Terminated", 2.3.1), so ERROR is FMI 2.0's only. Functions of Event Mode, clocks,
configuration mode, Model Exchange and Scheduled Execution may be called in no state.

The project's FMUs accept fmi2FreeInstance in FATAL too (releasing only their own
record), so a master that frees after a fatal error does not leak; they never pass it
on to the broken slave.

Time: a doStep's communication point must equal the FMU's own time up to
:data:`TIME_TOLERANCE` relative (of max(1, |time|)): :func:`same_time`.
"""
from __future__ import annotations

from enum import IntEnum


class State(IntEnum):
    """An FMU instance's state (the module docstring)."""

    INSTANTIATED = 0
    INITIALIZATION = 1
    INITIALIZED = 2
    TERMINATED = 3
    ERROR = 4
    FATAL = 5

    @property
    def description(self) -> str:
        """The state as messages name it ("initialization mode", "error", ...)."""
        return "initialization mode" if self is State.INITIALIZATION else self.name.lower()


TIME_TOLERANCE = 1e-9
"""Relative tolerance of a communication point against the FMU's own time."""

_I, _N, _S, _T, _E = (State.INSTANTIATED, State.INITIALIZATION, State.INITIALIZED,
                      State.TERMINATED, State.ERROR)
_NOT_FATAL = frozenset((_I, _N, _S, _T, _E))
_SETTABLE = frozenset((_I, _N, _S))

ALLOWED: dict[str, frozenset[State]] = {
    "fmi2SetDebugLogging": _NOT_FATAL,
    "fmi2SetupExperiment": frozenset((_I,)),
    "fmi2EnterInitializationMode": frozenset((_I,)),
    "fmi2ExitInitializationMode": frozenset((_N,)),
    "fmi2Terminate": frozenset((_S,)),
    "fmi2Reset": _NOT_FATAL,
    "fmi2DoStep": frozenset((_S,)),
    "fmi2CancelStep": _NOT_FATAL,
    **{f"fmi2Get{t}": _NOT_FATAL for t in ("Real", "Integer", "Boolean", "String")},
    **{f"fmi2Set{t}": _SETTABLE for t in ("Real", "Integer", "Boolean", "String")},
    "fmi2GetFMUstate": frozenset((_I, _N, _S, _T)),
    "fmi2SetFMUstate": _NOT_FATAL,
    "fmi2FreeFMUstate": _NOT_FATAL,
    "fmi2SerializedFMUstateSize": _NOT_FATAL,
    "fmi2SerializeFMUstate": _NOT_FATAL,
    "fmi2DeSerializeFMUstate": _NOT_FATAL,
    "fmi2GetDirectionalDerivative": _NOT_FATAL,
    "fmi2SetRealInputDerivatives": _NOT_FATAL,
    "fmi2GetRealOutputDerivatives": _NOT_FATAL,
    **{f"fmi2Get{t}Status": _NOT_FATAL for t in ("", "Real", "Integer", "Boolean", "String")},
    "fmi2FreeInstance": _NOT_FATAL,
}

FMI3_TYPES = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
              "Int64", "UInt64", "Boolean", "String", "Binary")
"""The FMI 3.0 variable types with fmi3Get/fmi3Set functions (Clock aside)."""

FMI3_NOWHERE = (
    "fmi3EnterStepMode", "fmi3GetClock", "fmi3SetClock", "fmi3ExitConfigurationMode",
    *(f"fmi3{op}{what}{kind}" for op in ("Get", "Set") for what in ("Interval", "Shift")
      for kind in ("Decimal", "Fraction")),
    "fmi3EvaluateDiscreteStates", "fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode",
    "fmi3CompletedIntegratorStep", "fmi3SetTime", "fmi3SetContinuousStates",
    "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators", "fmi3GetContinuousStates",
    "fmi3GetNominalsOfContinuousStates", "fmi3GetNumberOfEventIndicators",
    "fmi3GetNumberOfContinuousStates", "fmi3ActivateModelPartition")
"""FMI 3.0 functions of Event Mode, clocks, Model Exchange and Scheduled Execution:
allowed in no state of a Co-Simulation FMU without event mode."""

ALLOWED.update({
    "fmi3SetDebugLogging": _NOT_FATAL,
    "fmi3EnterInitializationMode": frozenset((_I,)),
    "fmi3ExitInitializationMode": frozenset((_N,)),
    "fmi3EnterEventMode": frozenset((_S,)),
    "fmi3Terminate": frozenset((_S,)),
    "fmi3Reset": _NOT_FATAL,
    "fmi3DoStep": frozenset((_S,)),
    **{f"fmi3Get{t}": _NOT_FATAL for t in FMI3_TYPES},
    **{f"fmi3Set{t}": _SETTABLE for t in FMI3_TYPES},
    **{f"fmi3{f}": _NOT_FATAL for f in (
        "GetFMUState", "SetFMUState", "FreeFMUState", "SerializedFMUStateSize",
        "SerializeFMUState", "DeserializeFMUState", "GetDirectionalDerivative",
        "GetAdjointDerivative", "GetNumberOfVariableDependencies", "GetVariableDependencies")},
    "fmi3GetOutputDerivatives": frozenset((_S, _T)),
    "fmi3EnterConfigurationMode": frozenset((_I, _S)),
    **{f: frozenset() for f in FMI3_NOWHERE},
    "fmi3FreeInstance": _NOT_FATAL,
})
"""The states in which each FMI function may be called."""

AFTER_SUCCESS: dict[str, State] = {
    "fmi2EnterInitializationMode": _N,
    "fmi2ExitInitializationMode": _S,
    "fmi2Terminate": _T,
    "fmi2Reset": _I,
    "fmi3EnterInitializationMode": _N,
    "fmi3ExitInitializationMode": _S,
    "fmi3Terminate": _T,
    "fmi3Reset": _I,
}
"""The state after a call answered fmi2OK or fmi2Warning (others keep the state)."""

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)   # fmi2Status
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = range(4)   # fmi2StatusKind


def allowed(state: State, function: str) -> bool:
    """May ``function`` be called in ``state``?"""
    return state in ALLOWED[function]


def after(state: State, function: str, status: int) -> State:
    """The state after ``function`` answered ``status`` (an fmi2Status or fmi3Status: the
    same numbers) in ``state``.

    fmi2Error leads to ERROR, fmi3Error to TERMINATED, Fatal (and fmi2Pending, which a
    fixed-step master cannot serve) to FATAL; Discard keeps the state.
    """
    if status >= FATAL or state is State.FATAL:
        return State.FATAL
    if status == ERROR:
        return State.TERMINATED if function.startswith("fmi3") else State.ERROR
    if status <= WARNING:
        return AFTER_SUCCESS.get(function, state)
    return state


def same_time(t: float, own: float) -> bool:
    """Is ``t`` the FMU's own time ``own`` (within :data:`TIME_TOLERANCE`)?"""
    return abs(t - own) <= TIME_TOLERANCE * max(1.0, abs(own))


def c_header() -> str:
    """This table as C: the states, one ``ALLOWED_<function>`` bit mask per function and
    ``FMI_TIME_TOLERANCE`` (the native shim includes it)."""
    lines = ["/* fmi_rules.h -- written by puma_cosim.master.fmi_rules.c_header(); do not edit. */",
             "#ifndef FMI_RULES_H", "#define FMI_RULES_H", "",
             "enum fmi_state {"]
    lines += [f"    S_{s.name} = {s.value}," for s in State]
    lines += ["};", "static const char *const fmi_state_names[] = {"
              + ", ".join(f'"{s.description}"' for s in State) + "};",
              "#define S_BIT(s) (1u << (s))"]
    for function, states in ALLOWED.items():
        mask = " | ".join(f"S_BIT(S_{s.name})" for s in sorted(states)) or "0u"
        lines.append(f"#define ALLOWED_{function} ({mask})")
    lines += [f"#define FMI_TIME_TOLERANCE {TIME_TOLERANCE!r}", "", "#endif", ""]
    return "\n".join(lines)
