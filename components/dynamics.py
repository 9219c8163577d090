"""Rigid-body dynamics of the PUMA 560 arm, joints 1-3, wrist links rigid.

    D(q) ddq + C(q, dq) dq + g(q) = tau

One primitive, :func:`rne` (recursive Newton-Euler, standard DH frames,
after Craig / Corke's ``rne_dh``), defines the model. Everything else is
derived from it:

* the *explicit* (closed-form) model used in the inner loop. For this chain
  (joint 1 vertical, joints 2 and 3 parallel, alpha_2 = 0) every entry of
  D(q) is a trigonometric polynomial in (q2, q3) with the 13 terms

      1, cos/sin of  q2, q2+q3, q3, 2 q2, 2 q2+2 q3, 2 q2+q3

  (every point of links 2 and 3 moves affinely in cos/sin of q2 and q2+q3 in
  frame 1, and the kinetic energy is quadratic in those), and the potential
  energy is a combination of 1 and cos/sin of q2 and q2+q3. The coefficients
  are identified *exactly* (linear least squares, a well-posed square-ish
  system) from ``rne`` once per :class:`~components.params.ArmParams`
  (inertia columns from ``rne(q, 0, e_j)`` without gravity, gravity load from
  ``rne(q, 0, 0)``), and the fit is checked at fresh poses against ``rne``;
  a residual above 1e-10 relative raises. D and g are then closed forms, the
  Coriolis matrix C is the Christoffel form of the analytic dD/dq (so
  dD/dt - 2C is skew-symmetric by construction), and c = C dq.
* :func:`mass_matrix_rne`, :func:`gravity_rne`, :func:`coriolis_rne`: the
  same quantities straight from ``rne``, for verification.

Links 4, 5 and 6 (wrist joints locked at q4 = q5 = q6 = 0) are lumped into
link 3 as one composite body, expressed in frame 3, once per parameter set.
Wrist DH (Corke's ``puma560``): alpha4 = +90 deg, alpha5 = -90 deg,
alpha6 = 0, a4 = a5 = a6 = 0, d5 = d6 = 0, d4 from :class:`DHParams`.

Plain Python floats throughout (numpy's per-call overhead dominates 3x3
work). Angles [rad], rates [rad/s], torques [N m], inertias [kg m^2],
energies [J].
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple, Sequence

from . import fitted_arms, plant_kernel
from .memo import per_parameter_set
from .params import ArmParams, Vec3

Mat3 = tuple[Vec3, Vec3, Vec3]

_HALF_PI = 0.5 * math.pi

# Frequencies (n2, n3) of the basis cos/sin(n2 q2 + n3 q3), after the constant.
FREQUENCIES: tuple[tuple[int, int], ...] = ((1, 0), (1, 1), (0, 1), (2, 0), (2, 2), (2, 1))
# D entries in the order (11, 12, 13, 22, 23, 33).
_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


# --- small helpers for the (non-hot) rne primitive ------------------------------
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _matvec(m, v):
    return (m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2])


def _matTvec(m, v):
    return (m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
            m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
            m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2])


def _matmul(a, b):
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3))
                 for i in range(3))


def _transpose(a):
    return tuple(tuple(a[j][i] for j in range(3)) for i in range(3))


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _dh_rotation(theta: float, alpha: float) -> Mat3:
    """Rz(theta) Rx(alpha): axes of frame i in frame i-1."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return ((ct, -st * ca, st * sa), (st, ct * ca, -ct * sa), (0.0, sa, ca))


class Body(NamedTuple):
    """One rigid body in its DH frame: joint alpha [rad], a, d [m], mass [kg],
    COM [m] and inertia tensor about the COM [kg m^2], in the link frame."""

    alpha: float
    a: float
    d: float
    mass: float
    com: Vec3
    inertia: Mat3


class ArmModel(NamedTuple):
    """Everything derived once from an :class:`ArmParams`.

    ``bodies`` are links 1, 2 and the composite 3-6. ``d_coef`` holds the 22
    coefficients of the explicit D(q) in the order of ``_PATTERN`` (see
    :func:`terms`). ``v_coef`` holds (V0, A_q2, B_q2, A_q23, B_q23) of the
    potential energy V = V0 + A_q2 cos q2 + B_q2 sin q2 + A_q23 cos(q2+q3)
    + B_q23 sin(q2+q3) [J], V = sum m_k g0 z_k (zero with every COM at z0 = 0).
    """

    bodies: tuple[Body, Body, Body]
    gravity: float
    d_coef: tuple[float, ...]
    v_coef: tuple[float, float, float, float, float]
    closed_form: plant_kernel.Coefficients       # d_coef and v_coef for the inner loop


