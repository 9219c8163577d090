"""The system model: instances, connections, start values, default experiment.

What an SSP file (``puma_cosim.master.ssp``) describes, and all the master needs to know
about a system besides its FMUs' model descriptions.
"""
from __future__ import annotations

import dataclasses
import shutil
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

Value = float | int | bool | str | bytes
"""A variable's value: a start value, or what is set (a float for Real, Float64 and
Float32, an int for Integer, FMI 3.0's integer types and Enumeration (or an item name),
a bool, a str for String, bytes (or hexadecimal digits) for FMI 3.0's Binary)."""


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector`` (an output) drives ``end_element.end_connector``.

    The input receives ``factor * output + offset`` (SSP linear transformation; Real only).
    """

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0

    @property
    def source(self) -> str:
        """``instance.variable`` of the driving output."""
        return f"{self.start_element}.{self.start_connector}"

    @property
    def target(self) -> str:
        """``instance.variable`` of the driven input."""
        return f"{self.end_element}.{self.end_connector}"

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


@dataclass(frozen=True)
class Connector:
    """A component's connector as an SSP file declares it: ``kind`` (input, output,
    parameter, ...), ``type`` (the ssc type element: Real, Float64, Int8, ...; None if
    not given) and ``shape`` (an array connector's dimensions, None for a size not given
    there; () for a scalar)."""

    kind: str | None = None
    type: str | None = None
    shape: tuple = ()


@dataclass(frozen=True)
class DefaultExperiment:
    """Start and stop time [s]; ``step`` [s] is the OSP fixed-step annotation, if any."""

    start: float = 0.0
    stop: float | None = None
    step: float | None = None


class Unpacked:
    """A folder of FMUs extracted from an SSP archive, removed when no system refers to
    it any more (the copies :meth:`System.replace` makes share it), at the latest when
    the process exits."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._remove = weakref.finalize(self, shutil.rmtree, str(self.path), True)

    def remove(self) -> None:
        """Remove the folder now."""
        self._remove()


@dataclass(frozen=True)
class System:
    """A co-simulation system.

    Parameters
    ----------
    components : mapping of instance name to FMU file path, in description order
    connections : output-to-input connections
    parameters : start values per instance, ``{instance: {variable: value}}``
    default_experiment : start/stop time and optional step
    name : system name written to the SSD
    unpacked : the temporary folder the FMUs were extracted to from an SSP archive, if so
        (not the cache's): it lives as long as the system
    connectors : the connectors an SSP file declares, ``{instance: {name: Connector}}``
        (checked against the FMUs by validation; written from the FMUs, not from here)
    """

    components: Mapping[str, Path]
    connections: tuple[Connection, ...] = ()
    parameters: Mapping[str, Mapping[str, Value]] = field(default_factory=dict)
    default_experiment: DefaultExperiment = DefaultExperiment()
    name: str = "system"
    unpacked: Unpacked | None = field(default=None, compare=False, repr=False)
    connectors: Mapping[str, Mapping[str, Connector]] = field(default_factory=dict,
                                                              compare=False, repr=False)

    def __post_init__(self):
        setter = object.__setattr__  # frozen: normalise once, then never mutate
        setter(self, "components", {k: Path(v) for k, v in self.components.items()})
        setter(self, "connections", tuple(self.connections))
        setter(self, "parameters", {k: dict(v) for k, v in self.parameters.items()})

    def replace(self, **changes) -> "System":
        """A copy with the given fields replaced."""
        return dataclasses.replace(self, **changes)
