"""Takagi-Sugeno fuzzy inference with two inputs and three sets per input.

Each input z_k has the sets N, Z, P on the universe [-w_k, w_k]:

    mu_N(z) = clip(-z / w, 0, 1)          (1 at and beyond -w, N saturates)
    mu_Z(z) = max(0, 1 - |z| / w)
    mu_P(z) = clip(z / w, 0, 1)           (1 at and beyond +w, P saturates)

The triangles cross at 0.5 at z = +-w/2 and sum to 1 everywhere (a partition
of unity, also beyond the universe). Rule j,

    if z1 is A1_j and z2 is A2_j then y_j = a1_j z1 + a2_j z2 + a0_j,

has the weight w_j = mu_A1j(z1) * mu_A2j(z2), and the output is the weighted
average (paper equation 9 with its typos mended)

    f(z1, z2) = sum_j w_j y_j / sum_j w_j.

Because the memberships are a partition of unity, sum_j w_j = 1 analytically
for every (z1, z2); the engine divides by the computed sum anyway, as
equation 9 does, so the result stays a weighted average under rounding.

The default rule base is the paper's Table 2 in the reading of docs/controller.md:
rows are z1 (error), columns z2 (change of error), each
ordered P, Z, N; the centre rule is the PD law 9 z1 + z2.

:class:`TSFuzzySystem.evaluate` is the fast path (plain floats, precomputed
tables, only the at most four active rules are visited); :meth:`evaluate_reference`
is the literal nine-rule equation 9, kept as the test oracle.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from . import controller_kernel

SETS = ("N", "Z", "P")
"""Fuzzy set names per input, in increasing order of their centres."""

_SET_INDEX = {name: k for k, name in enumerate(SETS)}

RULES_FORMAT = "puma-cosim TS rule base"
RULES_VERSION = 1

DEFAULT_RULES_FILE = Path(__file__).with_name("rules") / "paper_table2.json"


@dataclass(frozen=True)
class Rule:
    """One TS rule: ``if z1 is z1_set and z2 is z2_set then a1 z1 + a2 z2 + a0``.

    Parameters
    ----------
    z1_set, z2_set : str
        ``"N"``, ``"Z"`` or ``"P"``.
    a1, a2, a0 : float
        Consequent coefficients [-] (f is dimensionless; the controller scales it by Ku).
    """

    z1_set: str
    z2_set: str
    a1: float = 0.0
    a2: float = 0.0
    a0: float = 0.0

    def __post_init__(self) -> None:
        for s in (self.z1_set, self.z2_set):
            if s not in _SET_INDEX:
                raise ValueError(f"fuzzy set must be one of {SETS}, got {s!r}")
        for name in ("a1", "a2", "a0"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"rule {self.label}: {name} is not finite")

    @property
    def label(self) -> str:
        """``"z1=P, z2=Z"`` style name of the rule's premise."""
        return f"z1={self.z1_set}, z2={self.z2_set}"

    def consequent_text(self) -> str:
        """The consequent as a short formula, e.g. ``"9 z1 + z2"`` or ``"-3"``."""
        terms = []
        for coef, var in ((self.a1, "z1"), (self.a2, "z2")):
            if coef != 0.0:
                terms.append(var if coef == 1.0 else f"{coef:g} {var}")
        if self.a0 != 0.0 or not terms:
            terms.append(f"{self.a0:g}")
        return " + ".join(terms).replace("+ -", "- ")


@dataclass(frozen=True)
class RuleBase:
    """A complete 3 x 3 TS rule base: exactly one rule per (z1 set, z2 set).

    Parameters
    ----------
    rules : tuple of Rule
        Nine rules, any order.
    name : str
        Short description, saved with the data.
    """

    rules: tuple[Rule, ...]
    name: str = ""

    def __post_init__(self) -> None:
        keys = [(r.z1_set, r.z2_set) for r in self.rules]
        missing = {(a, b) for a in SETS for b in SETS} - set(keys)
        dup = {k for k in keys if keys.count(k) > 1}
        if missing or dup or len(keys) != 9:
            raise ValueError(f"rule base needs one rule per set pair; "
                             f"missing {sorted(missing)}, duplicated {sorted(dup)}")

    def rule(self, z1_set: str, z2_set: str) -> Rule:
        """The rule with premise (``z1_set``, ``z2_set``)."""
        for r in self.rules:
            if r.z1_set == z1_set and r.z2_set == z2_set:
                return r
        raise KeyError((z1_set, z2_set))

    # -- plain data ------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-able representation (the file format of :func:`save_rules`)."""
        return {
            "format": RULES_FORMAT,
            "version": RULES_VERSION,
            "name": self.name,
            "inputs": ["z1", "z2"],
            "sets": list(SETS),
            "membership": "triangles N, Z, P on [-w, w], N and P saturating "
                          "beyond; w is set by the controller (mf_width)",
            "rules": [{"if": {"z1": r.z1_set, "z2": r.z2_set},
                       "then": {"a1": r.a1, "a2": r.a2, "a0": r.a0}}
                      for r in self.rules],
        }

    @classmethod
    def from_dict(cls, data: dict) -> "RuleBase":
        """Inverse of :meth:`to_dict`; rejects an unknown format or version."""
        if data.get("format") != RULES_FORMAT or data.get("version") != RULES_VERSION:
            raise ValueError(f"not a {RULES_FORMAT!r} version {RULES_VERSION} document")
        rules = []
        for k, item in enumerate(data["rules"]):
            then = item["then"]
            unknown = set(then) - {"a1", "a2", "a0"}
            if unknown:
                raise ValueError(f"rule {k}: unknown consequent keys {sorted(unknown)}")
            rules.append(Rule(item["if"]["z1"], item["if"]["z2"],
                              float(then.get("a1", 0.0)), float(then.get("a2", 0.0)),
                              float(then.get("a0", 0.0))))
        return cls(tuple(rules), str(data.get("name", "")))


