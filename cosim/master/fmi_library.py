"""An FMU's shared library loaded with ctypes, its FMI 2.0 and 3.0 functions typed.

The master calls an FMU's binary through the functions of ``fmi2Functions.h`` (FMI
2.0.5 section 2.1) and ``fmi3Functions.h`` (FMI 3.0.2 section 2.2) that it uses, each
given its C signature here; a binary that lacks one of them is refused when it is
loaded. The library is ``binaries/<platform>/<modelIdentifier>.<ext>`` of the extracted
FMU (FMI 2.0.5 section 2.3 names the platform ``linux64``, FMI 3.0.2 section 2.5.1.4
``x86_64-linux``), loaded from its own folder so that libraries beside it resolve, and
unloaded (``dlclose``) once its last instance is freed.

FMI 2.0's logger is variadic (``fmi2CallbackLogger``, section 2.1.5), which a ctypes
callback cannot read: fmpy's native logger proxy formats the message first. It is
loaded from fmpy's package folder without importing fmpy, whose import (85 ms) this
module exists to spare each run.
"""
from __future__ import annotations

import ctypes
import functools
import importlib.util
import os
import platform
import sys
from ctypes import (CFUNCTYPE, POINTER, Structure, c_bool, c_char_p, c_double, c_float,
                    c_int, c_int8, c_int16, c_int32, c_int64, c_size_t, c_uint, c_uint8,
                    c_uint16, c_uint32, c_uint64, c_void_p)

from puma_cosim.errors import CosimError

if sys.platform.startswith("win"):
    SYSTEM, EXTENSION = "windows", ".dll"
elif sys.platform == "darwin":
    SYSTEM, EXTENSION = "darwin", ".dylib"
else:
    SYSTEM, EXTENSION = "linux", ".so"
_ARCHITECTURE = {"aarch64": "aarch64", "arm64": "aarch64"}.get(
    platform.machine().lower(), "x86_64" if sys.maxsize > 2**32 else "x86")
PLATFORM_TUPLE = f"{_ARCHITECTURE}-{SYSTEM}"
"""This platform's binaries folder in an FMI 3.0 FMU (``x86_64-linux``)."""
PLATFORM = {"windows": "win", "darwin": "darwin", "linux": "linux"}[SYSTEM] + (
    "64" if sys.maxsize > 2**32 else "32")
"""This platform's binaries folder in an FMI 2.0 FMU (``linux64``)."""

_libc = ctypes.cdll.msvcrt if SYSTEM == "windows" else ctypes.CDLL(None)
calloc = _libc.calloc
calloc.argtypes, calloc.restype = [c_size_t, c_size_t], c_void_p
free = _libc.free
free.argtypes, free.restype = [c_void_p], None
_unload = ctypes.windll.kernel32.FreeLibrary if SYSTEM == "windows" else _libc.dlclose
_unload.argtypes = [c_void_p]

# -- FMI 2.0 callbacks (fmi2FunctionTypes.h) ----------------------------------
fmi2CallbackLoggerTYPE = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
fmi2CallbackAllocateMemoryTYPE = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
fmi2CallbackFreeMemoryTYPE = CFUNCTYPE(None, c_void_p)
fmi2StepFinishedTYPE = CFUNCTYPE(None, c_void_p, c_int)


class fmi2CallbackFunctions(Structure):
    """``fmi2CallbackFunctions`` (FMI 2.0.5 section 2.1.5)."""

    _fields_ = [("logger", fmi2CallbackLoggerTYPE),
                ("allocateMemory", fmi2CallbackAllocateMemoryTYPE),
                ("freeMemory", fmi2CallbackFreeMemoryTYPE),
                ("stepFinished", fmi2StepFinishedTYPE),
                ("componentEnvironment", c_void_p)]


# -- FMI 3.0 callbacks (fmi3FunctionTypes.h) ----------------------------------
fmi3LogMessageCallback = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)
fmi3IntermediateUpdateCallback = CFUNCTYPE(None, c_void_p, c_double, c_bool, c_bool, c_bool,
                                           c_bool, POINTER(c_bool), POINTER(c_double))

