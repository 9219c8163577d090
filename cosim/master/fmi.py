"""The FMI layer: statuses, the error of a failed call, callbacks, one FMU instance.

:class:`Instance` is one FMI 2.0 FMU instance seen through its raw functions (typed
ctypes functions, :mod:`puma_cosim.master.fmi_library`); its FMI 3.0 sibling is
:class:`puma_cosim.master.fmi3.Fmi3Instance`. An instance knows its state
(:mod:`puma_cosim.master.fmi_rules`) from the answers of the calls made through it, and
refuses to make a call the rules forbid in that state; the master drives either version
through the same lifecycle methods (:meth:`Instance.setup_experiment`,
:meth:`~Instance.enter_initialization`, ...) and typed :meth:`~Instance.get` and
:meth:`~Instance.set` (:mod:`puma_cosim.master.kinds`). Where instances come from is a
:class:`Backend`: :class:`FmuFiles` extracts FMU archives and loads their binaries;
the master's tests give the master in-memory instances instead.
"""
from __future__ import annotations

import json
import logging
import shutil
import sys
import zipfile
from ctypes import byref, c_double, c_int, c_uint
from enum import IntEnum
from pathlib import Path
from typing import Callable, Protocol, Sequence

from puma_cosim.errors import CosimError
from puma_cosim.master import arrays, extractions, fmi_library, fmi_rules, kinds
from puma_cosim.master.fmi_library import (Library, calloc, fmi2CallbackAllocateMemoryTYPE,
                                           fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                                           fmi2CallbackLoggerTYPE, free)
from puma_cosim.master.fmi_rules import State
from puma_cosim.master.fmu_process import fmu_process
from puma_cosim.master.run_result import SimulationError
from puma_cosim.master.system import Value

LogCallback = Callable[[str, str, str, str], None]
"""``log(instance, status, category, message)``; status is ``OK``, ``WARNING``, ..."""


def fmi_version(md) -> int:
    """The major FMI version of a model description (2 or 3; 1 for FMI 1.0)."""
    return int(str(md.fmiVersion).split(".")[0] or 0)


class FmiStatus(IntEnum):
    """``fmi2Status`` and ``fmi3Status`` return codes (the same numbers)."""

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

    def __init__(self, instance: str, function: str, status: int, detail: str = ""):
        self.instance = instance
        self.function = function
        self.status = FmiStatus(status) if status in FmiStatus._value2member_map_ else status
        label = self.status.name if isinstance(self.status, FmiStatus) else str(status)
        prefix = function[:4] if function.startswith(("fmi2", "fmi3")) else "fmi2"
        super().__init__(f"instance '{instance}': {function} "
                         f"{detail or f'returned {prefix}{label.capitalize()}'}")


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
    fmi_library.add_logger_proxy(callbacks)   # formats the variadic message in C
    return callbacks


class Callbacks:
    """Where instances send their log messages, ``on_message(instance, status, category,
    text)``: FMI 2.0 instances through one :func:`fmi_callbacks` structure (made on first
    use), FMI 3.0 ones through a logMessage callback of their own. Keep it alive as
    long as any instance made with it."""

    def __init__(self, on_message: LogCallback):
        self.on_message = on_message
        self._fmi2 = None

    @property
    def fmi2(self) -> fmi2CallbackFunctions:
        """The FMI 2.0 callback structure."""
        if self._fmi2 is None:
            self._fmi2 = fmi_callbacks(self.on_message)
        return self._fmi2


