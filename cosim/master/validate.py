"""Check a :class:`~puma_cosim.master.ssp.System` against its FMUs' model descriptions
(FMI 2.0 and 3.0, arrays as their elements), reporting every problem."""
from __future__ import annotations

import difflib
import zipfile
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

from puma_cosim.errors import one_line
from puma_cosim.master import arrays, fmi_library, kinds
from puma_cosim.master.fmi import Backend, FmuFiles, FmuFileError, binaries_folder, fmi_version
from puma_cosim.master.fmi3 import STRUCTURAL_PARAMETER, unsupported
from puma_cosim.master.system import System, Value

ERROR = "error"
WARNING = "warning"
EXCHANGE_TYPES = ("Real", "Integer", "Boolean", "Enumeration", *kinds.FMI3_NUMERIC)
"""Variable types the master can exchange through connections (FMI 2.0's and 3.0's)."""


@dataclass(frozen=True)
class Problem:
    """One finding; ``message`` names ``instance.variable`` where one is concerned."""

    severity: str
    message: str

    def __str__(self) -> str:  # one line, even for names with line breaks
        return f"{self.severity}: {one_line(self.message)}"


def read_model_descriptions(system: System, backend: Backend | None = None) -> dict:
    """``{instance: ModelDescription}`` from ``backend`` (default: the FMU files);
    each FMU file is read once.

    Raises
    ------
    FmuFileError
        an FMU file is missing, not a zip, or has no readable modelDescription.xml
        (the message names the instance and the file).
    """
    backend = backend or FmuFiles()
    out = {}
    for name, fmu in system.components.items():
        try:
            out[name] = arrays.expand(backend.model_description(fmu))
        except FmuFileError as error:
            raise FmuFileError(f"instance '{name}': {error}") from None
    return out


def _suggest(name: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _missing_binary(fmu, md) -> str | None:
    """What is missing if the FMU archive ``fmu`` has no binary for this platform (FMI
    2.0.5 section 2.3, FMI 3.0.2 section 2.5.1.4:
    ``binaries/<platform>/<modelIdentifier>.<ext>``), else None."""
    path = Path(fmu) if fmu is not None else None
    if path is None or not path.is_file() or not zipfile.is_zipfile(path):
        return None           # not an FMU file on disk (a test backend's model)
    member = (f"{binaries_folder(fmi_version(md))}{md.coSimulation.modelIdentifier}"
              f"{fmi_library.EXTENSION}")
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    if member in names:
        return None
    platforms = sorted({n.split("/")[1] for n in names
                        if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1]})
    has = f"it has binaries for {', '.join(platforms)}" if platforms else "it has no binaries"
    return f"{path.name} has no {member} for this platform ({has})"


def enumeration_items(var) -> dict[str, int]:
    """Item name -> value of an Enumeration variable's declared type ({} if it has none)."""
    items = getattr(getattr(var, "declaredType", None), "items", None) or ()
    return {item.name: int(item.value) for item in items}


def _misfit(var, value: Value) -> str | None:
    """Why ``value`` cannot be ``var``'s start value, or None.

    An Enumeration takes an item name (SSP 1.0 ``ssv:Enumeration``) or, as an
    extension, an item's integer value; a Binary bytes or a string of hexadecimal
    digits; an integer must lie in its type's range.
    """
    kind = var.type
    if kind in ("Real", "Float64", "Float32"):
        fits = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif kind in kinds.INTEGER_RANGES:
        fits = isinstance(value, int) and not isinstance(value, bool)
        low, high = kinds.INTEGER_RANGES[kind]
        if fits and not low <= value <= high:
            return f"{value!r} does not fit type {kind} ({low} to {high})"
    elif kind == "Enumeration":
        items = enumeration_items(var)
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            fits = False
        elif not items or (value in items if isinstance(value, str) else value in items.values()):
            return None
        else:
            listed = ", ".join(f"'{n}' ({v})" for n, v in items.items())
            hint = _suggest(value, items) if isinstance(value, str) else ""
            return f"{value!r} is not an item of {var.declaredType.name}: {listed}{hint}"
    elif kind == "Boolean":
        fits = isinstance(value, bool)
    elif kind == "Binary":
        fits = isinstance(value, (bytes, bytearray)) or (isinstance(value, str) and _hex(value))
    else:
        fits = isinstance(value, str)
    if not fits:
        return f"{value!r} does not fit type {kind}"
    if kind in ("Real", "Float64", "Float32") or kind in kinds.INTEGER_RANGES:
        # FMI 2.0.5 2.2.7, FMI 3.0.2 2.4.7.5: min <= value <= max
        for bound, below, word in ((var.min, True, "minimum"), (var.max, False, "maximum")):
            if bound not in (None, "") and (value < float(bound) if below else value > float(bound)):
                return (f"{value!r} is {'below' if below else 'above'} its {word} {bound} "
                        "(declared by the FMU)")
    return None


