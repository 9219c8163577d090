"""An FMU's ``modelDescription.xml`` as the master reads it (FMI 2.0 and 3.0).

The master reads what it runs an FMU by: the interface (``<CoSimulation>`` and which
other interfaces there are), the default experiment, the simple types and every model
variable with its dimensions and aliases. The objects carry fmpy's attribute names
(``valueReference``, ``declaredType``, ...) and its readings of the text: the same
defaults for ``causality``, ``variability`` and ``initial`` (FMI 2.0.5 section 2.2.7,
FMI 3.0.2 section 2.4.7.4), attribute values as their text (``start``, ``min``,
``unit``), an FMI 3.0 ``<Alias>`` as a variable of its own whose ``alias`` is the
variable it names, the FMI 3.0 instantiation token as ``guid``;
``tests/master/test_model_description.py`` compares the two readings of every model
description the tests hold. Reading here takes ElementTree and plain objects: fmpy's
reader and its classes cost 85 ms of imports in every run's process. Validation against
the schema stays fmpy's, once per content (:mod:`puma_cosim.master.descriptions`).
"""
from __future__ import annotations

import copy
import os
import zipfile
from xml.etree import ElementTree

from puma_cosim.errors import CosimError


class Record:
    """Attributes by keyword, each defaulting to its value in :attr:`FIELDS` (``list``: a
    new empty list). Compared by identity."""

    FIELDS: dict = {}

    def __init__(self, **values):
        unknown = values.keys() - self.FIELDS.keys()
        if unknown:
            raise TypeError(f"{type(self).__name__} has no field {', '.join(sorted(unknown))}")
        for name, default in self.FIELDS.items():
            setattr(self, name, values[name] if name in values
                    else [] if default is list else default)

    def replace(self, **changes):
        """A copy with ``changes``."""
        unknown = changes.keys() - self.FIELDS.keys()
        if unknown:
            raise TypeError(f"{type(self).__name__} has no field {', '.join(sorted(unknown))}")
        new = copy.copy(self)
        for name, value in changes.items():
            setattr(new, name, value)
        return new

    def __repr__(self) -> str:
        shown = ", ".join(f"{k}={getattr(self, k)!r}" for k in ("name", "type")
                          if k in self.FIELDS)
        return f"{type(self).__name__}({shown})"


class Item(Record):
    """One item of an Enumeration type: ``value`` as its text."""

    FIELDS = {"name": None, "value": None, "description": None}


class SimpleType(Record):
    """A type definition: ``type`` the variable type it refines (``Real``, ``Float64``,
    ``Enumeration``, ...); an Enumeration's ``items``."""

    FIELDS = {"name": None, "type": None, "description": None, "quantity": None,
              "unit": None, "displayUnit": None, "min": None, "max": None, "items": list}


class Dimension(Record):
    """An FMI 3.0 ``<Dimension>``: a fixed size ``start``, or the ``valueReference`` of
    the constant or structural parameter that gives it (``variable``)."""

    FIELDS = {"start": None, "valueReference": None, "variable": None}


class VariableAlias(Record):
    """An FMI 3.0 ``<Alias>`` of a variable."""

    FIELDS = {"name": None, "description": None, "displayUnit": None}


class ModelVariable(Record):
    """One model variable: ``type`` the element's name (``Real`` ... in FMI 2.0, ``Float64``
    ... in FMI 3.0), ``shape`` its dimensions' sizes (``()`` for a scalar), ``alias`` the
    variable an FMI 3.0 ``<Alias>`` names."""

    FIELDS = {"name": None, "valueReference": None, "type": None, "description": None,
              "causality": None, "variability": None, "initial": None, "start": None,
              "declaredType": None, "quantity": None, "unit": None, "displayUnit": None,
              "min": None, "max": None, "dimensions": list, "shape": (), "aliases": list,
              "alias": None}


class Interface(Record):
    """``<CoSimulation>``, ``<ModelExchange>`` or ``<ScheduledExecution>``."""

    FIELDS = {"modelIdentifier": None, "needsExecutionTool": False,
              "canHandleVariableCommunicationStepSize": False,
              "canGetAndSetFMUstate": False, "hasEventMode": False}


class DefaultExperiment(Record):
    """``<DefaultExperiment>``: each time [s] as its text, None where not given."""

    FIELDS = {"startTime": None, "stopTime": None, "tolerance": None, "stepSize": None}