def save_rules(rules: RuleBase, path: str | Path) -> Path:
    """Write ``rules`` as JSON to ``path``; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(rules.to_dict(), indent=2) + "\n", encoding="utf-8")
    return path


def load_rules(path: str | Path) -> RuleBase:
    """Read a rule base written by :func:`save_rules`."""
    return RuleBase.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))


# Table 2 as printed, rows z1 = P, Z, N; columns z2 = P, Z, N. None marks
# the centre rule 9 z1 + z2.
_TABLE2 = (("P", (12.0, 9.0, 6.0)),
           ("Z", (3.0, None, -3.0)),
           ("N", (-6.0, -9.0, -12.0)))


def paper_table2(transposed: bool = False) -> RuleBase:
    """The paper's Table 2 as a rule base.

    Parameters
    ----------
    transposed : bool
        False (default, the reading of docs/controller.md): rows = z1, columns
        = z2. True: the other reading, rows = z2, columns = z1, kept only to
        compare the stability conditions (docs/controller.md).
    """
    rules = []
    for row_set, values in _TABLE2:
        for col_set, a0 in zip(("P", "Z", "N"), values):
            s1, s2 = (col_set, row_set) if transposed else (row_set, col_set)
            if a0 is None:
                rules.append(Rule(s1, s2, a1=9.0, a2=1.0, a0=0.0))
            else:
                rules.append(Rule(s1, s2, a0=a0))
    name = ("paper Table 2, rows = z2 (change of error), columns = z1 (error)"
            if transposed else
            "paper Table 2, rows = z1 (error), columns = z2 (change of error)")
    return RuleBase(tuple(rules), name)


def default_rules() -> RuleBase:
    """The default rule base: ``components/rules/paper_table2.json``
    (identical to :func:`paper_table2`)."""
    return load_rules(DEFAULT_RULES_FILE)


def memberships(z: float, width: float = 1.0) -> tuple[float, float, float]:
    """Membership grades (mu_N, mu_Z, mu_P) of ``z`` on the universe [-width, width]."""
    u = z / width
    if u >= 0.0:
        p = u if u < 1.0 else 1.0
        return (0.0, 1.0 - p, p)
    n = -u if u > -1.0 else 1.0
    return (n, 1.0 - n, 0.0)


class TSFuzzySystem:
    """A rule base with its membership functions, ready for fast evaluation.

    Parameters
    ----------
    rules : RuleBase
        The nine rules.
    width : float or (float, float)
        Half-width w of the universe [-w, w] of z1 and z2 (one value for both,
        or one per input) [-]. Default 1.
    """

    __slots__ = ("rules", "width", "_inv_w1", "_inv_w2", "_a1", "_a2", "_a0", "surface")

    def __init__(self, rules: RuleBase, width: float | tuple[float, float] = 1.0):
        w1, w2 = (width, width) if isinstance(width, (int, float)) else width
        w1, w2 = float(w1), float(w2)
        if not (w1 > 0.0 and w2 > 0.0 and math.isfinite(w1) and math.isfinite(w2)):
            raise ValueError(f"universe half-widths must be finite and > 0, got {width}")
        self.rules = rules
        self.width = (w1, w2)
        self._inv_w1 = 1.0 / w1
        self._inv_w2 = 1.0 / w2
        # Flat tables indexed 3*i + j, i = set of z1, j = set of z2 (N, Z, P).
        a1 = [0.0] * 9
        a2 = [0.0] * 9
        a0 = [0.0] * 9
        for r in rules.rules:
            k = 3 * _SET_INDEX[r.z1_set] + _SET_INDEX[r.z2_set]
            a1[k], a2[k], a0[k] = r.a1, r.a2, r.a0
        self._a1, self._a2, self._a0 = tuple(a1), tuple(a2), tuple(a0)
        self.surface = controller_kernel.Surface(self._inv_w1, self._inv_w2,
                                                 self._a1, self._a2, self._a0)

    def evaluate(self, z1: float, z2: float) -> float:
        """f(z1, z2), equation 9 [-].

        Only the (at most) four rules with non-zero weight are visited: the
        lower set index i of z1 (0: between N and Z, 1: between Z and P) with
        t1 = membership of set i+1, and likewise j, t2 for z2
        (:func:`components.controller_kernel.evaluate`).
        """
        return controller_kernel.evaluate(self.surface, z1, z2)

    __call__ = evaluate

    def evaluate_reference(self, z1: float, z2: float) -> float:
        """Equation 9 literally, summing over all nine rules (slow; test oracle)."""
        m1 = memberships(z1, self.width[0])
        m2 = memberships(z2, self.width[1])
        num = den = 0.0
        for r in self.rules.rules:
            w = m1[_SET_INDEX[r.z1_set]] * m2[_SET_INDEX[r.z2_set]]
            num += w * (r.a1 * z1 + r.a2 * z2 + r.a0)
            den += w
        return num / den

    def slope_at_origin(self) -> tuple[float, float]:
        """One-sided slopes (df/dz1, df/dz2) at (0, 0) towards positive z [-].

        For the default table these are 9 + 9/w1 and 1 + 3/w2: the
        neighbouring constant rules add to the centre rule's PD slope.
        """
        w1, w2 = self.width
        a1, a2, a0 = self._a1, self._a2, self._a0
        c = 4  # rule (Z, Z)
        d1 = a1[c] + (a0[c + 3] - a0[c]) / w1     # towards (P, Z)
        d2 = a2[c] + (a0[c + 1] - a0[c]) / w2     # towards (Z, P)
        return (d1, d2)


@dataclass(frozen=True)
class ConditionFinding:
    """Result of the stability conditions for one rule.

    Attributes
    ----------
    rule : Rule
    z2_support : (float, float)
        Open interval of z2 on which the rule has non-zero weight.
    a1_ok, a0_ok : bool
        Condition a (a1 >= 0) and condition b (a0 z2 >= 0 on the whole support).
    reason : str
        Why the rule meets or fails each condition.
    """

    rule: Rule
    z2_support: tuple[float, float]
    a1_ok: bool
    a0_ok: bool
    reason: str

    @property
    def ok(self) -> bool:
        """Both conditions met."""
        return self.a1_ok and self.a0_ok


def _support(set_name: str, width: float) -> tuple[float, float]:
    return {"N": (-math.inf, 0.0), "Z": (-width, width), "P": (0.0, math.inf)}[set_name]


def check_stability_conditions(rules: RuleBase, width: float = 1.0) -> list[ConditionFinding]:
    """The paper's sufficient stability conditions, rule by rule.

    a. a1 >= 0.
    b. a0 has the sign of z2. Read per rule over the z2 region where the rule
       is active (its set's open support): a0 z2 >= 0 must hold for every z2
       there. A rule on z2 = P (active for z2 > 0) needs a0 >= 0, on z2 = N
       (z2 < 0) a0 <= 0; a rule on z2 = Z is active for z2 of both signs, so
       only a0 = 0 meets it.

    Parameters
    ----------
    rules : RuleBase
    width : float
        Universe half-width of z2 (only changes the reported support of Z).

    Returns
    -------
    list of ConditionFinding
        One per rule, in the order of ``rules.rules``.
    """
    out = []
    for r in rules.rules:
        lo, hi = _support(r.z2_set, width)
        a1_ok = r.a1 >= 0.0
        why_a = f"a1 = {r.a1:g} {'>=' if a1_ok else '<'} 0"
        has_neg, has_pos = lo < 0.0, hi > 0.0
        if r.a0 == 0.0:
            a0_ok, why_b = True, "a0 = 0, so a0 z2 = 0 on the whole support"
        elif has_neg and has_pos:
            a0_ok = False
            why_b = (f"a0 = {r.a0:g} is constant while the rule is active for z2 of "
                     f"both signs ({lo:g} < z2 < {hi:g})")
        else:
            sign = 1.0 if has_pos else -1.0
            a0_ok = r.a0 * sign > 0.0
            region = "z2 > 0" if has_pos else "z2 < 0"
            why_b = (f"a0 = {r.a0:g} {'has' if a0_ok else 'does not have'} the sign "
                     f"of z2 where the rule is active ({region})")
        out.append(ConditionFinding(r, (lo, hi), a1_ok, a0_ok, f"{why_a}; {why_b}"))
    return out


def stability_report(rules: RuleBase, width: float = 1.0) -> str:
    """Human-readable table of :func:`check_stability_conditions`."""
    lines = [f"Stability conditions for: {rules.name or 'rule base'}"]
    findings = check_stability_conditions(rules, width)
    for f in findings:
        verdict = "meets" if f.ok else "FAILS"
        lines.append(f"  {f.rule.label:<12} y = {f.rule.consequent_text():<10} "
                     f"{verdict}: {f.reason}")
    n_ok = sum(f.ok for f in findings)
    lines.append(f"  {n_ok} of {len(findings)} rules meet both conditions")
    return "\n".join(lines)