def _composite(arm: ArmParams) -> Body:
    """Links 3..6 at q4 = q5 = q6 = 0 as one body in frame 3."""
    dh = arm.dh
    # Rotation and origin of frames 3, 4, 5, 6 expressed in frame 3.
    wrist = ((_HALF_PI, 0.0, dh.d4), (-_HALF_PI, 0.0, 0.0), (0.0, 0.0, 0.0))
    rot = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    org = (0.0, 0.0, 0.0)
    frames = [(rot, org)]
    for alpha, a, d in wrist:
        step = _dh_rotation(0.0, alpha)
        org = _add(org, _matvec(rot, (a, 0.0, d)))      # a along x_i, d along z_{i-1}
        rot = _matmul(rot, step)
        frames.append((rot, org))
    links = arm.links[2:6]
    mass = sum(link.mass for link in links)
    coms = [_add(o, _matvec(r, link.com)) for (r, o), link in zip(frames, links)]
    com = tuple(sum(link.mass * c[k] for link, c in zip(links, coms)) / mass
                for k in range(3)) if mass > 0.0 else (0.0, 0.0, 0.0)
    inertia = [[0.0] * 3 for _ in range(3)]
    for (r, _), link, c in zip(frames, links, coms):
        diag = ((link.inertia[0], 0.0, 0.0), (0.0, link.inertia[1], 0.0),
                (0.0, 0.0, link.inertia[2]))
        rot_i = _matmul(_matmul(r, diag), _transpose(r))
        dvec = tuple(c[k] - com[k] for k in range(3))
        d2 = sum(x * x for x in dvec)
        for i in range(3):
            for j in range(3):
                inertia[i][j] += rot_i[i][j] + link.mass * (
                    (d2 if i == j else 0.0) - dvec[i] * dvec[j])
    return Body(-_HALF_PI, dh.a3, dh.d3, mass, com, tuple(tuple(row) for row in inertia))


def _bodies(arm: ArmParams) -> tuple[Body, Body, Body]:
    def diag(v):
        return ((v[0], 0.0, 0.0), (0.0, v[1], 0.0), (0.0, 0.0, v[2]))
    l1, l2 = arm.links[0], arm.links[1]
    return (Body(_HALF_PI, 0.0, 0.0, l1.mass, l1.com, diag(l1.inertia)),
            Body(0.0, arm.dh.a2, 0.0, l2.mass, l2.com, diag(l2.inertia)),
            _composite(arm))


# --- the primitive ------------------------------------------------------------------
def rne_bodies(q: Sequence[float], dq: Sequence[float], ddq: Sequence[float],
               bodies: Sequence[Body], gravity: float) -> list[float]:
    """Recursive Newton-Euler on explicit bodies; see :func:`rne`."""
    w = (0.0, 0.0, 0.0)
    wd = (0.0, 0.0, 0.0)
    vd = (0.0, 0.0, gravity)          # base accelerates up: gravity along -z0
    rots, pstars, forces, moments = [], [], [], []
    for j, body in enumerate(bodies):
        rot = _dh_rotation(q[j], body.alpha)
        sa, ca = math.sin(body.alpha), math.cos(body.alpha)
        pstar = (body.a, body.d * sa, body.d * ca)    # origin i from i-1, in frame i
        z_qd = (0.0, 0.0, dq[j])
        wd = _matTvec(rot, _add(_add(wd, (0.0, 0.0, ddq[j])), _cross(w, z_qd)))
        w = _matTvec(rot, _add(w, z_qd))
        vd = _add(_add(_cross(wd, pstar), _cross(w, _cross(w, pstar))), _matTvec(rot, vd))
        r = body.com
        vc = _add(_add(_cross(wd, r), _cross(w, _cross(w, r))), vd)
        force = tuple(body.mass * x for x in vc)
        iw = _matvec(body.inertia, w)
        moment = _add(_matvec(body.inertia, wd), _cross(w, iw))
        rots.append(rot)
        pstars.append(pstar)
        forces.append(force)
        moments.append(moment)
    tau = [0.0] * len(bodies)
    f = (0.0, 0.0, 0.0)
    n = (0.0, 0.0, 0.0)
    for j in range(len(bodies) - 1, -1, -1):
        pstar, r = pstars[j], bodies[j].com
        if j + 1 < len(bodies):
            rot_next = rots[j + 1]
            n = _matvec(rot_next, _add(n, _cross(_matTvec(rot_next, pstar), f)))
            f = _matvec(rot_next, f)
        n = _add(_add(n, _cross(_add(pstar, r), forces[j])), moments[j])
        f = _add(f, forces[j])
        sa, ca = math.sin(bodies[j].alpha), math.cos(bodies[j].alpha)
        tau[j] = n[1] * sa + n[2] * ca               # n . z_{j-1}, in frame j
    return tau


