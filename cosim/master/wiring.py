"""The exchange tables of a system: where every output lands, what every input reads.

One output array per storage kind (:mod:`puma_cosim.master.kinds`: Float64 for FMI 2.0
Reals and FMI 3.0 Float64s, Int32 for FMI 2.0 Integers, Enumerations and Booleans and
FMI 3.0 Int32s, Boolean for fmi3Booleans, ...) holds every exchanged output of every
instance; an instance's outputs of one FMI type form one contiguous slice, read by one
:class:`OutputRead` (one fmi2Get/fmi3Get call straight into the slice, an array's
elements in row-major order). Each instance's connected inputs of one FMI type fed from
one storage kind are one :class:`InputWrite` (one set call, value references in
increasing order, an array whole): its values are a view of the output array where the
sources are one contiguous run of the input's own storage without a linear
transformation, else gathered (``source[index]``, converted to the input's type, then
``factor * u + offset``) into its own array before every call.

Connections are between scalars or array elements here (``arrays.element_connections``).
"""
from __future__ import annotations

from collections import defaultdict
from ctypes import c_uint
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from puma_cosim.master import arrays, kinds
from puma_cosim.master.fmi import Instance
from puma_cosim.master.kinds import STORAGE
from puma_cosim.master.run_result import SimulationError
from puma_cosim.master.system import Connection


@dataclass(frozen=True)
class OutputRead:
    """One get call: ``instance``'s outputs of one FMI type into ``values`` (a slice of
    the output array of their storage kind); ``fmi3``: FMI 3.0's signature."""

    instance: str
    function: str
    vr: object                  # ctypes array of value references
    values: np.ndarray
    fmi3: bool = False


@dataclass(frozen=True)
class InputWrite:
    """One set call: ``instance``'s connected inputs of one FMI type from ``values``.

    Without ``source`` the values are a view of an output array; with it they are
    gathered, ``values[:] = source[index]`` (then ``* factor + offset`` if given).
    """

    instance: str
    function: str
    vr: object
    values: np.ndarray
    source: np.ndarray | None = None
    index: np.ndarray | None = None
    factor: np.ndarray | None = None
    offset: np.ndarray | None = None
    fmi3: bool = False


def exchanged_outputs(inst: Instance) -> list:
    """``inst``'s outputs the master exchanges: every output of a number, Boolean or
    Enumeration type (aliases not twice), in model description order."""
    return [v for v in inst.md.modelVariables if v.causality == "output"
            and getattr(v, "alias", None) is None and kinds.storage(inst.FMI_VERSION, v.type)]


class Wiring:
    """The output arrays and the reads and writes of every instance.

    Attributes
    ----------
    arrays : ``{storage kind: numpy array}`` of every output
    position : ``{"instance.variable": (storage kind, index into arrays[kind])}``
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
        groups = []           # (instance, access, [variables]): one get call each
        counts: dict[str, int] = defaultdict(int)
        index: dict[tuple[str, int], int] = {}     # (instance, id of variable) -> index
        for inst in instances:
            by_access: dict = {}
            outputs = exchanged_outputs(inst)
            for var in outputs:
                by_access.setdefault(inst.access(var), []).append(var)
            for how, variables in by_access.items():
                groups.append((inst, how, variables))
                for var in variables:
                    index[inst.name, id(var)] = counts[how.storage]
                    counts[how.storage] += 1
            for var in outputs:            # names in model description order
                self.position[f"{inst.name}.{var.name}"] = (inst.access(var).storage,
                                                            index[inst.name, id(var)])
        for kind, n in counts.items():
            self.arrays[kind] = np.zeros(n, STORAGE[kind][1])
        for inst, how, variables in groups:
            first = index[inst.name, id(variables[0])]
            vrs = list(dict.fromkeys(v.valueReference for v in variables))
            self.reads[inst.name].append(OutputRead(
                inst.name, how.getter, (c_uint * len(vrs))(*vrs),
                self.arrays[how.storage][first:first + len(variables)], inst.FMI_VERSION == 3))

    def _inputs(self, by_name: dict[str, Instance], connections: Sequence[Connection]) -> None:
        inputs: dict[tuple, list] = defaultdict(list)
        for c in connections:
            inst = by_name[c.end_element]
            var = inst.variables[c.end_connector]
            source_kind = self.position[c.source][0]
            inputs[(c.end_element, inst.access(var), source_kind)].append((var, c))
        for (name, how, source_kind), items in inputs.items():
            inst = by_name[name]
            self.writes[name].append(self._write(inst, how, source_kind, items))

    def _write(self, inst: Instance, how, source_kind: str, items: list) -> InputWrite:
        """The set call of ``items`` (target variable, connection), value references in
        increasing order, every array whole."""
        items.sort(key=lambda item: (item[0].valueReference, getattr(item[0], "offset", 0)))
        vrs = list(dict.fromkeys(var.valueReference for var, _ in items))
        for var, _ in items:
            if isinstance(var, arrays.Element) and \
                    sum(1 for v, _ in items if v.valueReference == var.valueReference) \
                    != arrays.size(var.array):
                raise SimulationError(
                    f"{inst.name}.{var.array.name}: the elements of an FMI 3.0 input array are "
                    "set together, so they must all be connected to outputs of one type")
        n = len(items)
        src = np.array([self.position[c.source][1] for _, c in items], dtype=np.intp)
        factor = np.array([c.factor for _, c in items])
        offset = np.array([c.offset for _, c in items])
        source = self.arrays[source_kind]
        vr = (c_uint * len(vrs))(*vrs)
        linear = not (np.all(factor == 1.0) and np.all(offset == 0.0))
        fmi3 = inst.FMI_VERSION == 3
        if source_kind == how.storage and not linear and \
                np.array_equal(src, np.arange(src[0], src[0] + n)):
            return InputWrite(inst.name, how.setter, vr, source[src[0]:src[0] + n], fmi3=fmi3)
        return InputWrite(inst.name, how.setter, vr, np.zeros(n, STORAGE[how.storage][1]),
                          source, src, factor if linear else None, offset if linear else None,
                          fmi3)

    @property
    def output_names(self) -> list[str]:
        """``instance.variable`` of every exchanged output."""
        return list(self.position)

    def nonfinite(self) -> str:
        """``name = value`` of every non-finite Float64 (Real) or Float32 output,
        comma-separated ('' if none)."""
        bad = []
        for name, (kind, i) in self.position.items():
            if kind in ("Float64", "Float32") and not np.isfinite(self.arrays[kind][i]):
                bad.append(f"{name} = {float(self.arrays[kind][i])!r}")
        return ", ".join(bad)
