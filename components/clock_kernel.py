"""A component's own time and its usual step, compiled: what a doStep runs when all is well.

A :class:`Clock` holds the time [s] a component has reached and the flags that let it
step. :meth:`Clock.step` takes the step (t, h) when it is the usual one (:meth:`usual`:
t is the clock's time to a relative ``tolerance``, h is positive and finite, the clock
is initialized, not terminated, its start values were not refused and no derived data is
stale) and ``advance(t, h)`` succeeds; the time is then t + h. Otherwise it returns
``checked(t, h)``: the owner's own path, which names what is wrong or re-derives what is
stale. ``advance`` is the component's step connected to its inputs and outputs (the
kernels' ``Connected``), so the usual step is three compiled calls and no Python frame.

The FMUs' slaves subclass it (``StepDiscipline`` of ``fmu_src/slave_support.py``) and
hand :meth:`step` to the host as their doStep. The same source is the plain-Python path.
"""

from __future__ import annotations

try:
    import cython
except ImportError:                      # plain Python without Cython
    from . import cython_shim as cython

if cython.compiled:
    from cython.cimports.libc.math import fabs, isfinite
else:
    from math import fabs, isfinite


@cython.cclass
class Clock:
    """The own time [s], the flags and the usual step of a component (module docstring)."""

    time = cython.declare(cython.double, visibility="public")
    tolerance = cython.declare(cython.double, visibility="public")
    initialized = cython.declare(cython.bint, visibility="public")
    terminated = cython.declare(cython.bint, visibility="public")
    stale = cython.declare(cython.bint, visibility="public")
    refused_start = cython.declare(object, visibility="public")
    advance = cython.declare(object, visibility="public")
    checked = cython.declare(object, visibility="public")

    def __init__(self, tolerance: float):
        self.time = 0.0
        self.tolerance = tolerance
        self.initialized = self.terminated = self.stale = False
        self.refused_start = None     # why the start values were refused (str)
        self.advance = self.checked = None

    def usual(self, t: float, h: float) -> bool:
        """The step (t, h) is the usual one: t the own time within ``tolerance`` relative
        to max(1, |time|) (a master's t_n = n h and the own t_n-1 + h differ in the last
        bits: ``fmi_rules.same_time``), h > 0 and finite, initialized, not terminated, no
        start value refused, nothing stale."""
        return self._usual(t, h)

    @cython.cfunc
    @cython.inline
    def _usual(self, t: cython.double, h: cython.double) -> cython.bint:
        own: cython.double = self.time
        size: cython.double = fabs(own)
        if size < 1.0:
            size = 1.0
        return ((t == own or fabs(t - own) <= self.tolerance * size) and h > 0.0
                and isfinite(h) and self.initialized and not self.terminated
                and not self.stale and self.refused_start is None)

    def step(self, t, h):
        """doStep(t, h) [s]: True after the usual step, else what ``checked(t, h)``
        answers (t and h reach ``advance`` as they came, not boxed anew)."""
        start: cython.double = t
        size: cython.double = h
        if self._usual(start, size) and self.advance(t, h):
            self.time = start + size
            return True
        return self.checked(t, h)
