"""An FMI 3.0 model description from an FMI 2.0 one: the same variables, for the 3.0 FMUs.

:func:`fmi3_model_description` turns a completed FMI 2.0 ``modelDescription.xml``
(:func:`puma_cosim.building.builder.complete_model_description`) into FMI 3.0 (FMI 3.0.2
section 2.4): the GUID becomes the ``instantiationToken``; every ``ScalarVariable``
becomes a typed variable (Real -> Float64, Integer -> Int32, Boolean, String; the FMUs
have no Enumeration) with the same name, value reference, description, causality,
variability, initial, unit, range and start (a String's start as a ``Start`` element);
one independent variable ``time`` is added with a value reference after all others;
``ModelStructure`` names value references instead of indices; the ``CoSimulation``
capability flags say what the FMU does in 3.0: FMUstates and their serialization yes,
event mode, intermediate update and early return no. Units, log categories and the
default experiment carry over unchanged.
"""
from __future__ import annotations

from xml.etree import ElementTree as ET

from puma_cosim.building import BuildError

TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
"""FMI 2.0 variable type -> FMI 3.0 variable type."""

_VARIABLE_ATTRIBUTES = ("name", "valueReference", "description", "causality", "variability",
                        "initial", "canHandleMultipleSetPerTimeInstant")
_TYPED_ATTRIBUTES = ("declaredType", "quantity", "unit", "displayUnit", "relativeQuantity",
                     "min", "max", "nominal", "unbounded", "start")
_CAPABILITIES = {   # FMI 2.0 CoSimulation attribute -> its FMI 3.0 name, where it has one
    "modelIdentifier": "modelIdentifier",
    "needsExecutionTool": "needsExecutionTool",
    "canBeInstantiatedOnlyOncePerProcess": "canBeInstantiatedOnlyOncePerProcess",
    "canGetAndSetFMUstate": "canGetAndSetFMUState",
    "canSerializeFMUstate": "canSerializeFMUState",
    "canHandleVariableCommunicationStepSize": "canHandleVariableCommunicationStepSize",
    "maxOutputDerivativeOrder": "maxOutputDerivativeOrder",
}
_FMI3_ONLY = {"providesIntermediateUpdate": "false", "canReturnEarlyAfterIntermediateUpdate": "false",
              "hasEventMode": "false", "providesEvaluateDiscreteStates": "false"}


def fmi3_model_description(xml: bytes) -> tuple[bytes, int]:
    """``(the FMI 3.0 model description, the value reference of time)`` of the FMI 2.0
    model description ``xml`` (module docstring); BuildError for what has no 3.0 form here."""
    old = ET.fromstring(xml)
    if old.get("fmiVersion") != "2.0" or old.find("CoSimulation") is None:
        raise BuildError("an FMI 3.0 model description is made from an FMI 2.0 co-simulation one "
                         f"(this is fmiVersion {old.get('fmiVersion')!r})")
    if old.find("ModelExchange") is not None or old.find("TypeDefinitions") is not None:
        raise BuildError("Model Exchange and type definitions have no FMI 3.0 form here")
    root = ET.Element("fmiModelDescription", {"fmiVersion": "3.0"})
    for key in ("modelName", "description", "author", "version", "copyright", "license",
                "generationTool", "generationDateAndTime", "variableNamingConvention"):
        if old.get(key) is not None:
            root.set(key, old.get(key))
    root.set("instantiationToken", old.get("guid"))
    cs = old.find("CoSimulation")
    ET.SubElement(root, "CoSimulation", {**{new: cs.get(key) for key, new in _CAPABILITIES.items()
                                           if cs.get(key) is not None}, **_FMI3_ONLY})
    units = old.find("UnitDefinitions")
    if units is None:
        units = ET.Element("UnitDefinitions")
    if not any(unit.get("name") == "s" for unit in units):     # the unit of time
        ET.SubElement(ET.SubElement(units, "Unit", name="s"), "BaseUnit", s="1")
    root.append(units)
    for name in ("LogCategories", "DefaultExperiment"):
        if old.find(name) is not None:
            root.append(old.find(name))
    variables = old.find("ModelVariables").findall("ScalarVariable")
    references = [int(sv.get("valueReference")) for sv in variables]
    if len(set(references)) != len(references):
        raise BuildError("value references must be unique across types for FMI 3.0")
    time_vr = max(references, default=-1) + 1
    new_variables = ET.SubElement(root, "ModelVariables")
    ET.SubElement(new_variables, "Float64", name="time", valueReference=str(time_vr),
                  causality="independent", variability="continuous",
                  description="simulation time", unit="s")
    for sv in variables:
        new_variables.append(_variable(sv))
    root.append(_structure(old.find("ModelStructure"), references))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True), time_vr


def _variable(sv: ET.Element) -> ET.Element:
    """A ScalarVariable as an FMI 3.0 typed variable."""
    typed = sv[0]
    if typed.tag not in TYPES:
        raise BuildError(f"variable {sv.get('name')!r}: {typed.tag} has no FMI 3.0 form here")
    if typed.get("derivative") is not None or typed.get("reinit") is not None:
        raise BuildError(f"variable {sv.get('name')!r}: derivative and reinit are not converted")
    var = ET.Element(TYPES[typed.tag], {k: sv.get(k) for k in _VARIABLE_ATTRIBUTES
                                        if sv.get(k) is not None})
    for key in _TYPED_ATTRIBUTES:
        value = typed.get(key)
        if value is None:
            continue
        if typed.tag == "String" and key == "start":
            ET.SubElement(var, "Start", value=value)
        else:
            var.set(key, value)
    return var


def _structure(old: ET.Element, references: list[int]) -> ET.Element:
    """ModelStructure by value reference (FMI 2.0 names ModelVariables by 1-based index)."""
    def vr(index: str) -> str:
        return str(references[int(index) - 1])

    new = ET.Element("ModelStructure")
    for group, tag in (("Outputs", "Output"), ("Derivatives", "ContinuousStateDerivative"),
                       ("InitialUnknowns", "InitialUnknown")):
        found = old.find(group)
        for unknown in (found if found is not None else ()):
            element = ET.SubElement(new, tag, valueReference=vr(unknown.get("index")))
            if unknown.get("dependencies") is not None:
                element.set("dependencies", " ".join(vr(i) for i in unknown.get("dependencies").split()))
                if unknown.get("dependenciesKind") is not None:
                    element.set("dependenciesKind", unknown.get("dependenciesKind"))
    return new
