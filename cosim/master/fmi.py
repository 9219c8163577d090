"""FMI 2.0 status codes and the exception that carries a failed call's status."""
from __future__ import annotations

from enum import IntEnum


class FmiStatus(IntEnum):
    """``fmi2Status`` return codes."""

    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5


class FmiCallError(RuntimeError):
    """An FMI function of one instance returned Discard, Error, Fatal or Pending.

    Attributes
    ----------
    instance : instance name
    function : FMI function name, e.g. ``fmi2DoStep``
    status : the returned :class:`FmiStatus`
    """

    def __init__(self, instance: str, function: str, status: int):
        self.instance = instance
        self.function = function
        self.status = FmiStatus(status) if status in FmiStatus._value2member_map_ else status
        label = self.status.name if isinstance(self.status, FmiStatus) else str(status)
        super().__init__(f"instance '{instance}': {function} returned fmi2{label.capitalize()}")