def rne(q: Sequence[float], dq: Sequence[float], ddq: Sequence[float],
        arm: ArmParams, gravity: float | None = None) -> list[float]:
    """Joint torques by recursive Newton-Euler.

    Parameters
    ----------
    q, dq, ddq : sequence of 3 float
        Joint angles [rad], rates [rad/s], accelerations [rad/s^2].
    arm : ArmParams
        Kinematic and inertial parameters.
    gravity : float, optional
        Gravity [m/s^2] along -z0; ``arm.gravity`` if None, 0 to omit it.

    Returns
    -------
    list of 3 float
        tau = D(q) ddq + C(q, dq) dq + g(q) [N m].
    """
    g0 = arm.gravity if gravity is None else gravity
    return rne_bodies(q, dq, ddq, model(arm).bodies, g0)


def mass_matrix_rne(q: Sequence[float], arm: ArmParams) -> list[list[float]]:
    """D(q) [kg m^2] column by column from ``rne(q, 0, e_j)`` without gravity."""
    bodies = model(arm).bodies
    cols = [rne_bodies(q, (0.0,) * 3, tuple(1.0 if k == j else 0.0 for k in range(3)),
                       bodies, 0.0) for j in range(3)]
    return [[cols[j][i] for j in range(3)] for i in range(3)]


def gravity_rne(q: Sequence[float], arm: ArmParams) -> list[float]:
    """g(q) [N m] from ``rne(q, 0, 0)``."""
    return rne_bodies(q, (0.0,) * 3, (0.0,) * 3, model(arm).bodies, arm.gravity)


def coriolis_rne(q: Sequence[float], dq: Sequence[float], arm: ArmParams) -> list[float]:
    """c = C(q, dq) dq [N m] from ``rne(q, dq, 0)`` without gravity."""
    return rne_bodies(q, dq, (0.0,) * 3, model(arm).bodies, 0.0)


# --- identification of the explicit model ------------------------------------------
def _basis(q2: float, q3: float) -> list[float]:
    row = [1.0]
    for n2, n3 in FREQUENCIES:
        angle = n2 * q2 + n3 * q3
        row += [math.cos(angle), math.sin(angle)]
    return row


def _potential_direct(q: Sequence[float], bodies: Sequence[Body], gravity: float) -> float:
    """sum m_k g z_k from forward kinematics of the body COMs [J]."""
    rot = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    org = (0.0, 0.0, 0.0)
    energy = 0.0
    for j, body in enumerate(bodies):
        ct, st = math.cos(q[j]), math.sin(q[j])
        org = _add(org, _matvec(rot, (body.a * ct, body.a * st, body.d)))
        rot = _matmul(rot, _dh_rotation(q[j], body.alpha))
        energy += body.mass * gravity * (org[2] + _matvec(rot, body.com)[2])
    return energy


def _solve_normal(rows: list[list[float]], rhs: list[float]) -> list[float]:
    """Least squares by the normal equations with partial pivoting (tiny sizes)."""
    n = len(rows[0])
    a = [[sum(r[i] * r[j] for r in rows) for j in range(n)] for i in range(n)]
    b = [sum(r[i] * y for r, y in zip(rows, rhs)) for i in range(n)]
    for k in range(n):
        p = max(range(k, n), key=lambda i: abs(a[i][k]))
        a[k], a[p], b[k], b[p] = a[p], a[k], b[p], b[k]
        for i in range(k + 1, n):
            m = a[i][k] / a[k][k]
            for j in range(k, n):
                a[i][j] -= m * a[k][j]
            b[i] -= m * b[k]
    x = [0.0] * n
    for k in range(n - 1, -1, -1):
        x[k] = (b[k] - sum(a[k][j] * x[j] for j in range(k + 1, n))) / a[k][k]
    return x


