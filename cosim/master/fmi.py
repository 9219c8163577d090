"""The FMI layer: statuses, the error of a failed call, callbacks, one FMU instance.

:class:`Instance` is one FMU instance seen through its raw FMI 2.0 functions (typed
ctypes functions, as FMPy's ``fmpy.fmi2`` binds them). It knows its state
(:mod:`puma_cosim.master.fmi_rules`) from the answers of the calls made through it, and
refuses to make a call the rules forbid in that state. Where instances come from is a
:class:`Backend`: :class:`FmuFiles` extracts FMU archives and loads their binaries;
the master's tests give the master in-memory instances instead.
"""
from __future__ import annotations

import ctypes
import json
import logging
import shutil
import sys
import zipfile
from ctypes import byref, c_double, c_int, c_uint
from enum import IntEnum
from pathlib import Path
from typing import Callable, Protocol, Sequence

import fmpy
from fmpy import calloc, extract, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from puma_cosim.errors import CosimError
from puma_cosim.files import temporary_folder
from puma_cosim.master import fmi_rules
from puma_cosim.master.fmi_rules import State
from puma_cosim.master.fmu_process import fmu_process
from puma_cosim.master.system import Value

LogCallback = Callable[[str, str, str, str], None]
"""``log(instance, status, category, message)``; status is ``OK``, ``WARNING``, ..."""

# exchange kind -> (ctypes element, FMI getter, FMI setter)
KINDS = {
    "Real": (c_double, "fmi2GetReal", "fmi2SetReal"),
    "Integer": (c_int, "fmi2GetInteger", "fmi2SetInteger"),
    "Boolean": (c_int, "fmi2GetBoolean", "fmi2SetBoolean"),
}
KIND_OF = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
"""The exchange kind of each FMI variable type (Enumeration values are Integers)."""


class FmiStatus(IntEnum):
    """``fmi2Status`` return codes."""

    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5


class FmiCallError(CosimError):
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


class FmuFileError(CosimError):
    """An FMU file is missing, not a zip, or has no readable model description."""


LEVELS = {"OK": logging.DEBUG, "INFO": logging.INFO, "PENDING": logging.INFO,
          "WARNING": logging.WARNING, "DISCARD": logging.WARNING, "ERROR": logging.ERROR,
          "FATAL": logging.CRITICAL}
"""The ``logging`` level of each status of a log message (another status: WARNING)."""
_FMU_LOG = logging.getLogger("puma_cosim.fmu")
_MASTER_LOG = logging.getLogger("puma_cosim.master")


def log_message(instance: str, status: str, category: str, message: str) -> None:
    """Default log callback: an FMU's message to the logger ``puma_cosim.fmu``, the
    master's own (instance ``master``) to ``puma_cosim.master``, as ``instance: message``
    at the level of its status (:data:`LEVELS`); the record's attributes ``instance``,
    ``status`` and ``category`` hold the parts."""
    log = _MASTER_LOG if instance == "master" else _FMU_LOG
    level = LEVELS.get(status, logging.WARNING)
    if log.isEnabledFor(level):
        log.log(level, "%s: %s", instance, message,
                extra={"instance": instance, "status": status, "category": category})


