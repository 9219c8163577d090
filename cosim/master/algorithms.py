"""Jacobi and Gauss-Seidel: each the FMI calls of one communication step, as a plan.

Semantics (docs/master.md): ``doStep(t_n, h)`` of an FMU reads the inputs it holds and
yields its outputs at ``t_{n+1}``.

* **Jacobi**: every input is set from the outputs at ``t_n``, then every FMU steps, then
  every output is read: ``[set...] [doStep...] [get...]``.
* **Gauss-Seidel**: the FMUs in ``order``, each set from the newest outputs (of
  ``t_{n+1}`` for sources earlier in the order, else of ``t_n``), stepped and read:
  ``[set, doStep, get] per FMU``.

The initial propagation (during and after initialization) reads every output, then sets
every input from them.
"""
from __future__ import annotations

from typing import Protocol, Sequence

from puma_cosim.master.fmi import Instance
from puma_cosim.master.stepping import GET, SET, STEP, Call
from puma_cosim.master.wiring import Wiring

ALGORITHMS = ("jacobi", "gauss-seidel")


def reads(wiring: Wiring, inst: Instance) -> list[Call]:
    """``inst``'s get calls into the output arrays."""
    return [Call(GET, inst.name, r.function, inst.function(r.function), inst.component, r.vr,
                 r.values, fmi3=r.fmi3) for r in wiring.reads.get(inst.name, ())]


def writes(wiring: Wiring, inst: Instance) -> list[Call]:
    """``inst``'s set calls of its connected inputs."""
    return [Call(SET, inst.name, w.function, inst.function(w.function), inst.component, w.vr,
                 w.values, w.source, w.index, w.factor, w.offset, fmi3=w.fmi3)
            for w in wiring.writes.get(inst.name, ())]


def step(inst: Instance) -> Call:
    """``inst``'s doStep (fmi2DoStep, or fmi3DoStep writing into its step outputs)."""
    outputs = getattr(inst, "step_outputs", None)
    return Call(STEP, inst.name, inst.DO_STEP, inst.function(inst.DO_STEP), inst.component,
                fmi3=outputs is not None, outputs=outputs)


class Algorithm(Protocol):
    """An exchange algorithm: the calls of one step."""

    name: str

    def step_calls(self, wiring: Wiring, instances: Sequence[Instance]) -> list[Call]:
        """The FMI calls of one communication step, in order."""


class Jacobi:
    """Every FMU reads the outputs of ``t_n``."""

    name = "jacobi"

    def step_calls(self, wiring: Wiring, instances: Sequence[Instance]) -> list[Call]:
        """Every set, then every doStep, then every get."""
        return ([c for i in instances for c in writes(wiring, i)] + [step(i) for i in instances]
                + [c for i in instances for c in reads(wiring, i)])


class GaussSeidel:
    """The FMUs in ``order``, each reading the newest outputs."""

    name = "gauss-seidel"

    def __init__(self, order: Sequence[str]):
        self.order = list(order)

    def step_calls(self, wiring: Wiring, instances: Sequence[Instance]) -> list[Call]:
        """Set, doStep and get of each FMU, in the order."""
        by_name = {i.name: i for i in instances}
        return [c for name in self.order
                for c in (*writes(wiring, by_name[name]), step(by_name[name]),
                          *reads(wiring, by_name[name]))]


def propagation_calls(wiring: Wiring, instances: Sequence[Instance],
                      setting: Sequence[Instance] | None = None) -> list[Call]:
    """Every output read, then the inputs of the instances ``setting`` (default: all)
    set from them."""
    setting = instances if setting is None else setting
    return ([c for i in instances for c in reads(wiring, i)]
            + [c for i in setting for c in writes(wiring, i)])


def algorithm(name: str, order: Sequence[str]) -> Algorithm:
    """The algorithm called ``name`` (:data:`ALGORITHMS`); ``order`` for Gauss-Seidel."""
    return Jacobi() if name == "jacobi" else GaussSeidel(order)
