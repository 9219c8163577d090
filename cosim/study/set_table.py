"""The shipped table of the step-aware calm and extended sets, and the lookup a run makes.

``data/fuzzy_sets.json`` holds the sets ``puma_cosim.study.step_sets`` derives for the
steps :data:`TABLE_STEPS` under both algorithms (``puma-cosim design-fuzzy --table``
writes it; tests/study/test_step_sets.py keeps it equal to a fresh derivation). A run
takes the entry of the smallest tabulated step at or above its own (the margins only
grow as h shrinks), beyond the largest the largest's, labelled as not keeping the
margins. Reading it costs about a millisecond, once per process; nothing here imports
python-control.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

TABLE = Path(__file__).with_name("data") / "fuzzy_sets.json"
TABLE_STEPS = (5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3)     # s
ALGORITHMS = ("jacobi", "gauss-seidel")


@dataclass(frozen=True)
class StepSets:
    """The calm and extended sets derived for one step and algorithm, as the scenarios
    carry them (rounded), with the margins they keep."""

    step_s: float
    algorithm: str
    A2_ratio: float                       # s
    calm_scale_max: tuple                 # 3 bounds [1/rad]
    calm_rate: float                      # 1/s
    extended_scale_max: tuple
    extended_rate: float
    Ki: tuple                             # V/(rad s)
    threshold: tuple                      # calm [rad]
    gain_margin_dB: float                 # kept (the rule)
    phase_margin_deg: float

    def values(self, family: str) -> dict:
        """FMU start values of the ``calm`` or ``extended`` set (on top of the FMU's
        defaults, the paper's values)."""
        per_joint = lambda name, v: {f"{name}[{k + 1}]": float(x)   # noqa: E731
                                     for k, x in enumerate(v)}
        if family == "calm":
            return {"A2_ratio": self.A2_ratio, "rate": self.calm_rate,
                    **per_joint("scale_max", self.calm_scale_max),
                    **per_joint("threshold", self.threshold)}
        if family == "extended":
            return {"A2_ratio": self.A2_ratio, "rate": self.extended_rate,
                    **per_joint("scale_max", self.extended_scale_max),
                    "feedforward": True, "integral": True, **per_joint("Ki", self.Ki)}
        raise KeyError(f"unknown family {family!r}: calm or extended")


@lru_cache(maxsize=1)
def table() -> tuple[StepSets, ...]:
    """The shipped table, read once per process."""
    body = json.loads(TABLE.read_text())
    return tuple(StepSets(**{k: tuple(v) if isinstance(v, list) else v
                             for k, v in row.items()}) for row in body["sets"])


@dataclass(frozen=True)
class Choice:
    """The table's set a run takes: ``sets``, and whether its margins hold at the run's
    step (``kept``)."""

    sets: StepSets
    step_s: float                # the run's
    kept: bool

    def describe(self) -> str:
        """One line for the console and summary.json."""
        basis = f"h = {_ms(self.sets.step_s)} under {self.sets.algorithm}"
        if abs(self.step_s - self.sets.step_s) <= 1e-9 * self.sets.step_s:
            return f"derived for {basis}"
        if self.kept:
            return f"derived for {basis}, the table's next larger step"
        return (f"derived for {basis}, the table's largest step: the margins are not kept "
                f"at h = {_ms(self.step_s)}")


def _ms(h: float) -> str:
    return f"{h * 1e3:g} ms"


def lookup(h: float, algorithm: str = "jacobi") -> Choice:
    """The table's set for a run at step ``h`` [s] under ``algorithm``: the entry of the
    smallest tabulated step >= h (within 1e-9 relative), else the largest's (margins not
    kept)."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; one of {', '.join(ALGORITHMS)}")
    rows = sorted((s for s in table() if s.algorithm == algorithm), key=lambda s: s.step_s)
    for s in rows:
        if h <= s.step_s * (1.0 + 1e-9):
            return Choice(s, h, True)
    return Choice(rows[-1], h, False)