def _poses(count: int, seed: float) -> list[tuple[float, float]]:
    # Deterministic, well-spread (golden-ratio) sample of the (q2, q3) torus.
    phi1, phi2 = 0.7548776662466927, 0.5698402909980532
    return [(2.0 * math.pi * ((seed + k * phi1) % 1.0) - math.pi,
             2.0 * math.pi * ((seed + k * phi2) % 1.0) - math.pi) for k in range(count)]


def _identify(arm: ArmParams, bodies) -> ArmModel:
    g0 = arm.gravity
    fit = _poses(40, 0.1234)
    rows = [_basis(q2, q3) for q2, q3 in fit]
    samples = []
    for q2, q3 in fit:
        q = (0.0, q2, q3)
        cols = [rne_bodies(q, (0.0,) * 3, tuple(1.0 if k == j else 0.0 for k in range(3)),
                           bodies, 0.0) for j in range(3)]
        samples.append([cols[j][i] for i, j in _ENTRIES])
    d_coef = _compact([_solve_normal(rows, [s[e] for s in samples])
                       for e in range(len(_ENTRIES))])
    vrows = [[1.0, math.cos(q2), math.sin(q2), math.cos(q2 + q3), math.sin(q2 + q3)]
             for q2, q3 in fit]
    v_coef = tuple(_solve_normal(vrows, [_potential_direct((0.0, q2, q3), bodies, g0)
                                         for q2, q3 in fit]))
    result = _assembled(bodies, g0, d_coef, v_coef)
    # Check the closed form against the primitive at poses not used in the fit.
    scale_d = max(abs(x) for s in samples for x in s) or 1.0
    scale_g = g0 * sum(b.mass for b in bodies) * (arm.dh.a2 + arm.dh.d4 + arm.dh.a3) or 1.0
    for k, (q2, q3) in enumerate(_poses(6, 0.777)):
        q = (0.3 * k, q2, q3)
        dq = (0.7 - 0.2 * k, 1.1 + 0.1 * k, -0.9 + 0.3 * k)
        dmat = mass_matrix_closed(q, result)
        dref = [[rne_bodies(q, (0.0,) * 3, tuple(1.0 if k2 == j else 0.0 for k2 in range(3)),
                            bodies, 0.0)[i] for j in range(3)] for i in range(3)]
        err_d = max(abs(dmat[i][j] - dref[i][j]) for i in range(3) for j in range(3))
        err_g = max(abs(a - b) for a, b in zip(gravity_closed(q, result),
                                               rne_bodies(q, (0.0,) * 3, (0.0,) * 3, bodies, g0)))
        err_c = max(abs(a - b) for a, b in zip(coriolis_closed(q, dq, result),
                                               rne_bodies(q, dq, (0.0,) * 3, bodies, 0.0)))
        if err_d > 1e-10 * scale_d or err_c > 1e-10 * scale_d * 4 or err_g > 1e-10 * scale_g:
            raise ArithmeticError(
                f"explicit PUMA model does not reproduce rne (|dD| = {err_d:.3g}, "
                f"|dc| = {err_c:.3g}, |dg| = {err_g:.3g}): the arm is outside the "
                "structure the closed form assumes")
    return result


@lru_cache(maxsize=64)
def _model_by_value(arm: ArmParams) -> ArmModel:
    fit = fitted_arms.FITS.get(repr(arm))          # the paper's arm: fitted before
    if fit is None:
        return _identify(arm, _bodies(arm))
    return _assembled(_bodies(arm), arm.gravity, *fit)


def _assembled(bodies, g0: float, d_coef, v_coef) -> ArmModel:
    """The model of ``bodies`` under gravity ``g0`` [m/s^2] from its fitted coefficients."""
    return ArmModel(bodies, g0, d_coef, v_coef, plant_kernel.arm_coefficients(d_coef, v_coef))