def _hex(text: str) -> bool:
    try:
        bytes.fromhex(text)
    except ValueError:
        return False
    return True


def _runnable(name: str, md) -> str | None:
    """Why instance ``name``'s FMU cannot run here (version, interface), or None."""
    version = fmi_version(md)
    if version == 2:
        return None if md.coSimulation is not None else \
            f"instance '{name}': not an FMI 2.0 co-simulation FMU"
    if version == 3:
        why = unsupported(md)
        return None if why is None else f"instance '{name}': {why}"
    return (f"instance '{name}': an FMI {md.fmiVersion} FMU; this master runs FMI 2.0 and 3.0 "
            "Co-Simulation FMUs")


def validate(system: System, model_descriptions: Mapping | None = None,
             overrides: Mapping[str, Value] | None = None) -> list[Problem]:
    """Every problem of ``system``, errors and warnings.

    Parameters
    ----------
    system : the system to check
    model_descriptions : ``{instance: ModelDescription}``; read from the FMUs if None
    overrides : extra start values ``{"instance.variable": value}`` to check like bindings

    Returns
    -------
    list of Problem
        errors: unknown instance or variable (with a close-match suggestion), type
        mismatch or a connection that would lose information (kinds), an output or
        non-input as connection target, a non-output as source, an input with two
        drivers, an unsettable or mistyped start value (a structural parameter, an
        integer out of its type's range), an FMU the master does not run (a non
        co-simulation one, FMI 3.0 with clocks), an FMI 3.0 array connected in part or
        to what is not an array of its size, an SSP connector that does not declare
        its variable; warnings: unconnected inputs without a start value in the system
        (a bound start value says the input is meant to stay constant).
    """
    mds = read_model_descriptions(system) if model_descriptions is None else model_descriptions
    problems: list[Problem] = []
    err = lambda msg: problems.append(Problem(ERROR, msg))  # noqa: E731
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in mds.items()}
    versions = {name: fmi_version(md) for name, md in mds.items()}

    for name, md in mds.items():
        if "." in name:
            err(f"instance name '{name}' contains '.', which 'instance.variable' names forbid")
        if (why := _runnable(name, md)) is not None:
            err(why)
        elif (missing := _missing_binary(system.components.get(name), md)) is not None:
            err(f"instance '{name}': {missing}")

    def lookup(instance: str, variable: str, role: str):
        if instance not in variables:
            err(f"{role} '{instance}.{variable}': unknown instance '{instance}'"
                + _suggest(instance, variables))
            return None
        var = variables[instance].get(variable)
        elements = array_names[instance].get(variable)
        if var is None and elements and not role.startswith("connection"):
            err(f"{role} for {instance}.{variable}: an array of {len(elements)} elements; "
                f"give its elements ({elements[0].name}, ...) their values")
        elif var is None and not elements:
            err(f"{role} '{instance}.{variable}': instance '{instance}' has no variable "
                f"'{variable}'" + _suggest(variable, variables[instance]))
        return var

    array_names = {name: arrays.arrays_of(vars_.values()) for name, vars_ in variables.items()}
    for name, declared in system.connectors.items():
        for connector, con in declared.items():
            if name in variables:
                why = _connector_misfit(con, versions[name], variables[name].get(connector),
                                        array_names[name].get(connector))
                if why:
                    err(f"connector {name}.{connector}: {why}")
    connections, unpaired = arrays.element_connections(system.connections, variables)
    for problem in unpaired:
        err(problem)
    drivers: dict[str, list[str]] = defaultdict(list)
    for c in connections:
        src = lookup(c.start_element, c.start_connector, "connection source")
        dst = lookup(c.end_element, c.end_connector, "connection target")
        target = c.target if dst is None else f"{c.end_element}.{_canonical(dst).name}"
        drivers[target].append(c.source)
        if src is not None and src.causality != "output":
            err(f"connection {c}: source {c.source} is an {src.causality}, not an output")
        if dst is not None and dst.causality != "input":
            what = "output connected to output" if dst.causality == "output" else \
                f"target is a {dst.causality}, not an input"
            err(f"connection {c}: {what} ({c.target})")
        if src is None or dst is None:
            continue
        ends = (versions[c.start_element], src.type), (versions[c.end_element], dst.type)
        mismatch = kinds.connection_problem(*ends, enumeration_items(src).values())
        if mismatch is not None:
            tag = ["", ""] if ends[0][0] == ends[1][0] else \
                [f" (FMI {v}.0)" for v, _ in ends]
            err(f"connection {c}: type mismatch, {c.source} is {src.type}{tag[0]} but "
                f"{c.target} is {dst.type}{tag[1]}" + (f": {mismatch}" if mismatch else ""))
        elif not kinds.exchangeable(*ends[0]):
            err(f"connection {c}: {src.type} connections are not supported")
        elif (c.factor, c.offset) != (1.0, 0.0) and not all(
                kinds.storage(*end) == "Float64" for end in ends):
            err(f"connection {c}: a linear transformation needs Real variables "
                "(Float64 in FMI 3.0)")

    for target, sources in drivers.items():
        if len(sources) > 1:
            err(f"input {target} has {len(sources)} drivers: {', '.join(sources)}")

    for name, vars_ in variables.items():
        inputs = [v for v in vars_.values() if v.causality == "input" and _canonical(v) is v]
        bound = system.parameters.get(name, {})
        loose = [v for v in inputs if f"{name}.{v.name}" not in drivers and v.name not in bound]
        for array, elements in arrays.arrays_of(inputs).items():
            free = [e for e in elements if f"{name}.{e.name}" not in drivers]
            if free and len(free) < len(elements):
                err(f"input array {name}.{array}: {', '.join(e.name for e in free)} "
                    f"{'is' if len(free) == 1 else 'are'} not connected, the other elements "
                    "are: FMI 3.0 sets an array whole, so connect every element or none")
            if all(e in loose for e in elements):      # one warning for the array
                loose = [v for v in loose if v not in elements]
                problems.append(Problem(WARNING, f"input {name}.{array} ({len(elements)} "
                                                 "elements) is not connected; it keeps its "
                                                 "start value"))
        for var in loose:
            problems.append(Problem(WARNING, f"input {name}.{var.name} is not connected; "
                                             f"it keeps its start value"))

    starts = [(inst, var, value, "start value") for inst, values in system.parameters.items()
              for var, value in values.items()]
    for full, value in (overrides or {}).items():
        inst, _, var = full.partition(".")
        starts.append((inst, var, value, "override"))
    for inst, var_name, value, role in starts:
        var = lookup(inst, var_name, role)
        if var is None:
            continue
        settable = var.causality in ("parameter", "input") or var.initial in ("exact", "approx") \
            or (var.initial is None and var.start is not None)
        if var.variability == "constant":
            err(f"{role} for {inst}.{var_name}: a constant (variability constant) cannot be set")
        elif var.causality == "independent":
            err(f"{role} for {inst}.{var_name}: the independent variable cannot be set")
        elif var.causality == "structuralParameter":
            err(f"{role} for {inst}.{var_name}: {STRUCTURAL_PARAMETER}")
        elif not settable:
            err(f"{role} for {inst}.{var_name}: a variable of causality {var.causality} "
                "cannot be set")
        elif not kinds.access(versions[inst], var.type):
            err(f"{role} for {inst}.{var_name}: {var.type} variables cannot be set")
        elif (why := _misfit(var, value)) is not None:
            err(f"{role} for {inst}.{var_name}: {why}")
        elif f"{inst}.{var_name}" in drivers:
            problems.append(Problem(WARNING, f"{role} for {inst}.{var_name}: a connected input; "
                                             f"{drivers[f'{inst}.{var_name}'][0]} sets it at "
                                             "initialization, so this value has no effect"))
    return problems