class ModelDescription(Record):
    """The parts of ``modelDescription.xml`` the master uses."""

    FIELDS = {"fmiVersion": None, "modelName": None, "guid": None, "description": None,
              "coSimulation": None, "modelExchange": None, "scheduledExecution": None,
              "defaultExperiment": None, "typeDefinitions": list, "modelVariables": list}


class ModelDescriptionError(CosimError, ValueError):
    """A model description the master cannot read (what and where in its message)."""


_FMI2_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
_FMI3_TYPES = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
               "Int64", "UInt64", "Boolean", "String", "Binary", "Enumeration", "Clock")
_FMI3_DEFINITIONS = tuple(kind + "Type" for kind in _FMI3_TYPES if kind != "Clock")
"""The FMI 3.0 type definitions read (as fmpy: not ``<ClockType>``, which the master does
not use)."""
_FLOATS = ("Real", "Float32", "Float64")
_PARAMETERS = ("parameter", "calculatedParameter", "structuralParameter")
_INITIAL = {   # variability -> causality -> initial when not given (FMI 2.0.5 section 2.2.7)
    "constant": {"output": "exact", "local": "exact"},
    "fixed": {"structuralParameter": "exact", "parameter": "exact",
              "calculatedParameter": "calculated", "local": "calculated"},
    "tunable": {"structuralParameter": "exact", "parameter": "exact",
                "calculatedParameter": "calculated", "local": "calculated"},
    "discrete": {"input": "exact", "output": "calculated", "local": "calculated"},
    "continuous": {"input": "exact", "output": "calculated", "local": "calculated",
                   "independent": None},
}


def read(fmu: str | os.PathLike) -> ModelDescription:
    """The model description of an FMU archive, of an extracted FMU's folder or of an
    XML file; ModelDescriptionError for one the master cannot read."""
    path = os.fspath(fmu)
    if os.path.isdir(path):
        path = os.path.join(path, "modelDescription.xml")
    if path.lower().endswith(".xml"):
        with open(path, "rb") as file:
            return parse(file.read())
    with zipfile.ZipFile(path) as archive:
        return parse(archive.read("modelDescription.xml"))


