"""Where the project's native FMI layer runs an FMU's Python slave: one rule, read here
by the master and, compiled into every FMU (``shim_config.h``), by the layer itself.

``$PUMA_COSIM_FMU_PROCESS`` is ``auto`` (unset or empty too: in this process where its
Python is the FMU's version, else in a child process), ``child`` (always a child) or
``in-process`` (never a child: a host of another Python version is refused). Any other
value is refused, with the same words in both languages (docs/native-hosts.md).
"""
from __future__ import annotations

import os
from typing import Mapping

from puma_cosim.errors import CosimError

VARIABLE = "PUMA_COSIM_FMU_PROCESS"
CHOICES = ("auto", "child", "in-process")
"""The accepted values; the first is the default."""


class FmuProcessError(CosimError):
    """``$PUMA_COSIM_FMU_PROCESS`` has a value outside :data:`CHOICES`."""


def refusal(value: str) -> str:
    """The message for an unknown ``value`` (the layer's ``printf`` format writes the same)."""
    return f"{VARIABLE} is '{value[:40]}': use {', '.join(CHOICES[:-1])} or {CHOICES[-1]}"


def fmu_process(environ: Mapping[str, str] = os.environ) -> str:
    """The choice in ``environ``: one of :data:`CHOICES`; FmuProcessError for another value."""
    value = environ.get(VARIABLE, "")
    if value == "":
        return CHOICES[0]
    if value not in CHOICES:
        raise FmuProcessError(refusal(value))
    return value


def c_defines() -> dict[str, str | int]:
    """The rule for the layer's ``shim_config.h``: the variable's name, its choices as one
    NUL-separated string (``SHIM_PROCESS_CHILD`` and ``SHIM_PROCESS_IN_PROCESS``: their
    indices), and the refusal's ``printf`` format (``%.40s``: the value)."""
    return {"SHIM_PROCESS_VARIABLE": VARIABLE,
            "SHIM_PROCESS_CHOICES": "\0".join(CHOICES),
            "SHIM_PROCESS_CHILD": CHOICES.index("child"),
            "SHIM_PROCESS_IN_PROCESS": CHOICES.index("in-process"),
            "SHIM_PROCESS_REFUSAL": refusal("%.40s")}
