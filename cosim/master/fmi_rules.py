"""The FMI 2.0 co-simulation calling rules, once, for both sides of the interface.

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
"""The states in which each FMI function may be called."""

AFTER_SUCCESS: dict[str, State] = {
    "fmi2EnterInitializationMode": _N,
    "fmi2ExitInitializationMode": _S,
    "fmi2Terminate": _T,
    "fmi2Reset": _I,
}
"""The state after a call answered fmi2OK or fmi2Warning (others keep the state)."""

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)   # fmi2Status
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = range(4)   # fmi2StatusKind


def allowed(state: State, function: str) -> bool:
    """May ``function`` be called in ``state``?"""
    return state in ALLOWED[function]


def after(state: State, function: str, status: int) -> State:
    """The state after ``function`` answered ``status`` (an fmi2Status) in ``state``.

    fmi2Error leads to ERROR, fmi2Fatal (and fmi2Pending, which a fixed-step master
    cannot serve) to FATAL; fmi2Discard keeps the state.
    """
    if status >= FATAL or state is State.FATAL:
        return State.FATAL
    if status == ERROR:
        return State.ERROR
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
