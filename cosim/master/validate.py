"""Check a :class:`~puma_cosim.master.ssp.System` against its FMUs' model descriptions, reporting every problem."""
from __future__ import annotations

import difflib
import zipfile
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

from puma_cosim.errors import one_line
from puma_cosim.master.fmi import Backend, FmuFiles, FmuFileError
from puma_cosim.master.system import System, Value

ERROR = "error"
WARNING = "warning"
EXCHANGE_TYPES = ("Real", "Integer", "Boolean", "Enumeration")
"""Variable types the master can exchange through connections."""


@dataclass(frozen=True)
class Problem:
    """One finding; ``message`` names ``instance.variable`` where one is concerned."""

    severity: str
    message: str

    def __str__(self) -> str:  # one line, even for names with line breaks
        return f"{self.severity}: {one_line(self.message)}"


def read_model_descriptions(system: System, backend: Backend | None = None) -> dict:
    """``{instance: fmpy ModelDescription}`` from ``backend`` (default: the FMU files);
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
            out[name] = backend.model_description(fmu)
        except FmuFileError as error:
            raise FmuFileError(f"instance '{name}': {error}") from None
    return out


def _suggest(name: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _missing_binary(fmu, md) -> str | None:
    """What is missing if the FMU archive ``fmu`` has no binary for this platform (FMI
    2.0.5 section 2.3: ``binaries/<platform>/<modelIdentifier>.<ext>``), else None."""
    import fmpy

    path = Path(fmu) if fmu is not None else None
    if path is None or not path.is_file() or not zipfile.is_zipfile(path):
        return None           # not an FMU file on disk (a test backend's model)
    member = (f"binaries/{fmpy.platform}/{md.coSimulation.modelIdentifier}"
              f"{fmpy.sharedLibraryExtension}")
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
    extension, an item's integer value.
    """
    kind = var.type
    if kind == "Real":
        fits = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif kind == "Integer":
        fits = isinstance(value, int) and not isinstance(value, bool)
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
    else:
        fits = isinstance(value, str)
    if not fits:
        return f"{value!r} does not fit type {kind}"
    if kind in ("Real", "Integer"):               # FMI 2.0.5 2.2.7: min <= value <= max
        for bound, below, word in ((var.min, True, "minimum"), (var.max, False, "maximum")):
            if bound not in (None, "") and (value < float(bound) if below else value > float(bound)):
                return (f"{value!r} is {'below' if below else 'above'} its {word} {bound} "
                        "(declared by the FMU)")
    return None


def validate(system: System, model_descriptions: Mapping | None = None,
             overrides: Mapping[str, Value] | None = None) -> list[Problem]:
    """Every problem of ``system``, errors and warnings.

    Parameters
    ----------
    system : the system to check
    model_descriptions : ``{instance: fmpy ModelDescription}``; read from the FMUs if None
    overrides : extra start values ``{"instance.variable": value}`` to check like bindings

    Returns
    -------
    list of Problem
        errors: unknown instance or variable (with a close-match suggestion), type
        mismatch, an output or non-input as connection target, a non-output as source,
        an input with two drivers, an unsettable or mistyped start value, a non
        co-simulation FMU; warnings: unconnected inputs without a start value in the
        system (a bound start value says the input is meant to stay constant).
    """
    mds = read_model_descriptions(system) if model_descriptions is None else model_descriptions
    problems: list[Problem] = []
    err = lambda msg: problems.append(Problem(ERROR, msg))  # noqa: E731
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in mds.items()}

    for name, md in mds.items():
        if "." in name:
            err(f"instance name '{name}' contains '.', which 'instance.variable' names forbid")
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            err(f"instance '{name}': not an FMI 2.0 co-simulation FMU")
        elif (missing := _missing_binary(system.components.get(name), md)) is not None:
            err(f"instance '{name}': {missing}")

    def lookup(instance: str, variable: str, role: str):
        if instance not in variables:
            err(f"{role} '{instance}.{variable}': unknown instance '{instance}'"
                + _suggest(instance, variables))
            return None
        var = variables[instance].get(variable)
        if var is None:
            err(f"{role} '{instance}.{variable}': instance '{instance}' has no variable "
                f"'{variable}'" + _suggest(variable, variables[instance]))
        return var

    drivers: dict[str, list[str]] = defaultdict(list)
    for c in system.connections:
        src = lookup(c.start_element, c.start_connector, "connection source")
        dst = lookup(c.end_element, c.end_connector, "connection target")
        drivers[c.target].append(c.source)
        if src is not None and src.causality != "output":
            err(f"connection {c}: source {c.source} is an {src.causality}, not an output")
        if dst is not None and dst.causality != "input":
            what = "output connected to output" if dst.causality == "output" else \
                f"target is a {dst.causality}, not an input"
            err(f"connection {c}: {what} ({c.target})")
        if src is None or dst is None:
            continue
        if src.type != dst.type:
            err(f"connection {c}: type mismatch, {c.source} is {src.type} but {c.target} is {dst.type}")
        elif src.type not in EXCHANGE_TYPES:
            err(f"connection {c}: {src.type} connections are not supported")
        elif (c.factor, c.offset) != (1.0, 0.0) and src.type != "Real":
            err(f"connection {c}: a linear transformation needs Real variables")

    for target, sources in drivers.items():
        if len(sources) > 1:
            err(f"input {target} has {len(sources)} drivers: {', '.join(sources)}")

    for name, vars_ in variables.items():
        for var in vars_.values():
            bound = var.name in system.parameters.get(name, {})
            if var.causality == "input" and f"{name}.{var.name}" not in drivers and not bound:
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
        elif not settable:
            err(f"{role} for {inst}.{var_name}: a variable of causality {var.causality} "
                "cannot be set")
        elif (why := _misfit(var, value)) is not None:
            err(f"{role} for {inst}.{var_name}: {why}")
        elif f"{inst}.{var_name}" in drivers:
            problems.append(Problem(WARNING, f"{role} for {inst}.{var_name}: a connected input; "
                                             f"{drivers[f'{inst}.{var_name}'][0]} sets it at "
                                             "initialization, so this value has no effect"))
    return problems
