"""The controller variants ``puma-cosim compare`` runs, and its quick version: what the
command line offers, without importing the comparison (:mod:`puma_cosim.study.compare`)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Variant:
    """A controller variant of the comparison."""

    key: str
    controller: str          # scenarios.CONTROLLERS
    params: str              # scenarios.VARIANTS
    label: str


VARIANTS = (     # keyed as run names them: --controller, else --variant (results/paper-a-KEY)
    Variant("fuzzy", "fuzzy", "calm", "adaptive fuzzy, calm set (default)"),
    Variant("extended", "fuzzy", "extended",
            "extended: + feed-forward + integral (beyond the paper)"),
    Variant("calm-1ms", "fuzzy", "calm-1ms",
            "adaptive fuzzy, calm-1ms set (the former default: one bound, derived for 1 ms)"),
    Variant("paper-literal", "fuzzy", "paper-literal", "adaptive fuzzy, paper-literal set"),
    Variant("tuned", "fuzzy", "tuned", "adaptive fuzzy, tuned set (chattering)"),
    Variant("fuzzy-fixed", "fuzzy-fixed", "calm", "fuzzy, fixed scaling (calm set)"),
    Variant("pd", "pd", "calm", "PD (designed gains)"),
)
QUICK_VARIANTS = ("fuzzy", "extended", "pd")
QUICK_STOP = 0.2               # s, the stop time of --quick
