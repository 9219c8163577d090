"""How a run ended (:class:`RunStatus`, :class:`RunResult`), and the error of a run that
cannot be made as asked (:class:`SimulationError`)."""
from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from puma_cosim.errors import CosimError


class SimulationError(CosimError):
    """The system or the run settings are unusable (raised before any FMU is stepped), or a
    variable, time or call asked of a simulation does not exist in it."""


class RunStatus(StrEnum):
    """How a run (or initialization) ended."""

    OK = "ok"
    ENDED = "ended"          # an FMU asked to end the simulation (fmi2Terminated)
    STOPPED = "stopped"
    DISCARD = "discard"
    ERROR = "error"
    FATAL = "fatal"
    NONFINITE = "nonfinite"


@dataclass(frozen=True)
class RunResult:
    """Outcome of :meth:`Simulation.run` (or of a partial advance).

    Attributes
    ----------
    status : how it ended (``stopped``: by :meth:`Simulation.request_stop`; ``ended``:
        an FMU asked to end the simulation)
    time : last communication point with consistent results [s]
    steps : communication steps completed since ``start``
    message : empty when OK; otherwise names instance, variable or call, and time
    ended_by : the instance that ended the simulation (status ``ended``)
    """

    status: RunStatus
    time: float
    steps: int
    message: str = ""
    ended_by: str | None = None

    @property
    def ok(self) -> bool:
        """True when the run reached its target, or ended normally at an FMU's request."""
        return self.status in (RunStatus.OK, RunStatus.ENDED)
