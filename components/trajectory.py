"""The paper's reference circle and the measurement disturbance pulse.

Reference (paper equation 10, generalised to a centre c and rate w):

    x = c_x + R sin(w t),   y = c_y + R cos(w t),   z = c_z,

with R = 0.203 m, w = pi rad/s, c = (0, 0, 0.4013) m; one turn takes 2 s.

Disturbance (paper section 5.2, Figure 12): a rectangular pulse of amplitude
a [m] added to the measured x while start <= t < start + duration. Both edges
are compared with a tolerance of ``EDGE_TOL`` = 1e-9 s, so a communication
point t0 + n h that misses an edge by rounding (1200 * 1e-3 = 1.2000000000000002)
still counts as on it; the pulse covers exactly the grid points of
[start, start + duration). Amplitude 0 (the default) means no pulse (scenario A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from . import trajectory_kernel
from .memo import per_parameter_set

if TYPE_CHECKING:
    from .params import Vec3

EDGE_TOL = 1e-9
"""Tolerance of the pulse edges [s]."""


@dataclass(frozen=True)
class CircleTrajectoryParams:
    """Circle and pulse parameters, SI units.

    Parameters
    ----------
    radius : float
        R [m]; paper 0.203.
    centre : 3 floats
        Circle centre [m]; paper (0, 0, 0.4013).
    rate : float
        Angular rate w [rad/s]; paper pi.
    dist_amplitude : float
        Pulse amplitude on measured x [m]; 0 = none (scenario A), paper B 0.005.
    dist_start : float
        Pulse start [s]; paper 1.2.
    dist_duration : float
        Pulse duration [s]; paper 0.1.
    """

    radius: float = 0.203
    centre: Vec3 = (0.0, 0.0, 0.4013)
    rate: float = math.pi
    dist_amplitude: float = 0.0
    dist_start: float = 1.2
    dist_duration: float = 0.1


SCENARIO_A = CircleTrajectoryParams()
SCENARIO_B = CircleTrajectoryParams(dist_amplitude=0.005)


@per_parameter_set
def circle(p: CircleTrajectoryParams) -> trajectory_kernel.Circle:
    """The kernel of ``p`` (:class:`components.trajectory_kernel.Circle`: reference and
    pulse, and both written into the caller's lists), built once per parameter set."""
    return trajectory_kernel.Circle(p.radius, tuple(p.centre), p.rate, p.dist_amplitude,
                                    p.dist_start, p.dist_duration, EDGE_TOL)


def reference(t: float, p: CircleTrajectoryParams = SCENARIO_A) -> tuple[Vec3, Vec3]:
    """Reference position [m] and velocity [m/s] of the wrist centre at ``t`` [s]:
    x = c_x + R sin(w t), y = c_y + R cos(w t), z = c_z."""
    return circle(p).reference(t)


def pulse_active(t: float, p: CircleTrajectoryParams) -> bool:
    """True while the disturbance pulse is on: start <= t < start + duration (to EDGE_TOL)."""
    return circle(p).pulse(t)


def disturbance(t: float, p: CircleTrajectoryParams = SCENARIO_A) -> Vec3:
    """Additive measurement disturbance (dx, dy, dz) [m] at ``t`` [s]: the amplitude on x
    while :func:`pulse_active` (none if it is 0)."""
    return circle(p).disturbance(t)
