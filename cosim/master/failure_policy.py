"""The failure policy of a run: what an FMI failure or a non-finite value ends, which
instances may still be called, and how the end is reported.

An FMI status of Discard, Error or Fatal ends the run at the last communication point
with consistent results (an FMU's request to end it, a Discard with fmi2Terminated or an
fmi3DoStep's terminateSimulation, is :mod:`puma_cosim.master.requested_end`). Discard:
every instance may still be terminated and freed (FMI 3.0.2 section 2.2.4: "the FMU is
in the same state as before the call"). Error: the failing instance is only freed (its
state says so, :mod:`puma_cosim.master.fmi_rules`); an fmi3DoStep that signalled
eventHandlingNeeded or earlyReturn, which it must not here, is an error too, its
instance still terminated (it answered OK). Fatal (or Pending, which this master cannot
serve): the computations of every instance are corrupted (FMI 2.0.5 section 2.1.3), so
no instance is called again.
"""
from __future__ import annotations

from typing import Callable, Iterable, Mapping

from puma_cosim.master.fmi import FmiCallError, FmiStatus, Instance
from puma_cosim.master.fmi_rules import State
from puma_cosim.master.run_result import RunStatus
from puma_cosim.master.stepping import Outcome

_ENDS = {FmiStatus.DISCARD: RunStatus.DISCARD, FmiStatus.ERROR: RunStatus.ERROR}


def status_after(error: FmiCallError, instances: Iterable[Instance]) -> RunStatus:
    """The run's status after ``error``; after Fatal (or Pending) every instance is put
    in the FATAL state, in which the rules allow no call."""
    status = _ENDS.get(error.status, RunStatus.FATAL)
    if status is RunStatus.FATAL:
        for inst in instances:
            inst.state = State.FATAL if inst.state is not None else None
    return status


def follow_failed_call(done: Outcome, instance: Callable[[str], Instance]) -> None:
    """The instance whose call failed in the stepping loop (``done``) follows its state;
    ``instance(name)``: the run's instance of that name."""
    if done.failed is not None:
        instance(done.failed.instance).answered(done.failed.function, done.status)


def last_words(messages: Mapping[str, Iterable[tuple[str, str, str]]], name: str) -> str:
    """``": <message>"``: the last message worse than OK that instance ``name`` logged
    (``messages``: ``(status, category, text)`` per instance), if any."""
    logged = [m for status, _, m in messages.get(name, ()) if status != "OK"]
    return f": {logged[-1]}" if logged else ""


def nonfinite(t: float, values: str) -> str:
    """The message of a run ended by non-finite ``values`` (``name = value, ...``) at ``t`` [s]."""
    return f"non-finite value at t={t!r}: {values}"


def reported_as(status: RunStatus) -> str | None:
    """The status the master logs its report of a run's end with (None: not logged, a
    stop on request)."""
    if status is RunStatus.STOPPED:
        return None
    return "DISCARD" if status is RunStatus.DISCARD else "ERROR"