def parse(text: bytes) -> ModelDescription:
    """The model description in the XML ``text``."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise ModelDescriptionError(f"modelDescription.xml: {error}") from None
    version = root.get("fmiVersion") or ""
    if version != "2.0" and not version.startswith("3."):
        raise ModelDescriptionError(f"unsupported FMI version: {version or '(none)'}")
    fmi3 = version.startswith("3.")
    md = ModelDescription(fmiVersion=version, modelName=root.get("modelName"),
                          guid=root.get("instantiationToken" if fmi3 else "guid"),
                          description=root.get("description"))
    for tag, attribute in (("CoSimulation", "coSimulation"), ("ModelExchange", "modelExchange"),
                           ("ScheduledExecution", "scheduledExecution")):
        element = root.find(tag)
        if element is not None:
            setattr(md, attribute, _interface(element, fmi3))
    experiment = root.find("DefaultExperiment")
    if experiment is not None:
        md.defaultExperiment = DefaultExperiment(**{
            name: experiment.get(name) for name in DefaultExperiment.FIELDS})
    types = {None: None}
    for simple in _type_definitions(root, fmi3):
        md.typeDefinitions.append(simple)
        types[simple.name] = simple
    variables = root.find("ModelVariables")
    for element in variables if variables is not None else ():
        if element.get("name") is not None:
            md.modelVariables.append(_variable(element, fmi3, types))
    _resolve_dimensions(md.modelVariables)
    if fmi3:
        md.modelVariables += [var.replace(name=alias.name, alias=var, aliases=[],
                                          description=alias.description or var.description,
                                          displayUnit=alias.displayUnit or var.displayUnit)
                              for var in md.modelVariables for alias in var.aliases]
    return md


def _flag(element, name: str) -> bool:
    return element.get(name) in ("true", "1")


def _interface(element, fmi3: bool) -> Interface:
    state = "canGetAndSetFMUState" if fmi3 else "canGetAndSetFMUstate"  # FMI 3.0 spells it so
    return Interface(modelIdentifier=element.get("modelIdentifier"),
                     needsExecutionTool=_flag(element, "needsExecutionTool"),
                     canHandleVariableCommunicationStepSize=_flag(
                         element, "canHandleVariableCommunicationStepSize"),
                     canGetAndSetFMUstate=_flag(element, state),
                     hasEventMode=_flag(element, "hasEventMode"))


def _type_definitions(root, fmi3: bool):
    """The ``<SimpleType>`` (FMI 2.0) or ``<Float64Type>``, ... (FMI 3.0) definitions."""
    for definition in root.iterfind("TypeDefinitions/*"):
        if fmi3:
            if definition.tag not in _FMI3_DEFINITIONS:
                continue
            body, kind = definition, definition.tag[:-len("Type")]
        else:
            if definition.tag != "SimpleType" or len(definition) == 0:
                continue
            body, kind = definition[0], definition[0].tag
        yield SimpleType(name=definition.get("name"), type=kind,
                         description=definition.get("description"),
                         quantity=body.get("quantity"), unit=body.get("unit"),
                         displayUnit=body.get("displayUnit"), min=body.get("min"),
                         max=body.get("max"),
                         items=[Item(name=item.get("name"), value=item.get("value"),
                                     description=item.get("description"))
                                for item in body.iterfind("Item")])


def _variable(element, fmi3: bool, types: dict) -> ModelVariable:
    """One ``<ScalarVariable>`` (FMI 2.0) or typed variable element (FMI 3.0)."""
    name = element.get("name")
    try:
        vr = int(element.get("valueReference"))
    except (TypeError, ValueError):
        raise ModelDescriptionError(f"variable '{name}': valueReference "
                                    f"{element.get('valueReference')!r} is no integer") from None
    if fmi3:
        body, kind = element, element.tag
        if kind not in _FMI3_TYPES:
            raise ModelDescriptionError(f"variable '{name}': unknown type <{kind}>")
    else:
        body = next((child for child in element if child.tag in _FMI2_TYPES), None)
        if body is None:
            raise ModelDescriptionError(f"variable '{name}': no type element")
        kind = body.tag
    declared = body.get("declaredType")
    if declared not in types:
        raise ModelDescriptionError(f"variable '{name}' has declaredType=\"{declared}\", "
                                    "which is not defined")
    causality = element.get("causality", "local")
    var = ModelVariable(name=name, valueReference=vr, type=kind,
                        description=element.get("description"), causality=causality,
                        variability=element.get("variability")
                        or _variability(kind, causality, fmi3),
                        declaredType=types[declared])
    if fmi3 and kind in ("String", "Binary"):
        start = element.find("Start")
        var.start = start.get("value") if start is not None else None
    else:
        var.start = body.get("start")
    if kind in _FLOATS:
        var.unit, var.displayUnit = body.get("unit"), body.get("displayUnit")
    if kind in _FLOATS or kind == "Enumeration" or kind.startswith(("Int", "UInt")):
        var.quantity, var.min, var.max = body.get("quantity"), body.get("min"), body.get("max")
    var.initial = element.get("initial")
    if var.initial is None:
        try:
            var.initial = _INITIAL[var.variability][causality]
        except KeyError:
            raise ModelDescriptionError(
                f"variable '{name}' has causality=\"{causality}\" with variability="
                f"\"{var.variability}\", which FMI does not allow") from None
    for dimension in element.iterfind("Dimension"):
        start, ref = dimension.get("start"), dimension.get("valueReference")
        var.dimensions.append(Dimension(start=int(start) if start is not None else None,
                                        valueReference=int(ref) if ref is not None else None))
    var.aliases = [VariableAlias(name=alias.get("name"), description=alias.get("description"),
                                 displayUnit=alias.get("displayUnit"))
                   for alias in element.iterfind("Alias")]
    return var


def _variability(kind: str, causality: str, fmi3: bool) -> str:
    """``variability`` when not given: continuous in FMI 2.0; in FMI 3.0 fixed for
    parameters, continuous for other floats, else discrete."""
    if not fmi3:
        return "continuous"
    if causality in _PARAMETERS:
        return "fixed"
    return "continuous" if kind in ("Float32", "Float64") else "discrete"


def _resolve_dimensions(variables: list[ModelVariable]) -> None:
    """Each variable's ``shape``: a dimension's ``start``, or the start value of the
    variable its value reference names."""
    by_vr = {var.valueReference: var for var in variables}
    for var in variables:
        shape = []
        for dimension in var.dimensions:
            if dimension.start is None:
                dimension.variable = by_vr.get(dimension.valueReference)
                if dimension.variable is None or dimension.variable.start is None:
                    raise ModelDescriptionError(
                        f"variable '{var.name}': a dimension names value reference "
                        f"{dimension.valueReference}, which gives no size")
                shape.append(int(dimension.variable.start))
            else:
                shape.append(dimension.start)
        var.shape = tuple(shape)