@per_parameter_set
def model(arm: ArmParams) -> ArmModel:
    """The derived model of ``arm``, built once per parameter set (by identity, then by
    value)."""
    return _model_by_value(arm)


# --- the explicit model ---------------------------------------------------------------
# Which basis terms each D entry holds for this chain, for any lengths and inertias
# (in frame 1, z0 is y1 and joints 2, 3 turn about z1): D11 is |z0 x p|^2-like and has no
# first-harmonic terms in q2 or q2+q3; D12 pairs a rotation about z0 with one about
# z1 (first harmonics of q2 and q2+q3); D13 the same for link 3 only; D22 and D23 depend
# on q3 only; D33 is constant. Indices into the 13-term basis row of ``_basis``.
_PATTERN = ((0, 5, 6, 7, 8, 9, 10, 11, 12),   # D11: 1, q3, 2q2, 2q2+2q3, 2q2+q3
            (1, 2, 3, 4),                       # D12: q2, q2+q3
            (3, 4),                             # D13: q2+q3
            (0, 5, 6),                          # D22: 1, q3
            (0, 5, 6),                          # D23: 1, q3
            (0,))                               # D33: 1


def _compact(d_full):
    """Keep the pattern's coefficients; fail if any other one is not negligible."""
    scale = max(abs(x) for row in d_full for x in row) or 1.0
    for e, (row, keep) in enumerate(zip(d_full, _PATTERN)):
        for k, x in enumerate(row):
            if k not in keep and abs(x) > 1e-11 * scale:
                raise ArithmeticError(f"D entry {_ENTRIES[e]} has basis term {k} = {x!r}, "
                                      "outside the structure of the explicit model")
    return tuple(row[k] for row, keep in zip(d_full, _PATTERN) for k in keep)


def _trig(q2: float, q3: float) -> tuple[float, ...]:
    """cos, sin of the six basis angles, from four library calls."""
    c2, s2, c3, s3 = math.cos(q2), math.sin(q2), math.cos(q3), math.sin(q3)
    c23 = c2 * c3 - s2 * s3
    s23 = s2 * c3 + c2 * s3
    return (c2, s2, c23, s23, c3, s3,
            c2 * c2 - s2 * s2, 2.0 * s2 * c2,
            c23 * c23 - s23 * s23, 2.0 * s23 * c23,
            c2 * c23 - s2 * s23, s2 * c23 + c2 * s23)


def _partials(q: Sequence[float], m: ArmModel):
    """D entries (11, 12, 13, 22, 23, 33), dD/dq2 and dD/dq3 entries (dD/dq1 = 0)."""
    c2, s2, c23, s23, c3, s3, ca, sa, cb, sb, cc, sc = _trig(q[1], q[2])
    (p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14,
     p15, p16, p17, p18, p19, p20, p21) = m.d_coef
    d = (p0 + p1 * c3 + p2 * s3 + p3 * ca + p4 * sa + p5 * cb + p6 * sb + p7 * cc + p8 * sc,
         p9 * c2 + p10 * s2 + p11 * c23 + p12 * s23,
         p13 * c23 + p14 * s23,
         p15 + p16 * c3 + p17 * s3,
         p18 + p19 * c3 + p20 * s3,
         p21)
    t5, t7 = p6 * cb - p5 * sb, p8 * cc - p7 * sc
    t12 = p12 * c23 - p11 * s23
    t13 = p14 * c23 - p13 * s23
    d2 = (2.0 * (p4 * ca - p3 * sa + t5 + t7), p10 * c2 - p9 * s2 + t12, t13, 0.0, 0.0, 0.0)
    d3 = (p2 * c3 - p1 * s3 + 2.0 * t5 + t7, t12, t13,
          p17 * c3 - p16 * s3, p20 * c3 - p19 * s3, 0.0)
    return d, d2, d3