class Instance:
    """One FMI 2.0 FMU instance: its model description, raw FMI functions and state.

    Subclasses provide :meth:`function` (the typed ctypes function of an FMI name),
    :meth:`_instantiate` and :meth:`_release`; every call goes through :meth:`call`,
    which checks the rules and follows the state. ``variables``: the master's variables
    by name (array elements for FMI 3.0 arrays, :mod:`puma_cosim.master.arrays`).
    """

    FMI_VERSION = 2
    DO_STEP = "fmi2DoStep"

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

    def _instantiate(self, callbacks: Callbacks):
        """fmi2Instantiate; the component or None."""
        raise NotImplementedError

    def _release(self) -> None:
        """After fmi2FreeInstance: unload what belongs to this instance."""

    # -- the lifecycle ---------------------------------------------------
    def instantiate(self, callbacks: Callbacks) -> None:
        """fmi2Instantiate as co-simulation slave, invisible, with logging on."""
        self.component = self._instantiate(callbacks)
        if not self.component:
            raise FmiCallError(self.name, f"fmi{self.FMI_VERSION}Instantiate"
                               + ("CoSimulation" if self.FMI_VERSION == 3 else ""),
                               FmiStatus.ERROR)
        self.state = State.INSTANTIATED

    def setup_experiment(self, start: float, stop: float) -> None:
        """fmi2SetupExperiment: start and stop time [s], no tolerance."""
        self.call("fmi2SetupExperiment", 0, 0.0, start, 1, stop)

    def enter_initialization(self) -> None:
        """fmi2EnterInitializationMode."""
        self.call("fmi2EnterInitializationMode")

    def exit_initialization(self) -> None:
        """fmi2ExitInitializationMode: stepping may start."""
        self.call("fmi2ExitInitializationMode")

    def terminate(self) -> None:
        """fmi2Terminate, if the instance is stepping (FmiCallError if it fails)."""
        function = f"fmi{self.FMI_VERSION}Terminate"
        if self.state is State.INITIALIZED and self.may(function):
            self.call(function)

    def free(self) -> None:
        """fmi2FreeInstance, unless the rules forbid any call (after fmi2Fatal)."""
        function = f"fmi{self.FMI_VERSION}FreeInstance"
        if self.component is not None and self.may(function):
            self.function(function)(self.component)
            self.component, self.state = None, None
            self._release()

    # -- the calls -------------------------------------------------------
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

    def end_requested(self, status: int, t_next: float) -> tuple[bool, float | None]:
        """After this instance's doStep to ``t_next`` [s] answered ``status``: does it
        ask to end the simulation, and at which time [s] (None if it gives none)?

        FMI 2.0.5 section 4.2.3: an fmi2Discard with
        ``fmi2GetBooleanStatus(fmi2Terminated)`` = true, at ``fmi2LastSuccessfulTime``;
        a status the slave cannot give counts as no."""
        if status != FmiStatus.DISCARD:
            return False, None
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

    # -- values ----------------------------------------------------------
    def access(self, var) -> kinds.Access:
        """How ``var`` is got and set; SimulationError for a type the master cannot reach."""
        how = kinds.access(self.FMI_VERSION, var.type)
        if how is None:
            raise SimulationError(f"{self.name}.{var.name}: the master cannot get or set "
                                  f"{var.type} variables")
        return how

    def get(self, variables: Sequence) -> list:
        """Current values of ``variables`` (this instance's: scalars or array elements),
        with one get call per FMI type, every array got whole."""
        out: list = [None] * len(variables)
        for how, (vrs, sizes, where) in self._layout(variables).items():
            values = self._get_values(how, vrs, sizes)
            for i, position in where:
                out[i] = values[position]
        return out

    def set(self, variables: Sequence, values: Sequence[Value]) -> None:
        """Set ``variables`` to ``values``, with one set call per FMI type; an array is set
        whole, its elements not given keeping their current values."""
        for how, (vrs, sizes, where) in self._layout(variables).items():
            full: list = [_UNSET] * sum(sizes)
            for i, position in where:
                full[position] = values[i]
            if _UNSET in full:
                current = self._current_values(how, vrs, sizes)
                full = [c if f is _UNSET else f for f, c in zip(full, current)]
            self._set_values(how, vrs, sizes, full)

    def _layout(self, variables: Sequence) -> dict:
        """``{Access: (value references, their sizes, [(index in variables, position in
        the serialized values)])}``, value references in order of first appearance."""
        layout: dict = {}
        for i, var in enumerate(variables):
            vrs, sizes, where = layout.setdefault(self.access(var), ([], [], []))
            if var.valueReference not in vrs:
                vrs.append(var.valueReference)
                sizes.append(arrays.size(var.array) if isinstance(var, arrays.Element) else 1)
            k = vrs.index(var.valueReference)
            where.append((i, sum(sizes[:k]) + getattr(var, "offset", 0)))
        return layout

    def _current_values(self, how: kinds.Access, vrs: list, sizes: list) -> list:
        """The values of the arrays ``vrs`` now (for a set of some of their elements)."""
        return self._get_values(how, vrs, sizes)

    def _values_call(self, function: str, vrs: list, values, n: int) -> None:
        """One fmi2Get/Set call (FMI 3.0: with ``nValues``, Binary with value sizes)."""
        self.call(function, (c_uint * len(vrs))(*vrs), len(vrs), values)

    def _get_values(self, how: kinds.Access, vrs: list, sizes: list) -> list:
        buffer = kinds.empty_buffer(how, sum(sizes))
        self._values_call(how.getter, vrs, buffer, sum(sizes))
        return kinds.buffer_values(how, buffer)

    def _set_values(self, how: kinds.Access, vrs: list, sizes: list, values: list) -> None:
        self._values_call(how.setter, vrs, kinds.filled_buffer(how, values), sum(sizes))


_UNSET = object()


class Backend(Protocol):
    """Where the master gets model descriptions and instances from."""

    def model_description(self, fmu: Path):
        """The :class:`~puma_cosim.master.model_description.ModelDescription` of ``fmu``;
        FmuFileError if unreadable."""

    def instance(self, name: str, fmu: Path, md) -> Instance:
        """A new, not yet instantiated instance ``name`` of ``fmu``."""

    def close(self, keep_files: bool = False) -> None:
        """Release what the instances left behind (``keep_files``: after fmi2Fatal the
        binaries stay loaded, so their folders stay too)."""


