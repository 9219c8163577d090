"""Where puma-cosim keeps what it builds: ``$PUMA_COSIM_CACHE``, default ``~/.cache/puma-cosim``.

Built FMUs (``fmus-<digest>/``, :func:`puma_cosim.building.builder.cached_fmus`), the FMUs a run
loaded and the SSP archives' members, extracted (``fmu-<digest>/``,
:mod:`puma_cosim.master.extractions`), the model descriptions that passed validation
(``model-descriptions-passed.txt``, :mod:`puma_cosim.master.descriptions`), the compiled
stepping loop and row writer (``exchange-<digest>.so``, :mod:`puma_cosim.master.stepping`),
the figures' texts as measured, laid out and rendered (``figure-text.pickle``,
:mod:`puma_cosim.study.agg_text`) and their blanks (``figure-blanks/``,
:mod:`puma_cosim.study.blank_store`) live there; it can be deleted at any time and is rebuilt
on use.
"""
from __future__ import annotations

import os
from pathlib import Path


def root() -> Path:
    """The cache folder (not created here)."""
    return Path(os.environ.get("PUMA_COSIM_CACHE") or Path.home() / ".cache" / "puma-cosim")
