"""Linearized models of the plant (three DC motors and the arm) with python-control.

The plant ``components.plant.derivatives`` (state q, dq, i; input v, tau_ext) is
linearized about operating points of the paper's circle, where the arm moves: joint 1
turns at about pi rad/s while q2, q3 stay constant. The operating point at time t is the
circle's inverse kinematics on the scenarios' branch (shoulder left, elbow up) with the
voltages and currents that hold the arm exactly on the circle (inverse dynamics):

    tau = M(q) ddq + C(q, dq) dq + g(q) + Bm r^2 dq,   i = tau / (r Km),
    v   = Ra i + La di/dt + Kb r dq.

That is a point of a trajectory, not an equilibrium; the linear model is the frozen-time
model of the deviations about it (the usual decoupled-design setting). The start point
(at rest, zero currents, an equilibrium only up to gravity) is linearized the same way.

The Jacobian is computed by central differences with a step of 1e-6 relative (1e-7
absolute floor); the entries that are linear in the state (the electrical rows, the
current and voltage columns) are exact to rounding, and the tests check the others against
an independent finite-difference model (python-control's ``linearize``) and against the
hand-derived entries.

Per-joint model used for the decoupled design (:func:`joint_model`): joint k alone, its
inertia the diagonal entry M_kk = D_kk(q) + Jm r^2, its viscous friction Bm r^2, its
gravity stiffness dg_k/dq_k, and the motor:

    q_k/v_k = r Km / ((M_kk s^2 + Bm r^2 s + dg_k/dq_k)(La s + Ra) + r Km Kb r s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from puma_cosim.components import dynamics, kinematics, plant, trajectory
from puma_cosim.components.params import PlantParams

STATES = ["q[1]", "q[2]", "q[3]", "dq[1]", "dq[2]", "dq[3]", "i[1]", "i[2]", "i[3]"]
INPUTS = ["v[1]", "v[2]", "v[3]"]
OUTPUTS = ["q[1]", "q[2]", "q[3]"]
BRANCH = ("left", "up")


@dataclass(frozen=True)
class OperatingPoint:
    """A point of the closed loop's nominal motion: state x [q, dq, i] and voltage v."""

    t: float
    x: tuple
    v: tuple
    label: str = ""


def _circle_q(t: float, tp, dh, branch=BRANCH, q1_near: float | None = None):
    pos, vel = trajectory.reference(t, tp)
    q = list(kinematics.inverse_kinematics(pos, dh, *branch))
    if q1_near is not None:                 # keep q1 continuous (2 pi wraps)
        q[0] += 2 * math.pi * round((q1_near - q[0]) / (2 * math.pi))
    return tuple(q)


def circle_point(t: float, p: PlantParams = None,
                 tp: trajectory.CircleTrajectoryParams = None, branch=BRANCH,
                 eps: float = 1e-5) -> OperatingPoint:
    """The operating point of the circle at time ``t`` [s] (see the module docstring).

    Joint rates and accelerations come from central differences of the inverse
    kinematics in time (step ``eps`` [s]); the currents from the inverse dynamics.
    """
    p = p or PlantParams()
    tp = tp or trajectory.CircleTrajectoryParams()
    dh = p.arm.dh
    q0 = _circle_q(t, tp, dh, branch)

    def qat(s):
        return np.array(_circle_q(s, tp, dh, branch, q1_near=q0[0]))

    qs = [qat(t + k * eps) for k in (-2, -1, 0, 1, 2)]
    dq = (qs[3] - qs[1]) / (2 * eps)

    def current(qv, dqv, ddqv):
        k = plant.constants(p)
        d, c, g = dynamics.terms(tuple(qv), tuple(dqv), k.model)
        m = np.array([[d[0], d[1], d[2]], [d[1], d[3], d[4]], [d[2], d[4], d[5]]])
        tau = m @ ddqv + np.asarray(c) + np.asarray(g) + np.asarray(k.br2) * dqv
        return tau / np.asarray(k.rkm)

    def state_at(j):           # j indexes qs; needs j-1, j+1
        dqj = (qs[j + 1] - qs[j - 1]) / (2 * eps)
        ddqj = (qs[j + 1] - 2 * qs[j] + qs[j - 1]) / eps ** 2
        return dqj, current(qs[j], dqj, ddqj)

    _, i_m = state_at(1)
    _, i_0 = state_at(2)
    _, i_p = state_at(3)
    di = (i_p - i_m) / (2 * eps)
    k = plant.constants(p)
    v = np.asarray(p.motors.Ra) * i_0 + np.asarray(p.motors.La) * di + np.asarray(k.kbr) * dq
    return OperatingPoint(t, tuple(qs[2]) + tuple(dq) + tuple(i_0), tuple(v), f"circle t={t:g} s")


def start_point(q_start, p: PlantParams = None) -> OperatingPoint:
    """The scenarios' start: at rest, zero currents, zero voltage."""
    return OperatingPoint(0.0, tuple(q_start) + (0.0,) * 6, (0.0, 0.0, 0.0), "start")


