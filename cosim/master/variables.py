"""The variables of a run's instances by name, ``instance.variable``: find, read, set,
their units, and the start values of a system.

Exchanged outputs are read from the master's output arrays (no FMI call); any other
variable with one batched get or set call per instance and FMI type
(:meth:`puma_cosim.master.fmi.Instance.get`). An FMI 3.0 array is named by its
elements, ``A[1,2]`` (:mod:`puma_cosim.master.arrays`). A start value may name a vector
of scalars ``x[1]``, ..., ``x[n]`` (FMI 2.0's structured names) by ``x`` alone: it sets
every element (:func:`vector_shorthand`).
"""
from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

from puma_cosim.master import kinds
from puma_cosim.master.fmi import Instance
from puma_cosim.master.fmi3 import STRUCTURAL_PARAMETER
from puma_cosim.master.model_description import ModelVariable
from puma_cosim.master.run_result import SimulationError
from puma_cosim.master.system import Value
from puma_cosim.master.validate import enumeration_items
from puma_cosim.master.wiring import Wiring


def find(instances: Sequence[Instance], name: str):
    """``(instance, model variable)`` of ``name``; SimulationError if either is unknown."""
    inst_name, _, var_name = name.partition(".")
    inst = next((i for i in instances if i.name == inst_name), None)
    if inst is None:
        raise SimulationError(f"unknown instance in '{name}' (or not initialized)")
    var = inst.variables.get(var_name)
    if var is None:
        raise SimulationError(f"instance '{inst_name}' has no variable '{var_name}'")
    return inst, var


def vector_shorthand(values: Mapping[str, Value], model_descriptions: Mapping
                     ) -> dict[str, Value]:
    """``values`` (``{"instance.variable": value}``) with each ``instance.x`` that names no
    variable of the instance, while its scalar variables ``x[1]``, ..., ``x[n]`` exist,
    replaced by one entry per element, each of the value (``controller.scale_max = 100``
    sets ``scale_max[1..3]``); an element given by its own name as well keeps its own
    value. An FMI 3.0 array is not expanded: it is named by its elements
    (:mod:`~puma_cosim.master.validate` says so)."""
    from puma_cosim.master.arrays import Element

    named = {inst: {v.name: v for v in md.modelVariables}
             for inst, md in model_descriptions.items()}
    out: dict[str, Value] = {}
    for full, value in values.items():
        inst, _, var = full.partition(".")
        found = named.get(inst, {})
        elements = []
        if var not in found:
            while isinstance(found.get(f"{var}[{len(elements) + 1}]"), ModelVariable):
                element = found[f"{var}[{len(elements) + 1}]"]
                if isinstance(element, Element):
                    elements = []
                    break
                elements.append(f"{inst}.{element.name}")
        for name in elements:
            out.setdefault(name, value)       # an element given by its own name wins
        if not elements:
            out[full] = value
    return out


def reader(instances: Sequence[Instance], wiring: Wiring,
           names: Sequence[str]) -> Callable[[], np.ndarray]:
    """A function returning the current values of ``names`` as floats (a new array).

    Results are float64: Int64 and UInt64 values beyond 2**53 are rounded (the
    exchange between FMUs keeps them exact)."""
    out = np.empty(len(names))
    from_arrays: dict[str, tuple[list[int], list[int]]] = {}
    direct: dict[str, tuple[list[int], list]] = {}
    for i, name in enumerate(names):
        if name in wiring.position:
            kind, pos = wiring.position[name]
            idx, where = from_arrays.setdefault(kind, ([], []))
            idx.append(i)
            where.append(pos)
            continue
        inst, var = find(instances, name)
        if not kinds.exchangeable(inst.FMI_VERSION, var.type):
            raise SimulationError(f"cannot read {name}: {var.type} variables are not supported")
        idx, variables = direct.setdefault(inst.name, ([], []))
        idx.append(i)
        variables.append(var)
    arrays = [(np.array(i), np.array(p), wiring.arrays[k]) for k, (i, p) in from_arrays.items()]
    by_name = {inst.name: inst for inst in instances}
    calls = [(np.array(i), by_name[n], variables) for n, (i, variables) in direct.items()]

    def read() -> np.ndarray:
        for idx, pos, y in arrays:
            out[idx] = y[pos]
        for idx, inst, variables in calls:
            out[idx] = inst.get(variables)
        return out.copy()
    return read


def set_value(instances: Sequence[Instance], wiring: Wiring, name: str, value: Value) -> None:
    """Set ``name`` now; SimulationError for an input a connection drives and for an FMI
    3.0 structural parameter."""
    if name in wiring.driven:
        raise SimulationError(f"cannot set {name}: it is driven by a connection")
    inst, var = find(instances, name)
    if var.causality == "structuralParameter":
        raise SimulationError(f"cannot set {name}: {STRUCTURAL_PARAMETER}")
    inst.set([var], [value])


def unit(instances: Sequence[Instance], name: str) -> str:
    """Declared unit of ``name`` ('' if none), its own or its declared type's."""
    var = find(instances, name)[1]
    return (var.unit or (var.declaredType.unit if var.declaredType else None)) or ""


def apply_start_values(instances: Sequence[Instance], parameters: Mapping[str, Mapping[str, Value]],
                       overrides: Mapping[str, Value]) -> None:
    """Set the system's start values ``parameters`` (``{instance: {variable: value}}``),
    then ``overrides`` (``{"instance.variable": value}``), with one set call per instance
    and FMI type; an Enumeration may be given by an item name (SSP 1.0)."""
    values: dict[str, dict[str, Value]] = {n: dict(v) for n, v in parameters.items()}
    for full, value in overrides.items():
        inst, _, var = full.partition(".")
        values.setdefault(inst, {})[var] = value
    for inst in instances:
        chosen, given = [], []
        for var_name, value in values.get(inst.name, {}).items():
            var = inst.variables[var_name]
            if var.type == "Enumeration" and isinstance(value, str):
                value = enumeration_items(var)[value]
            chosen.append(var)
            given.append(value)
        if chosen:
            inst.set(chosen, given)
