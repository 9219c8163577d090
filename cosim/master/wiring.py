"""The exchange tables of a system: where every output lands, what every input reads.

One output array per exchange kind (Real, Integer, Boolean) holds every output of every
instance; an instance's outputs of one kind form one contiguous slice, read by one
:class:`OutputRead` (fmi2GetXXX straight into the slice). Each instance's connected
inputs of one kind are one :class:`InputWrite` (one fmi2SetXXX, value references in
increasing order): its values are a view of the output array where the sources are one
contiguous run without a linear transformation, else gathered (``source[index]``,
then ``factor * u + offset``) into its own array before every call.
"""
from __future__ import annotations

from collections import defaultdict
from ctypes import c_uint
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from puma_cosim.master.fmi import KIND_OF, KINDS, Instance
from puma_cosim.master.system import Connection

_DTYPES = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}


@dataclass(frozen=True)
class OutputRead:
    """One get call: ``instance``'s outputs of ``kind`` into ``values`` (a slice)."""

    instance: str
    kind: str
    vr: object                  # ctypes array of value references
    values: np.ndarray

    @property
    def function(self) -> str:
        return KINDS[self.kind][1]


@dataclass(frozen=True)
class InputWrite:
    """One set call: ``instance``'s connected inputs of ``kind`` from ``values``.

    Without ``source`` the values are a view of the output array; with it they are
    gathered, ``values[:] = source[index]`` (then ``* factor + offset`` if given).
    """

    instance: str
    kind: str
    vr: object
    values: np.ndarray
    source: np.ndarray | None = None
    index: np.ndarray | None = None
    factor: np.ndarray | None = None
    offset: np.ndarray | None = None

    @property
    def function(self) -> str:
        return KINDS[self.kind][2]


class Wiring:
    """The output arrays and the reads and writes of every instance.

    Attributes
    ----------
    arrays : ``{kind: numpy array}`` of every output
    position : ``{"instance.variable": (kind, index into arrays[kind])}``
    reads, writes : ``{instance: [OutputRead]}``, ``{instance: [InputWrite]}``
    driven : the ``instance.variable`` of every connected input
    """

    def __init__(self, instances: Sequence[Instance], connections: Sequence[Connection]):
        self.arrays: dict[str, np.ndarray] = {}
        self.position: dict[str, tuple[str, int]] = {}
        self.reads: dict[str, list[OutputRead]] = defaultdict(list)
        self.writes: dict[str, list[InputWrite]] = defaultdict(list)
        self.driven = {c.target for c in connections}
        self._outputs(instances)
        self._inputs({i.name: i for i in instances}, connections)

    def _outputs(self, instances: Sequence[Instance]) -> None:
        entries: dict[str, list[tuple[Instance, object]]] = defaultdict(list)
        for inst in instances:
            for var in inst.md.modelVariables:
                kind = KIND_OF.get(var.type)
                if var.causality == "output" and kind:
                    self.position[f"{inst.name}.{var.name}"] = (kind, len(entries[kind]))
                    entries[kind].append((inst, var))
        for kind, items in entries.items():
            array = self.arrays[kind] = np.zeros(len(items), _DTYPES[kind])
            for inst in instances:
                mine = [var for owner, var in items if owner is inst]
                if mine:
                    first = self.position[f"{inst.name}.{mine[0].name}"][1]
                    self.reads[inst.name].append(OutputRead(
                        inst.name, kind, (c_uint * len(mine))(*(v.valueReference for v in mine)),
                        array[first:first + len(mine)]))

    def _inputs(self, by_name: dict[str, Instance], connections: Sequence[Connection]) -> None:
        inputs: dict[tuple[str, str], list] = defaultdict(list)
        for c in connections:
            var = by_name[c.end_element].variables[c.end_connector]
            inputs[(c.end_element, KIND_OF[var.type])].append((var.valueReference, c))
        for (name, kind), items in inputs.items():
            items.sort(key=lambda item: item[0])   # by value reference: one run per vector
            n = len(items)
            vr = (c_uint * n)(*(ref for ref, _ in items))
            src = np.array([self.position[c.source][1] for _, c in items], dtype=np.intp)
            factor = np.array([c.factor for _, c in items])
            offset = np.array([c.offset for _, c in items])
            array = self.arrays[kind]
            linear = not (np.all(factor == 1.0) and np.all(offset == 0.0))
            if not linear and np.array_equal(src, np.arange(src[0], src[0] + n)):
                write = InputWrite(name, kind, vr, array[src[0]:src[0] + n])   # no gather
            else:
                write = InputWrite(name, kind, vr, np.zeros(n, _DTYPES[kind]), array, src,
                                   factor if linear else None, offset if linear else None)
            self.writes[name].append(write)

    @property
    def output_names(self) -> list[str]:
        """``instance.variable`` of every exchanged output."""
        return list(self.position)

    def nonfinite(self) -> str:
        """``name = value`` of every non-finite Real output, comma-separated ('' if none)."""
        y = self.arrays.get("Real")
        if y is None or np.isfinite(y).all():
            return ""
        return ", ".join(f"{name} = {float(y[i])!r}" for name, (kind, i) in self.position.items()
                         if kind == "Real" and not np.isfinite(y[i]))
