"""How the master stores, gets and sets every FMI 2.0 and 3.0 variable type, and which
connections between two types keep every value.

**Storage kinds** are named after the FMI 3.0 type of the same C type: ``Float64`` holds
fmi2Real and fmi3Float64 (``double``), ``Int32`` holds fmi2Integer, FMI 2.0 Enumerations
and fmi2Boolean (all ``int`` in FMI 2.0) and fmi3Int32, ``Boolean`` holds fmi3Boolean
(C ``bool``, one byte), ``Int64`` holds fmi3Int64 and FMI 3.0 Enumerations (which are
set and got through fmi3SetInt64 and fmi3GetInt64, FMI 3.0.2 section 2.2.7.2), and so on
for Float32 and the other integer types. The master keeps one output array per storage
kind (:mod:`puma_cosim.master.wiring`). String and Binary values are set and got, never
exchanged.

**Value types** are those of SSP 2.0's connector types (SSP 2.0 section 4.5.1, Type
Choice): Real and Float64 are one IEEE 754 double, Integer and Int32 one 32-bit signed
integer, Boolean is one truth value in either version. A connection is made when the
input's type holds every value of the output's (:func:`connection_problem`): the same
type, Real with Float64, Integer with Int32, Boolean with Boolean, and the widenings
Float32 to Float64 and a narrower integer to a wider one (SSP 2.0 section 5.3.2.1 leaves
such conversions to the implementation); Enumerations connect to Enumerations, an FMI
3.0 one to an FMI 2.0 one when every item's value fits 32 bits. Anything that would lose
information is refused.
"""
from __future__ import annotations

import ctypes
from ctypes import (POINTER, c_bool, c_char_p, c_double, c_float, c_int8, c_int16, c_int32,
                    c_int64, c_size_t, c_uint8, c_uint16, c_uint32, c_uint64)
from dataclasses import dataclass

import numpy as np

STORAGE = {
    "Float64": (c_double, np.float64), "Float32": (c_float, np.float32),
    "Int8": (c_int8, np.int8), "UInt8": (c_uint8, np.uint8),
    "Int16": (c_int16, np.int16), "UInt16": (c_uint16, np.uint16),
    "Int32": (c_int32, np.int32), "UInt32": (c_uint32, np.uint32),
    "Int64": (c_int64, np.int64), "UInt64": (c_uint64, np.uint64),
    "Boolean": (c_bool, np.bool_),
}
"""Storage kind -> (ctypes element type, NumPy dtype)."""

STORAGE_CODES = {kind: code for code, kind in enumerate(STORAGE)}
"""Storage kind -> its number in ``cosim/master/native/exchange.c`` (``EXCHANGE_F64`` ...)."""

FMI3_NUMERIC = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                "Int64", "UInt64", "Boolean")


@dataclass(frozen=True)
class Access:
    """How variables of one FMI type are got and set: the FMI functions and the storage
    kind of their values (None: String and Binary, which are not exchanged)."""

    getter: str
    setter: str
    storage: str | None

    @property
    def ctype(self):
        """The ctypes element type of one value."""
        if self.storage is not None:
            return STORAGE[self.storage][0]
        return c_char_p


_ACCESS = {
    (2, "Real"): Access("fmi2GetReal", "fmi2SetReal", "Float64"),
    (2, "Integer"): Access("fmi2GetInteger", "fmi2SetInteger", "Int32"),
    (2, "Enumeration"): Access("fmi2GetInteger", "fmi2SetInteger", "Int32"),
    (2, "Boolean"): Access("fmi2GetBoolean", "fmi2SetBoolean", "Int32"),
    (2, "String"): Access("fmi2GetString", "fmi2SetString", None),
    **{(3, t): Access(f"fmi3Get{t}", f"fmi3Set{t}", t) for t in FMI3_NUMERIC},
    (3, "Enumeration"): Access("fmi3GetInt64", "fmi3SetInt64", "Int64"),
    (3, "String"): Access("fmi3GetString", "fmi3SetString", None),
    (3, "Binary"): Access("fmi3GetBinary", "fmi3SetBinary", None),
}


def access(version: int, var_type: str) -> Access | None:
    """How variables of ``var_type`` of an FMI ``version`` (2 or 3) FMU are got and set;
    None for a type the master cannot reach (an FMI 3.0 Clock)."""
    return _ACCESS.get((version, var_type))


