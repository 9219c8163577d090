"""FMI 3.0 array variables as the master's scalar elements ``name[i]``, ``name[i,j]``, ...

An FMI 3.0 variable with ``<Dimension>`` elements is an array (FMI 3.0.2 section
2.4.7.2); its values are serialized in row-major order (section 2.2.7.1) and set and got
whole, ``nValues`` counting the elements (section 2.2.7.2). The master shows every
element as a scalar variable named with the structured naming convention's array
indices (section 2.4.7.5.1), **1-based**: the elements of a 2x3 array ``A`` are
``A[1,1], A[1,2], A[1,3], A[2,1], ...``, in their row-major order. The convention leaves
the base open; 1-based is what Modelica and FMI 2.0 exports use, what the standard's
own terminal example assumes (scalars ``x[1]``, ``x[2]``, ``x[3]`` match an array ``x``
of three, section 2.4.9.2.2), and how fmpy's GUI reads structured names. Elements are
what connections, start values (``--set``) and results name.

Sizes: a Dimension's ``start``, or the start value of the constant or structural
parameter its ``valueReference`` names. The master never changes a structural parameter
(that needs Configuration Mode, section 2.3.6, which it does not use), and "importers
[may] ignore structural parameters because their start values reflect the internal
default settings" (section 2.4.7.2); setting one is refused (:mod:`~puma_cosim.master.validate`,
:mod:`~puma_cosim.master.variables`).

:func:`expand` replaces, in place, the arrays of a model description (and their
``<Alias>`` names, which the reader adds as variables) by their elements: the master's view
of an FMI 3.0 FMU. A connection may name a whole array at both ends
(:func:`element_connections` pairs their elements).
"""
from __future__ import annotations

import itertools
import re
from typing import Iterable, Mapping, Sequence

from puma_cosim.master.model_description import ModelVariable
from puma_cosim.master.system import Connection


class Element(ModelVariable):
    """One element of an array variable: a scalar for the master, got and set through
    its whole ``array`` (value reference and type its own), at ``offset`` in the
    array's row-major serialization."""

    FIELDS = {**ModelVariable.FIELDS, "array": None, "offset": 0}


def size(var) -> int:
    """Number of values of ``var``: 1 for a scalar, the product of an array's dimensions."""
    n = 1
    for d in getattr(var, "shape", None) or ():
        n *= int(d)
    return n


def element_name(name: str, index: Sequence[int]) -> str:
    """``name[i,j,...]`` of the element at the 0-based ``index`` (shown 1-based); of a
    derivative ``der(x)`` or ``der(x,2)``, ``der(x[i])`` and ``der(x[i],2)``, as the
    structured naming convention writes it."""
    indices = f"[{','.join(str(i + 1) for i in index)}]"
    derivative = _DERIVATIVE.fullmatch(name)
    if derivative:
        return f"der({derivative['of']}{indices}{derivative['order'] or ''})"
    return name + indices


_DERIVATIVE = re.compile(r"der\((?P<of>.+?)(?P<order>,\s*\d+)?\)")


def _start_values(var) -> list[str | None]:
    """The array's start value of each element ('' none): the start attribute is the
    row-major list of every element's value (String and Binary arrays: the reader keeps
    the first ``<Start>`` only, so only a one-element array gets it)."""
    n = size(var)
    if var.start is None:
        return [None] * n
    if var.type in ("String", "Binary"):
        return [var.start] + [None] * (n - 1) if n == 1 else [None] * n
    tokens = str(var.start).split()
    return tokens if len(tokens) == n else [None] * n


def _elements(var) -> list[Element]:
    """The elements of the array ``var`` (an alias array's alias the canonical element)."""
    init = {name: getattr(var, name) for name in ModelVariable.FIELDS}
    starts = _start_values(var if var.alias is None else var.alias)
    out = []
    for offset, index in enumerate(itertools.product(*(range(int(d)) for d in var.shape))):
        out.append(Element(**{**init, "name": element_name(var.name, index),
                              "start": starts[offset], "shape": (), "dimensions": [],
                              "aliases": [], "alias": None},
                           array=var, offset=offset))
    return out


def expand(md):
    """Replace the array variables of the FMI 3.0 model description ``md`` (and their
    aliases) by their elements, in place, in order; ``md`` returned. A description
    without arrays (every FMI 2.0 one) is left alone; expanding twice changes nothing."""
    if not str(md.fmiVersion).startswith("3") or not any(v.dimensions for v in md.modelVariables):
        return md
    expanded, canonical = [], {}
    for var in md.modelVariables:
        if not var.dimensions:
            expanded.append(var)
            continue
        elements = _elements(var)
        if var.alias is None:
            canonical[id(var)] = elements
        else:
            for alias_element, element in zip(elements, canonical.get(id(var.alias), ())):
                alias_element.alias = element
        expanded += elements
    md.modelVariables[:] = expanded
    return md


def arrays_of(variables: Iterable) -> dict[str, list[Element]]:
    """``{array name: its elements}`` of the (expanded) ``variables``, canonical ones only."""
    found: dict[str, list[Element]] = {}
    for var in variables:
        if isinstance(var, Element) and var.alias is None:
            found.setdefault(var.array.name, []).append(var)
    return found


def element_connections(connections: Sequence[Connection],
                        variables: Mapping[str, Mapping[str, object]]) -> tuple[
                            list[Connection], list[str]]:
    """The connections with every whole-array connection replaced by one per element
    (both ends arrays of as many elements, paired in row-major order, the linear
    transformation kept), and the reasons of those that cannot be paired. ``variables``:
    ``{instance: {name: variable}}`` of the expanded descriptions."""
    out, problems = [], []
    for c in connections:
        ends = [_end(variables.get(inst, {}), name) for inst, name in
                ((c.start_element, c.start_connector), (c.end_element, c.end_connector))]
        if "unknown" in ends or ends == ["scalar", "scalar"]:
            out.append(c)       # validation names what is unknown
            continue
        source, target = ends
        if "scalar" in ends or len(source) != len(target):
            def count(end):
                return "a scalar" if end == "scalar" else f"an array of {len(end)} elements"
            problems.append(f"connection {c}: {c.source} is {count(source)} but {c.target} is "
                            f"{count(target)}")
            continue
        for s, t in zip(source, target):
            out.append(Connection(c.start_element, s, c.end_element, t, c.factor, c.offset))
    return out, problems


def _end(names: Mapping[str, object], name: str):
    """"scalar", "unknown", or the element names of the array ``name``."""
    if name in names:
        return "scalar"
    elements = [n for n, v in names.items() if isinstance(v, Element) and v.array.name == name]
    return elements or "unknown"


def canonical_connections(connections: Sequence[Connection],
                          variables: Mapping[str, Mapping[str, object]]) -> list[Connection]:
    """The connections with every ``<Alias>`` name replaced by the name of the variable
    (or element) it is an alias of, as the master wires them."""
    def name(inst: str, connector: str) -> str:
        var = variables.get(inst, {}).get(connector)
        alias_of = getattr(var, "alias", None)
        return alias_of.name if alias_of is not None else connector

    return [Connection(c.start_element, name(c.start_element, c.start_connector), c.end_element,
                       name(c.end_element, c.end_connector), c.factor, c.offset)
            for c in connections]


def array_type(name: str, types: Mapping[str, str]) -> str | None:
    """The type (in ``types``, by array name) of the array an element name ``a[i]``
    belongs to; None for a scalar name."""
    return types.get(name.split("[", 1)[0]) if "[" in name else None