def terms(q: Sequence[float], dq: Sequence[float], m: ArmModel):
    """D(q), c = C(q, dq) dq and g(q) in one pass (evaluated by :mod:`components.plant_kernel`).

    Parameters
    ----------
    q, dq : sequence of 3 float
        Joint angles [rad] and rates [rad/s].
    m : ArmModel
        From :func:`model`.

    Returns
    -------
    d : tuple of 6 float
        D11, D12, D13, D22, D23, D33 [kg m^2].
    c : tuple of 3 float
        Coriolis and centripetal torques C(q, dq) dq [N m], with C the
        Christoffel form: c = dD/dt dq - 1/2 grad_q(dq' D dq).
    g : tuple of 3 float
        Gravity torques dV/dq [N m].
    """
    d11, d12, d13, d22, d23, d33, c1, c2, c3, g2, g3 = plant_kernel.arm_terms(
        m.closed_form, q[1], q[2], dq[0], dq[1], dq[2])
    return (d11, d12, d13, d22, d23, d33), (c1, c2, c3), (0.0, g2, g3)


def _full(e) -> list[list[float]]:
    return [[e[0], e[1], e[2]], [e[1], e[3], e[4]], [e[2], e[4], e[5]]]


def mass_matrix_closed(q: Sequence[float], m: ArmModel) -> list[list[float]]:
    """D(q) [kg m^2] from the explicit model."""
    return _full(_partials(q, m)[0])


def gravity_closed(q: Sequence[float], m: ArmModel) -> tuple[float, float, float]:
    """g(q) [N m] from the explicit model."""
    return terms(q, (0.0, 0.0, 0.0), m)[2]


def coriolis_closed(q: Sequence[float], dq: Sequence[float], m: ArmModel):
    """c = C(q, dq) dq [N m] from the explicit model."""
    return terms(q, dq, m)[1]


# --- public API over ArmParams ------------------------------------------------------------
def mass_matrix(q: Sequence[float], arm: ArmParams) -> list[list[float]]:
    """Inertia matrix D(q) [kg m^2], 3x3, symmetric positive definite."""
    return mass_matrix_closed(q, model(arm))


def coriolis(q: Sequence[float], dq: Sequence[float], arm: ArmParams) -> tuple[float, ...]:
    """Coriolis and centripetal torques c = C(q, dq) dq [N m]."""
    return terms(q, dq, model(arm))[1]


def gravity(q: Sequence[float], arm: ArmParams) -> tuple[float, ...]:
    """Gravity torques g(q) = dV/dq [N m]."""
    return terms(q, (0.0, 0.0, 0.0), model(arm))[2]


def dmass_dq(q: Sequence[float], arm: ArmParams) -> list[list[list[float]]]:
    """Partial derivatives dD/dq_k [kg m^2/rad], k = 1, 2, 3 (dD/dq1 = 0)."""
    _, d2, d3 = _partials(q, model(arm))
    return [_full((0.0,) * 6), _full(d2), _full(d3)]


def coriolis_matrix(q: Sequence[float], dq: Sequence[float], arm: ArmParams) -> list[list[float]]:
    """Coriolis matrix C(q, dq) [kg m^2/s] in Christoffel form.

    C_ij = sum_k Gamma_ijk dq_k, Gamma_ijk = 1/2 (dD_ij/dq_k + dD_ik/dq_j - dD_jk/dq_i),
    so that C dq = c and dD/dt - 2 C is skew-symmetric.
    """
    dd = dmass_dq(q, arm)
    return [[sum(0.5 * (dd[k][i][j] + dd[j][i][k] - dd[i][j][k]) * dq[k] for k in range(3))
             for j in range(3)] for i in range(3)]


def potential_energy(q: Sequence[float], arm: ArmParams) -> float:
    """Gravitational potential energy [J], zero with every COM at z0 = 0."""
    v0, a2_, b2_, a23, b23 = model(arm).v_coef
    q23 = q[1] + q[2]
    return (v0 + a2_ * math.cos(q[1]) + b2_ * math.sin(q[1])
            + a23 * math.cos(q23) + b23 * math.sin(q23))


def potential_energy_direct(q: Sequence[float], arm: ArmParams) -> float:
    """The same potential [J] from the body COM heights (forward kinematics)."""
    return _potential_direct(q, model(arm).bodies, arm.gravity)


def kinetic_energy(q: Sequence[float], dq: Sequence[float], arm: ArmParams) -> float:
    """Kinetic energy of the arm 1/2 dq' D(q) dq [J] (motor rotors excluded)."""
    d = mass_matrix(q, arm)
    return 0.5 * sum(dq[i] * d[i][j] * dq[j] for i in range(3) for j in range(3))
