"""An FMU's request to end the simulation, and where the run then ends.

FMI 2.0.5 section 4.2.3: a doStep that answers fmi2Discard with ``fmi2Terminated`` =
true ends the simulation at ``fmi2LastSuccessfulTime``. FMI 3.0.2 section 4.2.1: an
fmi3DoStep that answers fmi3OK or fmi3Warning with ``terminateSimulation = true`` asks
the same, at the step's end (the master does not allow early return, so the FMU reached
the communication point; :meth:`puma_cosim.master.fmi3.Fmi3Instance.end_requested`).
If the end is the step's end t_{n+1}, the step counts: its other calls are made (the
other FMUs step, every output is read; another FMU that asks to end at t_{n+1} too is
one more of the enders), and
t_{n+1} is the run's last communication point; otherwise (the FMU stopped inside the
step) the results end at t_n, where the other FMUs have values too. Either way every
observer sees the last point, whatever its interval, and the status is ``ended``
(:meth:`puma_cosim.master.Simulation.step_to`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from puma_cosim.master.fmi import Instance
from puma_cosim.master.fmi_rules import same_time
from puma_cosim.master.stepping import STEP, Call, Outcome


@dataclass
class EndRequest:
    """The request to end the simulation made in the step from ``t_n`` to ``t_next`` [s].

    ``last``: the first ender's ``fmi2LastSuccessfulTime`` [s] (None if it gives none;
    FMI 3.0: the step's end); ``enders``: the instances that asked, the first one first;
    ``flag``: how the first asked (``fmi2Terminated`` or ``terminateSimulation``).
    """

    t_n: float
    t_next: float
    last: float | None
    enders: list[str] = field(default_factory=list)
    flag: str = "fmi2Terminated"

    @property
    def whole(self) -> bool:
        """The FMU got to the step's end: the step counts and t_next is the last point."""
        return self.last is not None and same_time(self.t_next, self.last)

    def also_ending(self, instance: Callable[[str], Instance]) -> Callable[[Call, int], bool]:
        """For :func:`puma_cosim.master.stepping.finish_step`: accepts a later doStep's
        answer where that instance, too, asks to end at t_next (and notes it)."""
        def accept(call: Call, status: int) -> bool:
            if call.kind != STEP:
                return False
            inst = instance(call.instance)
            inst.answered(call.function, status)
            wants, last = inst.end_requested(status, self.t_next)
            if wants and last is not None and same_time(self.t_next, last):
                self.enders.append(call.instance)
                return True
            return False
        return accept

    def message(self) -> str:
        """Who ended the simulation, and where the results end."""
        who = " and ".join(f"'{name}'" for name in self.enders)
        t_n, last, flag = self.t_n, self.last, self.flag
        if self.whole:
            how = f"at t={self.t_next!r} ({flag} after the step from t={t_n!r})"
        elif last is not None and same_time(t_n, last):
            how = f"at t={t_n!r} ({flag}, the step from t={t_n!r} not made)"
        else:
            at = "" if last is None else f" at t={last!r}"
            how = (f"{at} inside the step from t={t_n!r} ({flag}); results end at "
                   f"t={t_n!r}").lstrip()
        return f"instance {who} ended the simulation {how}"


def end_request(done: Outcome, instance: Callable[[str], Instance], t_n: float,
                t_next: float) -> EndRequest | None:
    """The request to end the simulation if the call that stopped ``done`` (in the step
    from ``t_n`` to ``t_next`` [s]) is a doStep whose instance asks for it;
    ``instance(name)``: the run's instance of that name."""
    call = done.failed
    if call is None or call.kind != STEP:
        return None
    inst = instance(call.instance)
    wants, last = inst.end_requested(done.status, t_next)
    if not wants:
        return None
    flag = "terminateSimulation" if inst.FMI_VERSION == 3 else "fmi2Terminated"
    return EndRequest(t_n, t_next, last, [call.instance], flag)