# -- the functions the master calls: name -> (restype, argtypes) ---------------
_VR, _N = POINTER(c_uint), c_size_t
_FMI2 = {
    "fmi2Instantiate": (c_void_p, [c_char_p, c_int, c_char_p, c_char_p,
                                   POINTER(fmi2CallbackFunctions), c_int, c_int]),
    "fmi2FreeInstance": (None, [c_void_p]),
    "fmi2SetupExperiment": (c_int, [c_void_p, c_int, c_double, c_double, c_int, c_double]),
    "fmi2EnterInitializationMode": (c_int, [c_void_p]),
    "fmi2ExitInitializationMode": (c_int, [c_void_p]),
    "fmi2Terminate": (c_int, [c_void_p]),
    "fmi2DoStep": (c_int, [c_void_p, c_double, c_double, c_int]),
    "fmi2GetBooleanStatus": (c_int, [c_void_p, c_int, POINTER(c_int)]),
    "fmi2GetRealStatus": (c_int, [c_void_p, c_int, POINTER(c_double)]),
    **{f"fmi2{way}{kind}": (c_int, [c_void_p, _VR, _N, POINTER(ctype)])
       for way in ("Get", "Set")
       for kind, ctype in (("Real", c_double), ("Integer", c_int), ("Boolean", c_int),
                           ("String", c_char_p))},
}
_FMI3_VALUES = (("Float32", c_float), ("Float64", c_double), ("Int8", c_int8),
                ("UInt8", c_uint8), ("Int16", c_int16), ("UInt16", c_uint16),
                ("Int32", c_int32), ("UInt32", c_uint32), ("Int64", c_int64),
                ("UInt64", c_uint64), ("Boolean", c_bool), ("String", c_char_p))
_FMI3 = {
    "fmi3InstantiateCoSimulation": (c_void_p, [
        c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_bool, c_bool, _VR, _N, c_void_p,
        fmi3LogMessageCallback, fmi3IntermediateUpdateCallback]),
    "fmi3FreeInstance": (None, [c_void_p]),
    "fmi3EnterInitializationMode": (c_int, [c_void_p, c_bool, c_double, c_double, c_bool,
                                            c_double]),
    "fmi3ExitInitializationMode": (c_int, [c_void_p]),
    "fmi3Terminate": (c_int, [c_void_p]),
    "fmi3DoStep": (c_int, [c_void_p, c_double, c_double, c_bool, POINTER(c_bool),
                           POINTER(c_bool), POINTER(c_bool), POINTER(c_double)]),
    **{f"fmi3{way}{kind}": (c_int, [c_void_p, _VR, _N, POINTER(ctype), _N])
       for way in ("Get", "Set") for kind, ctype in _FMI3_VALUES},
    **{f"fmi3{way}Binary": (c_int, [c_void_p, _VR, _N, POINTER(c_size_t),
                                    POINTER(POINTER(c_uint8)), _N]) for way in ("Get", "Set")},
}
SIGNATURES = {2: _FMI2, 3: _FMI3}
"""FMI version -> {function name: (restype, argtypes)} of the functions the master calls."""


class LibraryError(CosimError, OSError):
    """An FMU's binary is missing, does not load or lacks an FMI function."""


def platform_folder(version: int) -> str:
    """This platform's folder in ``binaries/`` of an FMU of FMI ``version`` (2 or 3)."""
    return PLATFORM_TUPLE if version >= 3 else PLATFORM


def library_path(unzipdir: str, model_identifier: str, version: int) -> str:
    """``<unzipdir>/binaries/<platform>/<modelIdentifier><ext>`` for FMI ``version``."""
    return os.path.join(os.path.abspath(unzipdir), "binaries", platform_folder(version),
                        model_identifier + EXTENSION)


class Library:
    """One FMU binary, loaded: :meth:`function` gives its typed FMI functions."""

    def __init__(self, unzipdir: str, model_identifier: str, version: int):
        path = library_path(unzipdir, model_identifier, version)
        if not os.path.isfile(path):
            raise LibraryError(f"cannot find the shared library {path}")
        here = os.getcwd()
        os.chdir(os.path.dirname(path))  # some binaries find the libraries beside them so
        try:
            self.dll = ctypes.CDLL(path)
        except OSError as error:
            raise LibraryError(f"cannot load the shared library {path}: {error}") from None
        finally:
            os.chdir(here)
        self.path = path
        self._functions = {}
        for name, (restype, argtypes) in SIGNATURES[version].items():
            try:
                function = getattr(self.dll, name)
            except AttributeError:
                raise LibraryError(f"{path} lacks the FMI function {name}") from None
            function.restype, function.argtypes = restype, argtypes
            self._functions[name] = function

    def function(self, name: str):
        """The typed FMI function ``name`` (KeyError for one the master does not call)."""
        return self._functions[name]

    def unload(self) -> None:
        """``dlclose`` the library (once; its functions must not be called after)."""
        if self.dll is not None:
            _unload(self.dll._handle)
            self.dll = None


def add_logger_proxy(callbacks: fmi2CallbackFunctions) -> None:
    """Put fmpy's native proxy in front of ``callbacks.logger``: it formats the variadic
    message with ``vsnprintf`` and passes the text on."""
    _logger_proxy()(ctypes.byref(callbacks))


@functools.cache
def _logger_proxy():
    """fmpy's ``addLoggerProxy``, from its package folder (found, not imported)."""
    folder = os.path.dirname(importlib.util.find_spec("fmpy").origin)
    library = ctypes.CDLL(os.path.join(folder, "logging", PLATFORM, "logging" + EXTENSION))
    function = library.addLoggerProxy
    function.argtypes, function.restype = [c_void_p], None
    return function