def fmi_callbacks(on_message: LogCallback) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks whose logger calls ``on_message(instance, status, category, text)``.

    Keep the returned structure alive as long as any instance made with it.
    """
    labels = [s.name for s in FmiStatus]

    def logger(env, instance, status, category, message):
        name = instance.decode(errors="replace") if instance else "?"
        label = labels[status] if 0 <= status < len(labels) else str(status)
        cat = category.decode(errors="replace") if category else ""
        text = message.decode(errors="replace") if message else ""
        on_message(name, label, cat, text)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    from fmpy.logging import addLoggerProxy  # formats the variadic message in C
    addLoggerProxy(byref(callbacks))
    return callbacks


class Instance:
    """One FMU instance: its model description, raw FMI functions and state.

    Subclasses provide :meth:`function` (the typed ctypes function of an FMI name),
    :meth:`_instantiate` and :meth:`_release`; every call goes through :meth:`call`,
    which checks the rules and follows the state.
    """

    def __init__(self, name: str, md):
        self.name = name
        self.md = md
        self.variables = {v.name: v for v in md.modelVariables}
        self.component = None
        self.state: State | None = None     # None: not instantiated (or freed)

    # -- to provide ------------------------------------------------------
    def function(self, name: str):
        """The FMI function ``name`` of this instance's binary (ctypes, argtypes set)."""
        raise NotImplementedError

    def _instantiate(self, callbacks: fmi2CallbackFunctions):
        """fmi2Instantiate; the component or None."""
        raise NotImplementedError

    def _release(self) -> None:
        """After fmi2FreeInstance: unload what belongs to this instance."""

    # -- the calls -------------------------------------------------------
    def instantiate(self, callbacks: fmi2CallbackFunctions) -> None:
        """fmi2Instantiate as co-simulation slave, invisible, with logging on."""
        self.component = self._instantiate(callbacks)
        if not self.component:
            raise FmiCallError(self.name, "fmi2Instantiate", FmiStatus.ERROR)
        self.state = State.INSTANTIATED

    def may(self, function: str) -> bool:
        """May ``function`` be called now (fmi_rules)?"""
        return self.state is not None and fmi_rules.allowed(self.state, function)

    def call(self, name: str, *args) -> None:
        """Call the FMI function ``name``; FmiCallError for Discard and worse."""
        if not self.may(name):
            raise FmiCallError(self.name, name, FmiStatus.ERROR)
        status = self.function(name)(self.component, *args)
        self.answered(name, status)
        if status > FmiStatus.WARNING:
            raise FmiCallError(self.name, name, status)

    def answered(self, name: str, status: int) -> None:
        """Follow the state after ``name`` answered ``status`` (also for calls made by
        the stepping loop)."""
        self.state = fmi_rules.after(self.state, name, status)

    def end_requested(self) -> tuple[bool, float | None]:
        """After fmi2DoStep answered fmi2Discard: does the slave ask to end the simulation
        (``fmi2GetBooleanStatus(fmi2Terminated)``), and its ``fmi2LastSuccessfulTime``
        [s] (None if it gives none)? FMI 2.0.5 section 4.2.3; a status the slave cannot
        give counts as no."""
        wants, last = c_int(0), c_double(0.0)
        try:
            self.call("fmi2GetBooleanStatus", fmi_rules.TERMINATED, byref(wants))
        except FmiCallError:
            return False, None
        if not wants.value:
            return False, None
        try:
            self.call("fmi2GetRealStatus", fmi_rules.LAST_SUCCESSFUL_TIME, byref(last))
        except FmiCallError:
            return True, None
        return True, last.value

    def set_values(self, kind: str, vrs: Sequence[int], values: Sequence[Value]) -> None:
        """Set variables of FMI type ``kind`` (Real, Integer, Boolean, String)."""
        n = len(vrs)
        vr = (c_uint * n)(*vrs)
        if kind == "String":
            self.call("fmi2SetString", vr, n, (ctypes.c_char_p * n)(*(str(v).encode()
                                                                      for v in values)))
        else:
            ctype, _, setter = KINDS[kind]
            self.call(setter, vr, n, (ctype * n)(*values))

    def get_values(self, kind: str, vrs: Sequence[int]) -> list:
        """Values of variables of exchange kind ``kind``."""
        n = len(vrs)
        ctype, getter, _ = KINDS[kind]
        buf = (ctype * n)()
        self.call(getter, (c_uint * n)(*vrs), n, buf)
        return list(buf)

    def free(self) -> None:
        """fmi2FreeInstance, unless the rules forbid any call (after fmi2Fatal)."""
        if self.component is not None and self.may("fmi2FreeInstance"):
            self.function("fmi2FreeInstance")(self.component)
            self.component, self.state = None, None
            self._release()


