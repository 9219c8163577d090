"""The reference circle and the disturbance pulse in typed locals: what the trajectory's
doStep writes.

The equations are those of :mod:`components.trajectory` (paper equation 10 and section
5.2), whose :func:`~components.trajectory.reference` and
:func:`~components.trajectory.disturbance` call this module, so each is written once.
A :class:`Circle` holds a parameter set as C doubles (a dataclass read from compiled
code is slower than CPython's own attribute access); ``publish`` writes the outputs at
one time into the caller's lists. The same source is the pure-Python path, in the
order of operations of the reference, so both give the same bits. Lengths [m], time [s].
"""

from __future__ import annotations

try:
    import cython
except ImportError:                      # plain Python without Cython
    from . import cython_shim as cython

if cython.compiled:
    from cython.cimports.libc.math import cos, sin
else:
    from math import cos, sin


@cython.cclass
class Circle:
    """A circle of ``radius`` [m] about ``centre`` (3 floats) [m] at ``rate`` [rad/s], and a
    pulse of ``amplitude`` [m] on x from ``start`` for ``duration`` [s], its edges
    compared with the tolerance ``tol`` [s]."""

    cx: cython.double
    cy: cython.double
    cz: cython.double
    radius: cython.double
    rate: cython.double
    amplitude: cython.double
    start: cython.double
    duration: cython.double
    tol: cython.double

    def __init__(self, radius: float, centre: tuple, rate: float, amplitude: float,
                 start: float, duration: float, tol: float):
        self.cx, self.cy, self.cz = centre
        self.radius, self.rate = radius, rate
        self.amplitude, self.start, self.duration, self.tol = amplitude, start, duration, tol

    @cython.cfunc
    def _at(self, t: cython.double
            ) -> tuple[cython.double, cython.double, cython.double, cython.double,
                       cython.double, cython.double, cython.double]:
        """The position [m], the velocity [m/s] and the disturbance on x [m] at ``t`` [s]."""
        s: cython.double = sin(self.rate * t)
        c: cython.double = cos(self.rate * t)
        rw: cython.double = self.radius * self.rate
        return (self.cx + self.radius * s, self.cy + self.radius * c, self.cz,
                rw * c, -rw * s, self.amplitude if self._on(t) else 0.0, 0.0)

    @cython.cfunc
    @cython.inline
    def _within(self, t: cython.double) -> cython.bint:
        return self.start - self.tol <= t < self.start + self.duration - self.tol

    @cython.cfunc
    @cython.inline
    def _on(self, t: cython.double) -> cython.bint:
        return self.amplitude != 0.0 and self._within(t)

    def pulse(self, t: cython.double) -> cython.bint:
        """Whether ``t`` [s] lies within the pulse: start <= t < start + duration (to tol)."""
        return self._within(t)

    def reference(self, t: cython.double) -> tuple:
        """Position [m] and velocity [m/s] of the reference at ``t`` [s]."""
        x, y, z, vx, vy, dx, vz = self._at(t)
        return ((x, y, z), (vx, vy, vz))

    def disturbance(self, t: cython.double) -> tuple:
        """The additive measurement disturbance (dx, dy, dz) [m] at ``t`` [s]: the
        amplitude on x while start <= t < start + duration (to tol), if it is not 0."""
        return (self.amplitude if self._on(t) else 0.0, 0.0, 0.0)

    @cython.ccall
    def publish(self, t: cython.double, pos: list, vel: list, dist: list) -> None:
        """The reference's position into ``pos``, its velocity into ``vel`` and the
        disturbance into ``dist`` (3 floats each) at ``t`` [s]."""
        x, y, z, vx, vy, dx, vz = self._at(t)
        pos[0], pos[1], pos[2] = x, y, z
        vel[0], vel[1], vel[2] = vx, vy, vz
        dist[0], dist[1], dist[2] = dx, 0.0, 0.0


@cython.cclass
class Connected:
    """A :class:`Circle` connected to an FMU's lists, for its usual doStep
    (``components.clock_kernel.Clock.advance``): the outputs at the step's end into
    ``pos`` [m], ``vel`` [m/s] and ``dist`` [m]. (A circle is shared by every user of its
    parameter set; this is one user's.)"""

    circle: Circle
    pos: list
    vel: list
    dist: list

    def __init__(self, circle: Circle, pos: list, vel: list, dist: list):
        self.circle, self.pos, self.vel, self.dist = circle, pos, vel, dist

    def advance(self, t: cython.double, h: cython.double) -> cython.bint:
        """The step from ``t`` of ``h`` [s]: the outputs at t + h."""
        self.circle.publish(t + h, self.pos, self.vel, self.dist)
        return True
