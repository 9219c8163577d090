"""The three hook roles of a run (libcosim's observer and manipulator, and a step
observer), as declared base classes.

Per communication step, :class:`puma_cosim.master.Simulation` calls, in this order:

1. every :class:`Manipulator` whose ``interval`` divides ``n``: ``manipulate(sim, n, t_n)``
   before the step from ``t_n`` (write only: ``sim.set`` on parameters and unconnected
   inputs);
2. the algorithm's step;
3. every :class:`Observer` whose ``interval`` divides ``n + 1``:
   ``observe(sim, n + 1, t_{n+1})`` (read only: ``sim.reader``, ``sim.get``).

Observers also see ``n = 0`` after initialization. A :class:`StepObserver` is not called
per step: it gets the values of its ``step_variables`` of every step, in blocks
(:meth:`StepObserver.on_steps`), and has had every step up to ``n`` when an observer is
called at ``n``. Between two hook calls the master runs the steps in one call of the
compiled loop, so a large ``interval`` costs nothing per step. A hook may be both an
observer and a step observer (both are called). ``close()`` is called when the run is
closed.

A plain function ``f(sim, n, t)`` passed as an observer or manipulator is wrapped
(:func:`observer`, :func:`manipulator`) with ``interval`` 1.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np


class Observer:
    """Reads after initialization and after every ``interval``-th step."""

    interval: int = 1

    def observe(self, sim, n: int, t: float) -> None:
        """After step ``n`` (``t`` = t_n); n = 0 after initialization."""

    def close(self) -> None:
        """The run is closed."""


class StepObserver:
    """Sees the values of some exchanged Real outputs after every step."""

    def step_variables(self, sim) -> Sequence[str]:
        """The ``instance.variable`` names wanted (called once, at initialization)."""
        return ()

    def on_steps(self, sim, n: int, values: np.ndarray) -> None:
        """``values[k]``: the variables after step ``n + k`` (n = 0: the initial values)."""

    def close(self) -> None:
        """The run is closed."""


class Manipulator:
    """Writes before every ``interval``-th step."""

    interval: int = 1

    def manipulate(self, sim, n: int, t: float) -> None:
        """Before the step from ``t`` = t_n."""


class _FunctionObserver(Observer):
    def __init__(self, function: Callable):
        self.function = function

    def observe(self, sim, n, t):
        self.function(sim, n, t)


class _FunctionManipulator(Manipulator):
    def __init__(self, function: Callable):
        self.function = function

    def manipulate(self, sim, n, t):
        self.function(sim, n, t)


def observer(hook) -> Observer | StepObserver:
    """``hook`` as an observer (a plain function is wrapped)."""
    if isinstance(hook, (Observer, StepObserver)):
        return hook
    if callable(hook):
        return _FunctionObserver(hook)
    raise TypeError(f"not an observer: {hook!r}")


def manipulator(hook) -> Manipulator:
    """``hook`` as a manipulator (a plain function is wrapped)."""
    if isinstance(hook, Manipulator):
        return hook
    if callable(hook):
        return _FunctionManipulator(hook)
    raise TypeError(f"not a manipulator: {hook!r}")


def interval(hook) -> int:
    """Steps between the calls of an observer or manipulator (>= 1)."""
    k = int(hook.interval)
    if k < 1:
        raise ValueError(f"{hook!r}: interval must be >= 1 step, got {k}")
    return k