class Backend(Protocol):
    """Where the master gets model descriptions and instances from."""

    def model_description(self, fmu: Path):
        """The fmpy ``ModelDescription`` of ``fmu``; FmuFileError if unreadable."""

    def instance(self, name: str, fmu: Path, md) -> Instance:
        """A new, not yet instantiated instance ``name`` of ``fmu``."""

    def close(self, keep_files: bool = False) -> None:
        """Release what the instances left behind (``keep_files``: after fmi2Fatal the
        binaries stay loaded, so their folders stay too)."""


def _served_here(fmu) -> str | None:
    """The folder of the Python an FMU of the project's layer carries, if this process
    runs its slaves in its own Python instead (the same major.minor, no child asked for):
    then it need not be extracted (docs/native-hosts.md)."""
    try:
        with zipfile.ZipFile(fmu) as archive:
            facts = json.loads(archive.read("resources/native_shim.json"))
    except (KeyError, OSError, ValueError, zipfile.BadZipFile):
        return None
    here = "%d.%d" % sys.version_info[:2]
    if facts.get("python_version") != here or fmu_process() == "child":
        return None
    return facts.get("bundle")


def extract_for_here(fmu) -> str:
    """Extract ``fmu`` into a new temporary folder (:func:`puma_cosim.files.temporary_folder`),
    without other platforms' binaries, the documentation (a third less to write for our
    FMUs) and the Python it carries where this one serves; the folder is removed again if
    extracting fails."""
    mine, carried = f"binaries/{fmpy.platform}/", _served_here(fmu)

    def include(name: str) -> bool:
        if name.startswith("binaries/"):
            return name.startswith(mine) and not (carried and name.startswith(carried + "/"))
        return not name.startswith("documentation/")

    folder = temporary_folder("pumacosim-fmu")
    try:
        return extract(str(fmu), unzipdir=str(folder), include=include)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise


class FmuInstance(Instance):
    """An instance of an FMU extracted to ``unzipdir``, called through fmpy's bindings."""

    def __init__(self, name: str, md, unzipdir: str):
        super().__init__(name, md)
        self.unzipdir = unzipdir
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, instanceName=name,
                             modelIdentifier=md.coSimulation.modelIdentifier)

    def function(self, name: str):
        return getattr(self.fmu.dll, name)

    def _instantiate(self, callbacks):
        resources = Path(self.unzipdir, "resources").as_uri().encode()
        return self.fmu.fmi2Instantiate(self.name.encode(), 1, self.md.guid.encode(),
                                        resources, byref(callbacks), 0, 1)

    def _release(self) -> None:
        self.fmu.freeLibrary()


class FmuFiles:
    """The default :class:`Backend`: FMU archives on disk.

    Each FMU is read and extracted once per backend; with ``keep`` (a sweep's worker)
    the extraction folders outlive the runs, whose FMU modules then stay imported, and
    :meth:`close` leaves them to :meth:`remove`.
    """

    def __init__(self, keep: bool = False):
        self.keep = keep
        self.descriptions: dict[Path, object] = {}
        self.folders: dict[Path, str] = {}

    def model_description(self, fmu: Path):
        """The model description of ``fmu``, read once (FmuFileError if unreadable)."""
        from fmpy import read_model_description

        key = Path(fmu).resolve()
        if key not in self.descriptions:
            try:
                self.descriptions[key] = read_model_description(str(fmu))
            except Exception as exc:  # fmpy raises bare Exception, zipfile, lxml errors
                reason = " ".join(str(exc).split()) or type(exc).__name__
                raise FmuFileError(f"{fmu} is not a readable FMU ({reason})") from None
        return self.descriptions[key]

    def instance(self, name: str, fmu: Path, md) -> FmuInstance:
        """An instance of ``fmu``, extracted on first use."""
        key = Path(fmu).resolve()
        if key not in self.folders:
            self.folders[key] = extract_for_here(key)
        return FmuInstance(name, md, self.folders[key])

    def close(self, keep_files: bool = False) -> None:
        """Remove the extraction folders, unless kept (``keep``, or after fmi2Fatal)."""
        if not (self.keep or keep_files):
            self.remove()

    def remove(self) -> None:
        """Delete the extraction folders."""
        for folder in self.folders.values():
            shutil.rmtree(folder, ignore_errors=True)
        self.folders.clear()