def _served_here(archive: zipfile.ZipFile) -> str | None:
    """The folder of the Python an FMU of the project's layer carries, if this process
    runs its slaves in its own Python instead (the same major.minor, no child asked for):
    then it need not be extracted (docs/native-hosts.md)."""
    try:
        facts = json.loads(archive.read("resources/native_shim.json"))
    except (KeyError, OSError, ValueError, zipfile.BadZipFile):
        return None
    here = "%d.%d" % sys.version_info[:2]
    if facts.get("python_version") != here or fmu_process() == "child":
        return None
    return facts.get("bundle")


def binaries_folder(version: int) -> str:
    """``binaries/<platform>/`` of this platform in an FMU of FMI ``version``: FMI 2.0.5
    section 2.3 names it ``linux64``, FMI 3.0.2 section 2.5.1.4 by its platform tuple
    ``x86_64-linux``."""
    return f"binaries/{fmi_library.platform_folder(version)}/"


def extract_for_here(fmu, version: int = 2) -> tuple[str, bool]:
    """The folder of ``fmu`` (of FMI ``version``) extracted for this host, without other
    platforms' binaries, the documentation (a third less to write for our FMUs) and the
    Python it carries where this one serves; and whether it is the cache's
    (:mod:`puma_cosim.master.extractions`), else a temporary folder to remove after use."""
    mine = binaries_folder(version)
    with zipfile.ZipFile(fmu) as archive:
        carried = _served_here(archive)

        def include(name: str) -> bool:
            if name.startswith("binaries/"):
                return name.startswith(mine) and not (carried and name.startswith(carried + "/"))
            return not name.startswith("documentation/")

        name = extractions.name(archive, include, f"{mine}|{carried}")
    return extractions.extracted(fmu, name, lambda path, folder: extractions.extract(
        path, folder, include))


class Extracted:
    """What an instance of an FMU extracted to ``unzipdir`` adds to :class:`Instance` (or
    its FMI 3.0 sibling): its binary, loaded for it and unloaded when it is freed."""

    def __init__(self, name: str, md, unzipdir: str):
        super().__init__(name, md)
        self.unzipdir = unzipdir
        self.library = Library(unzipdir, md.coSimulation.modelIdentifier, self.FMI_VERSION)

    def function(self, name: str):
        """The typed FMI function ``name`` of the loaded binary."""
        return self.library.function(name)

    def _release(self) -> None:
        self.library.unload()


class FmuInstance(Extracted, Instance):
    """An instance of an FMI 2.0 FMU extracted to ``unzipdir``."""

    def _instantiate(self, callbacks):
        """fmi2Instantiate as co-simulation slave (fmi2CoSimulation = 1), invisible,
        logging on, the resources folder as a file URI (FMI 2.0.5 section 2.1.5)."""
        resources = Path(self.unzipdir, "resources").as_uri().encode()
        return self.function("fmi2Instantiate")(self.name.encode(), 1, self.md.guid.encode(),
                                                resources, byref(callbacks.fmi2), 0, 1)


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
        self.temporary: list[str] = []     # extracted for this backend only

    def model_description(self, fmu: Path):
        """The model description of ``fmu``, read once (FmuFileError if unreadable),
        FMI 3.0 arrays as their elements (:func:`puma_cosim.master.arrays.expand`)."""
        from puma_cosim.master import descriptions

        key = Path(fmu).resolve()
        if key not in self.descriptions:
            try:
                self.descriptions[key] = arrays.expand(descriptions.read(fmu))
            except Exception as exc:  # the reader's, zipfile's, fmpy's validation errors
                reason = " ".join(str(exc).split()) or type(exc).__name__
                raise FmuFileError(f"{fmu} is not a readable FMU ({reason})") from None
        return self.descriptions[key]

    def instance(self, name: str, fmu: Path, md) -> Instance:
        """An instance of ``fmu`` (FMI 2.0 or 3.0), extracted on first use."""
        key = Path(fmu).resolve()
        version = fmi_version(md)
        if key not in self.folders:
            self.folders[key], cached = extract_for_here(key, version)
            if not cached:
                self.temporary.append(self.folders[key])
        if version >= 3:
            from puma_cosim.master.fmi3 import Fmu3Instance

            return Fmu3Instance(name, md, self.folders[key])
        return FmuInstance(name, md, self.folders[key])

    def close(self, keep_files: bool = False) -> None:
        """Forget the extraction folders (the cache's stay for the next run) and remove
        the temporary ones, unless kept (``keep``, or after fmi2Fatal)."""
        if not (self.keep or keep_files):
            self.remove()

    def remove(self) -> None:
        """Delete the temporary extraction folders, forget all."""
        for folder in self.temporary:
            shutil.rmtree(folder, ignore_errors=True)
        self.temporary.clear()
        self.folders.clear()