def jacobians(x0, u0, p: PlantParams = None, rel: float = 1e-6, floor: float = 1e-7):
    """(A, B) = (df/dx, df/dv) of ``plant.derivatives`` at state ``x0``, voltage ``u0``
    (tau_ext = 0), by central differences."""
    p = p or PlantParams()
    x0 = np.asarray(x0, float)
    u0 = np.asarray(list(u0) + [0.0] * (6 - len(u0)), float)

    def f(x, u):
        return np.asarray(plant.derivatives(0.0, list(x), list(u), p))

    a = np.empty((9, 9))
    for j in range(9):
        d = max(abs(x0[j]) * rel, floor)
        xp, xm = x0.copy(), x0.copy()
        xp[j] += d
        xm[j] -= d
        a[:, j] = (f(xp, u0) - f(xm, u0)) / (2 * d)
    b = np.empty((9, 3))
    for j in range(3):
        up, um = u0.copy(), u0.copy()
        up[j] += 1.0
        um[j] -= 1.0
        b[:, j] = (f(x0, up) - f(x0, um)) / 2.0      # exact: f is affine in v
    return a, b


def linearize(op: OperatingPoint, p: PlantParams = None) -> control.StateSpace:
    """State-space model of the deviations about ``op``: inputs v[1..3] [V], outputs
    q[1..3] [rad], states q, dq, i (named)."""
    a, b = jacobians(op.x, op.v, p)
    c = np.hstack([np.eye(3), np.zeros((3, 6))])
    return control.ss(a, b, c, np.zeros((3, 3)), states=STATES, inputs=INPUTS,
                      outputs=OUTPUTS, name="plant")


def transfer_matrix(sys: control.StateSpace) -> list[list[control.TransferFunction]]:
    """The 3 x 3 transfer functions q_i / v_j of ``sys`` (row i, column j)."""
    return [[control.ss2tf(sys[i, j]) for j in range(3)] for i in range(3)]


def frequency_response(sys: control.StateSpace, omega: float) -> np.ndarray:
    """G(j omega), 3 x 3 complex."""
    a, b, c = sys.A, sys.B, sys.C
    return c @ np.linalg.solve(1j * omega * np.eye(a.shape[0]) - a, b)


def rga(g: np.ndarray) -> np.ndarray:
    """Relative gain array G .* inv(G)^T (magnitudes near the identity: little coupling)."""
    return g * np.linalg.inv(g).T


def coupling(sys: control.StateSpace, omega: float) -> dict:
    """How strongly the joints couple at frequency ``omega`` [rad/s].

    Returns ``ratio`` (|G_ij| / |G_ii|, row i, 3 x 3), ``rga`` (3 x 3 magnitudes) and
    ``max_offdiag_ratio``.
    """
    g = frequency_response(sys, omega)
    ratio = np.abs(g) / np.abs(np.diag(g))[:, None]
    lam = np.abs(rga(g))
    off = ratio[~np.eye(3, dtype=bool)]
    return {"omega": omega, "ratio": ratio, "rga": lam, "max_offdiag_ratio": float(off.max())}


def joint_constants(op: OperatingPoint, p: PlantParams = None) -> list[dict]:
    """Per-joint constants of the decoupled model at ``op``: inertia ``J`` = M_kk
    [kg m^2], viscous ``b`` [N m s/rad], gravity stiffness ``kg`` [N m/rad], ``rkm``
    [N m/A], ``kbr`` [V s/rad], ``Ra``, ``La``."""
    p = p or PlantParams()
    k = plant.constants(p)
    q = op.x[0:3]
    d = dynamics.mass_matrix(q, p.arm)
    eps = 1e-6
    out = []
    for j in range(3):
        qp, qm = list(q), list(q)
        qp[j] += eps
        qm[j] -= eps
        kg = (dynamics.gravity(qp, p.arm)[j] - dynamics.gravity(qm, p.arm)[j]) / (2 * eps)
        out.append({"J": d[j][j] + k.jr2[j], "b": k.br2[j], "kg": kg, "rkm": k.rkm[j],
                    "kbr": k.kbr[j], "Ra": p.motors.Ra[j], "La": p.motors.La[j]})
    return out


def joint_model(c: dict, gravity: bool = True) -> control.TransferFunction:
    """q_k / v_k [rad/V] of the decoupled joint with constants ``c`` (:func:`joint_constants`)."""
    kg = c["kg"] if gravity else 0.0
    mech = np.array([c["J"], c["b"], kg])
    elec = np.array([c["La"], c["Ra"]])
    den = np.polyadd(np.polymul(mech, elec), [c["rkm"] * c["kbr"], 0.0])
    return control.tf([c["rkm"]], den, inputs="v", outputs="q")


def decoupled_closed_loop_poles(sys: control.StateSpace, kp, kd) -> tuple[np.ndarray, list]:
    """Poles of the full coupled linear loop with the per-joint PD v = -Kp q - Kd dq,
    and of the three decoupled loops (for comparison)."""
    k = np.hstack([np.diag(kp), np.diag(kd), np.zeros((3, 3))])
    full = np.linalg.eigvals(sys.A - sys.B @ k)
    return full, None
