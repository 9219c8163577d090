"""Inverse-Jacobian strategy: task-space errors to joint-space errors.

    dq = J(q)^-1 dX,   ddq = J(q)^-1 dXdot          (paper equation 7)

with J from the controller's own kinematic parameters (a :class:`DHParams`;
scenario B uses 0.5 a2, 0.8 a3, 1.4 d3). The 3 x 3 system is solved in closed
form (adjugate over determinant) in plain floats.

Singularities. The smallest singular value of J is bounded from below by the
estimate

    sigma_est = |det J| / ||adj J||_F,   sigma_min / sqrt(3) <= sigma_est <= sigma_min

(since J^-1 = adj J / det J and ||A||_2 <= ||A||_F <= sqrt(3) ||A||_2).
While sigma_est >= ``sigma_onset`` the exact inverse is used. Below it the
map switches to damped least squares

    dq = J^T (J J^T + lambda^2 I)^-1 dX,
    lambda^2 = lambda_max^2 (1 - (sigma_est / sigma_onset)^2),

so lambda grows continuously from 0 at the onset to lambda_max at an exact
singularity (Nakamura and Hanafusa's variable damping). With damping active
every singular direction is amplified at most 1/(2 lambda), so at the
singularity ||dq|| <= ||dX|| / (2 lambda_max); results are never NaN for
finite inputs. ``damped`` reports whether damping was active.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import controller_kernel
from .kinematics import Mat3, jacobian
from .params import DHParams, Vec3


@dataclass(frozen=True)
class SingularityParams:
    """Singularity handling of the inverse-Jacobian map.

    Parameters
    ----------
    sigma_onset : float
        Estimated smallest singular value of J below which damping starts
        [m/rad]. Default 1e-3: along the paper's circle sigma_est stays above
        0.11 m/rad (0.05 with scenario B's controller kinematics), and at the
        start point (r = 8.9 mm from the shoulder singularity) it is
        8.4e-3 m/rad, so the paper's scenarios run on the exact inverse.
    lambda_max : float
        Damping at an exact singularity [m/rad]. Default 1e-3, so a task error
        of 1 mm maps to at most 0.5 rad of joint error there.
    """

    sigma_onset: float = 1e-3
    lambda_max: float = 1e-3

    def __post_init__(self) -> None:
        if not (self.sigma_onset > 0.0 and self.lambda_max > 0.0):
            raise ValueError("sigma_onset and lambda_max must be > 0")


def _adjugate(m: Mat3) -> Mat3:
    (a, b, c), (d, e, f), (g, h, i) = m
    return ((e * i - f * h, c * h - b * i, b * f - c * e),
            (f * g - d * i, a * i - c * g, c * d - a * f),
            (d * h - e * g, b * g - a * h, a * e - b * d))


def apply(m: Mat3, v: Vec3) -> Vec3:
    """The product m v of a 3x3 matrix (tuple rows) and a 3-vector."""
    return (m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2])


def sigma_min_estimate(j: Mat3) -> float:
    """Lower estimate |det J| / ||adj J||_F of the smallest singular value [m/rad].

    Within a factor sqrt(3) of the true value; 0 for a singular J (and for J = 0).
    """
    adj = _adjugate(j)
    det = j[0][0] * adj[0][0] + j[0][1] * adj[1][0] + j[0][2] * adj[2][0]
    norm = math.sqrt(sum(x * x for row in adj for x in row))
    return abs(det) / norm if norm > 0.0 else 0.0


def inverse_map(j: Mat3, sing: SingularityParams = SingularityParams()
                ) -> tuple[Mat3, bool, float]:
    """The matrix M with dq = M dX: J^-1, or the damped pseudo-inverse near a singularity
    (evaluated by :mod:`components.controller_kernel`).

    Parameters
    ----------
    j : 3x3 tuple rows
        Jacobian [m/rad].
    sing : SingularityParams

    Returns
    -------
    m : 3x3 tuple rows
        [rad/m].
    damped : bool
        True if damped least squares was used.
    lam : float
        The damping lambda used [m/rad] (0 when not damped).
    """
    (j0, j1, j2), (j3, j4, j5), (j6, j7, j8) = j
    m0, m1, m2, m3, m4, m5, m6, m7, m8, damped, lam = controller_kernel.inverse_map(
        (j0, j1, j2, j3, j4, j5, j6, j7, j8), sing.sigma_onset, sing.lambda_max)
    return ((m0, m1, m2), (m3, m4, m5), (m6, m7, m8)), damped, lam


def joint_errors(q: Vec3, dx: Vec3, dxdot: Vec3, dh: DHParams,
                 sing: SingularityParams = SingularityParams()
                 ) -> tuple[Vec3, Vec3, bool]:
    """Joint-space errors from task-space errors (inverse-Jacobian strategy).

    Parameters
    ----------
    q : 3 floats
        Measured joint angles [rad] at which J is evaluated.
    dx : 3 floats
        Task-space position error Xd - X [m].
    dxdot : 3 floats
        Task-space velocity error Xd_dot - X_dot [m/s].
    dh : DHParams
        The controller's kinematic parameters.
    sing : SingularityParams

    Returns
    -------
    dq : 3 floats
        Joint position error [rad].
    ddq : 3 floats
        Joint rate error [rad/s].
    damped : bool
        Damped least squares was active.
    """
    m, damped, _ = inverse_map(jacobian(q, dh), sing)
    return apply(m, dx), apply(m, dxdot), damped