def _value_type(version: int | None, var_type: str) -> str:
    """The SSP 2.0 value type of an FMI (or, version None, SSP) type: Real is Float64,
    Integer Int32 (SSP 2.0 section 4.5.1)."""
    return {"Real": "Float64", "Integer": "Int32"}.get(var_type, var_type)


def _connector_misfit(con, version: int, var, elements) -> str | None:
    """Why an SSP connector does not declare the FMU's variable (SSP 2.0 section 5.2.1:
    its name, kind, type and dimensions must match), or None."""
    if var is None and elements:
        var = elements[0].array
    if var is None:
        return "the FMU has no variable of that name"
    if con.kind not in (None, "unspecified") and con.kind != var.causality:
        return f"declared of kind {con.kind}, but the FMU's variable has causality {var.causality}"
    if con.type is not None and _value_type(None, con.type) != _value_type(version, var.type):
        return f"declared as {con.type}, but the FMU's variable is {var.type}"
    shape = tuple(getattr(var, "shape", None) or ())
    if con.shape and (len(con.shape) != len(shape) or any(
            d is not None and d != n for d, n in zip(con.shape, shape))):
        dims = "x".join("?" if d is None else str(d) for d in con.shape)
        return (f"declared with dimensions {dims}, but the FMU's variable is "
                + ("a scalar" if not shape else "an array of " + "x".join(map(str, shape))))
    return None


def _canonical(var):
    """The variable an FMI 3.0 alias names (``var`` itself if it is none)."""
    return getattr(var, "alias", None) or var