def empty_buffer(how: Access, n: int):
    """Where a get call of ``how`` writes ``n`` values (Binary: value sizes and pointers)."""
    if how.storage is None and how.getter.endswith("Binary"):
        return (c_size_t * n)(), (POINTER(c_uint8) * n)()
    return (how.ctype * n)()


def buffer_values(how: Access, buffer) -> list:
    """The Python values in a buffer a get call of ``how`` filled (strings decoded,
    binaries copied: the FMU may reuse its memory, FMI 3.0.2 section 2.2.7.2)."""
    if isinstance(buffer, tuple):
        lengths, pointers = buffer
        return [ctypes.string_at(pointers[k], lengths[k]) for k in range(len(lengths))]
    if how.storage is None:
        return [b.decode(errors="replace") if b is not None else "" for b in buffer]
    return list(buffer)


def filled_buffer(how: Access, values: list):
    """The buffer a set call of ``how`` passes with ``values`` (Binary: bytes, or a string
    of hexadecimal digits as FMI and SSP write them)."""
    n = len(values)
    if how.storage is None and how.setter.endswith("Binary"):
        data = [bytes(v) if isinstance(v, (bytes, bytearray)) else bytes.fromhex(str(v))
                for v in values]
        kept = [(c_uint8 * max(1, len(b))).from_buffer_copy(b.ljust(1, b"\0")) for b in data]
        pointers = (POINTER(c_uint8) * n)(*(ctypes.cast(k, POINTER(c_uint8)) for k in kept))
        pointers._kept = kept                       # alive as long as the buffer
        return (c_size_t * n)(*map(len, data)), pointers
    if how.storage is None:
        return (c_char_p * n)(*(str(v).encode() for v in values))
    return (how.ctype * n)(*values)


def storage(version: int, var_type: str) -> str | None:
    """The storage kind of ``var_type`` (None: not exchangeable)."""
    how = access(version, var_type)
    return how.storage if how else None


INTEGER_RANGES = {
    "Integer": (-2**31, 2**31 - 1),
    "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1),
    "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
    "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1),
}
"""The values each integer type holds (Integer: FMI 2.0's, 32 bits)."""

_FLOAT_DIGITS = {"Real": 53, "Float64": 53, "Float32": 24}   # significand bits


def _family(var_type: str) -> str:
    if var_type in _FLOAT_DIGITS:
        return "float"
    if var_type in INTEGER_RANGES:
        return "integer"
    return var_type.lower()          # boolean, enumeration, string, binary, clock


def enumeration_range(version: int) -> tuple[int, int]:
    """The values an Enumeration of an FMI ``version`` FMU can take (int32, int64)."""
    return INTEGER_RANGES["Int32" if version == 2 else "Int64"]


def connection_problem(source: tuple[int, str], target: tuple[int, str],
                       source_items=()) -> str | None:
    """Why a connection from an output of ``source`` = (FMI version, type) to an input of
    ``target`` cannot carry every value (``""``: the types do not match at all), or None
    when it can. ``source_items``: the item values of a source Enumeration."""
    (v1, t1), (v2, t2) = source, target
    family = _family(t1)
    if family != _family(t2):
        return ""
    if family == "float":
        return None if _FLOAT_DIGITS[t1] <= _FLOAT_DIGITS[t2] else f"not every {t1} fits {t2}"
    if family == "integer":
        (lo1, hi1), (lo2, hi2) = INTEGER_RANGES[t1], INTEGER_RANGES[t2]
        return None if lo2 <= lo1 and hi1 <= hi2 else f"not every {t1} fits {t2}"
    if family == "enumeration":
        lo, hi = enumeration_range(v2)
        if v1 == v2 or all(lo <= int(value) <= hi for value in source_items):
            return None
        return "not every item value of the FMI 3.0 Enumeration fits FMI 2.0's 32 bits"
    return None if family == "boolean" or t1 == t2 else ""


def exchangeable(version: int, var_type: str) -> bool:
    """Can variables of this type be connected (numbers, Booleans, Enumerations)?"""
    return storage(version, var_type) is not None


def start_value(var_type: str, text: str):
    """A start attribute's text as a Python value of the FMI type ``var_type``."""
    if var_type in ("Real", "Float64", "Float32"):
        return float(text)
    if var_type == "Boolean":
        return text in ("true", "1")
    return int(text)
