"""Position kinematics of the PUMA 560 wrist centre (origin of DH frame 4).

With c_i = cos q_i, s_i = sin q_i, c23 = cos(q2 + q3), s23 = sin(q2 + q3)
and the radial reach of the arm plane

    r = a2 c2 + a3 c23 - d4 s23,

the wrist centre in the base frame is

    x = c1 r + s1 d3,   y = s1 r - c1 d3,   z = a2 s2 + a3 s23 + d4 c23.

Plain floats throughout: these run inside every controller and plant step.
Angles in rad, lengths in m.
"""

from __future__ import annotations

import math

from . import controller_kernel
from .errors import ModelError
from .params import DHParams, Vec3

Mat3 = tuple[Vec3, Vec3, Vec3]

SHOULDERS = ("left", "right")
ELBOWS = ("up", "down")


class WorkspaceError(ModelError, ValueError):
    """A position the arm cannot reach."""


def wrist_position(q: Vec3, dh: DHParams) -> Vec3:
    """Wrist centre [m] at joint angles ``q`` [rad]."""
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    r = dh.a2 * c2 + dh.a3 * c23 - dh.d4 * s23
    return (c1 * r + s1 * dh.d3,
            s1 * r - c1 * dh.d3,
            dh.a2 * s2 + dh.a3 * s23 + dh.d4 * c23)


def jacobian(q: Vec3, dh: DHParams) -> Mat3:
    """Analytic Jacobian d(wrist position)/dq [m/rad], rows x, y, z: with
    x, y, z and r as above, dr/dq3 = -a3 s23 - d4 c23 and dz/dq3 = a3 c23 - d4 s23,

        J = ((-y, -c1 z, c1 dr/dq3), (x, -s1 z, s1 dr/dq3), (0, r, dz/dq3))

    (evaluated by :mod:`components.controller_kernel`)."""
    j = controller_kernel.jacobian(dh.a2, dh.a3, dh.d3, dh.d4, q[0], q[1], q[2])
    return ((j[0], j[1], j[2]), (j[3], j[4], j[5]), (j[6], j[7], j[8]))


def wrist_velocity(q: Vec3, dq: Vec3, dh: DHParams) -> Vec3:
    """Wrist centre velocity J(q) dq [m/s]."""
    (j0, j1, j2), (j3, j4, j5), (j6, j7, j8) = jacobian(q, dh)
    w1, w2, w3 = dq
    return (j0 * w1 + j1 * w2 + j2 * w3, j3 * w1 + j4 * w2 + j5 * w3,
            j6 * w1 + j7 * w2 + j8 * w3)


def shoulder_radius(q: Vec3, dh: DHParams) -> float:
    """Signed reach r of the arm plane [m]; r = 0 is the shoulder singularity."""
    return (dh.a2 * math.cos(q[1]) + dh.a3 * math.cos(q[1] + q[2])
            - dh.d4 * math.sin(q[1] + q[2]))


def inverse_kinematics(pos: Vec3, dh: DHParams, shoulder: str = "left",
                       elbow: str = "up") -> Vec3:
    """Joint angles [rad] that put the wrist centre at ``pos`` [m].

    Branches: ``shoulder="right"`` takes r >= 0 (the zero pose is a right-arm
    pose), ``"left"`` takes r <= 0; ``elbow="up"`` puts the elbow above the
    shoulder-to-wrist line in the arm plane, ``"down"`` below it. q1 is in
    (-pi, pi], q2 and q3 in (-pi, pi].

    Raises
    ------
    WorkspaceError
        If ``pos`` is out of reach or inside the cylinder of radius d3 about z0.
    """
    if shoulder not in SHOULDERS or elbow not in ELBOWS:
        raise ValueError(f"branch must be shoulder in {SHOULDERS}, elbow in "
                         f"{ELBOWS}; got {shoulder!r}, {elbow!r}")
    x, y, z = pos
    rho2 = x * x + y * y - dh.d3 * dh.d3
    if rho2 < 0.0:
        raise WorkspaceError(
            f"{pos} lies within d3 = {dh.d3} m of the z0 axis: no arm reaches it")
    r = math.sqrt(rho2) * (1.0 if shoulder == "right" else -1.0)
    q1 = math.atan2(y, x) - math.atan2(-dh.d3, r)
    q1 = math.atan2(math.sin(q1), math.cos(q1))

    # Planar two-link problem in (r, z): link a2, then a forearm of length L at
    # angle q2 + q3 + beta, beta = atan2(d4, a3).
    forearm = math.hypot(dh.a3, dh.d4)
    beta = math.atan2(dh.d4, dh.a3)
    cos_e = (r * r + z * z - dh.a2 ** 2 - forearm ** 2) / (2.0 * dh.a2 * forearm)
    if not -1.0 <= cos_e <= 1.0:
        raise WorkspaceError(f"{pos} is out of the arm's reach")
    # The elbow lies above the line to the wrist when the forearm turns
    # clockwise relative to the upper arm as seen with the wrist ahead (r > 0).
    reach_sign = 1.0 if r >= 0.0 else -1.0
    bend = -reach_sign * math.acos(cos_e)
    if elbow == "down":
        bend = -bend
    q2 = math.atan2(z, r) - math.atan2(forearm * math.sin(bend),
                                      dh.a2 + forearm * math.cos(bend))
    q3 = bend - beta
    wrap = lambda a: math.atan2(math.sin(a), math.cos(a))  # noqa: E731
    return (q1, wrap(q2), wrap(q3))
