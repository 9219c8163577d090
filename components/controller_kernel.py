"""The controllers' inner loop in typed locals: Jacobian, inverse map, TS inference, scaling.

The equations are those of :mod:`components.kinematics` (the wrist centre and the
Jacobian), :mod:`components.task_space` (the inverse-Jacobian map and its damping),
:mod:`components.fuzzy` (equation 9 over the at most four active rules),
:mod:`components.scaling` (the scaling-factor mechanism) and
:mod:`components.controllers` (the fuzzy and PD laws). Those modules call these
functions, so each formula is evaluated here; only the laws stay written out once more
in ``controllers.fuzzy_voltage`` and ``pd_voltage``, readable and used by the continuous
reference (``puma_cosim.study.reference.monolithic``), and the tests hold the two to each
other. One float per local variable and no tuple or list between the pieces, so that
Cython compiles it to plain C arithmetic (docs/performance.md). The same source is the
pure-Python path, and every expression keeps its order of operations, so both give the
same bits. Lengths [m], angles [rad], voltages [V].
"""

from __future__ import annotations

try:
    import cython
except ImportError:                      # plain Python without Cython
    from . import cython_shim as cython

if cython.compiled:
    from cython.cimports.libc.math import cos, fabs, isfinite, sin, sqrt
else:
    from math import cos, fabs, isfinite, sin, sqrt

Mat9 = tuple   # (m11, m12, m13, m21, ..., m33), row-major


# ----------------------------------------------------------------------- kinematics
@cython.cfunc
@cython.inline
def _kinematics(a2: cython.double, a3: cython.double, d3: cython.double, d4: cython.double,
                q1: cython.double, q2: cython.double, q3: cython.double
                ) -> tuple[cython.double, cython.double, cython.double, cython.double,
                           cython.double, cython.double, cython.double, cython.double,
                           cython.double, cython.double, cython.double, cython.double]:
    """The wrist centre x, y, z [m], then the Jacobian [m/rad], row-major."""
    c1 = cos(q1)
    s1 = sin(q1)
    c2 = cos(q2)
    s2 = sin(q2)
    c23 = cos(q2 + q3)
    s23 = sin(q2 + q3)
    r = a2 * c2 + a3 * c23 - d4 * s23
    z = a2 * s2 + a3 * s23 + d4 * c23
    dr3 = -a3 * s23 - d4 * c23          # dr/dq3
    dz3 = a3 * c23 - d4 * s23           # dz/dq3
    x = c1 * r + s1 * d3
    y = s1 * r - c1 * d3
    return (x, y, z, -y, -c1 * z, c1 * dr3, x, -s1 * z, s1 * dr3, 0.0, r, dz3)


def jacobian(a2: float, a3: float, d3: float, d4: float, q1: float, q2: float, q3: float
             ) -> Mat9:
    """d(wrist position)/dq [m/rad] (components.kinematics), row-major."""
    x, y, z, j0, j1, j2, j3, j4, j5, j6, j7, j8 = _kinematics(a2, a3, d3, d4, q1, q2, q3)
    return (j0, j1, j2, j3, j4, j5, j6, j7, j8)


def wrist(a2: float, a3: float, d3: float, d4: float, q1: float, q2: float, q3: float,
          w1: float, w2: float, w3: float) -> tuple:
    """The wrist centre [m] and its velocity J(q) dq [m/s] (components.kinematics) at
    joint angles ``q`` [rad] and rates ``w`` [rad/s]: ((x, y, z), (vx, vy, vz))."""
    x, y, z, j0, j1, j2, j3, j4, j5, j6, j7, j8 = _kinematics(a2, a3, d3, d4, q1, q2, q3)
    return ((x, y, z),
            (j0 * w1 + j1 * w2 + j2 * w3, j3 * w1 + j4 * w2 + j5 * w3,
             j6 * w1 + j7 * w2 + j8 * w3))


@cython.cclass
class Wrist:
    """:func:`wrist` for one arm's DH lengths ``a2 a3 d3 d4`` [m], written into the
    caller's lists (a plant's outputs between steps)."""

    a2: cython.double
    a3: cython.double
    d3: cython.double
    d4: cython.double

    def __init__(self, a2: float, a3: float, d3: float, d4: float):
        self.a2, self.a3, self.d3, self.d4 = a2, a3, d3, d4

    def publish(self, q: list, w: list, pos: list, vel: list) -> None:
        """The wrist centre [m] into ``pos`` and its velocity [m/s] into ``vel`` at joint
        angles ``q`` [rad] and rates ``w`` [rad/s] (3 floats each)."""
        w1: cython.double = w[0]
        w2: cython.double = w[1]
        w3: cython.double = w[2]
        x, y, z, j0, j1, j2, j3, j4, j5, j6, j7, j8 = _kinematics(
            self.a2, self.a3, self.d3, self.d4, q[0], q[1], q[2])
        pos[0], pos[1], pos[2] = x, y, z
        vel[0] = j0 * w1 + j1 * w2 + j2 * w3
        vel[1] = j3 * w1 + j4 * w2 + j5 * w3
        vel[2] = j6 * w1 + j7 * w2 + j8 * w3


# ----------------------------------------------------------------------- inverse map
@cython.cfunc
@cython.inline
def _adjugate(m0: cython.double, m1: cython.double, m2: cython.double, m3: cython.double,
              m4: cython.double, m5: cython.double, m6: cython.double, m7: cython.double,
              m8: cython.double
              ) -> tuple[cython.double, cython.double, cython.double, cython.double,
                         cython.double, cython.double, cython.double, cython.double,
                         cython.double]:
    """The adjugate of a 3x3 matrix, row-major in and out."""
    return (m4 * m8 - m5 * m7, m2 * m7 - m1 * m8, m1 * m5 - m2 * m4,
            m5 * m6 - m3 * m8, m0 * m8 - m2 * m6, m2 * m3 - m0 * m5,
            m3 * m7 - m4 * m6, m1 * m6 - m0 * m7, m0 * m4 - m1 * m3)


@cython.cfunc
def _inverse(j0: cython.double, j1: cython.double, j2: cython.double, j3: cython.double,
             j4: cython.double, j5: cython.double, j6: cython.double, j7: cython.double,
             j8: cython.double, onset: cython.double, lambda_max: cython.double
             ) -> tuple[cython.double, cython.double, cython.double, cython.double,
                        cython.double, cython.double, cython.double, cython.double,
                        cython.double, cython.bint, cython.double]:
    """M with dq = M dX (components.task_space.inverse_map), row-major, then whether
    damped least squares was used and its lambda [m/rad] (0 for the exact inverse)."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = _adjugate(j0, j1, j2, j3, j4, j5, j6, j7, j8)
    det: cython.double = j0 * a0 + j1 * a3 + j2 * a6
    norm: cython.double = sqrt(a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3 + a4 * a4 + a5 * a5
                               + a6 * a6 + a7 * a7 + a8 * a8)
    sigma: cython.double = fabs(det) / norm if norm > 0.0 else 0.0
    inv: cython.double
    if sigma >= onset:
        inv = 1.0 / det
        return (a0 * inv, a1 * inv, a2 * inv, a3 * inv, a4 * inv, a5 * inv,
                a6 * inv, a7 * inv, a8 * inv, False, 0.0)
    ratio: cython.double = sigma / onset
    lam2: cython.double = lambda_max ** 2 * (1.0 - ratio * ratio)
    # A = J J^T + lam2 I (symmetric positive definite), M = J^T A^-1.
    b0: cython.double = j0 * j0 + j1 * j1 + j2 * j2 + lam2
    b1: cython.double = j0 * j3 + j1 * j4 + j2 * j5
    b2: cython.double = j0 * j6 + j1 * j7 + j2 * j8
    b3: cython.double = j3 * j0 + j4 * j1 + j5 * j2
    b4: cython.double = j3 * j3 + j4 * j4 + j5 * j5 + lam2
    b5: cython.double = j3 * j6 + j4 * j7 + j5 * j8
    b6: cython.double = j6 * j0 + j7 * j1 + j8 * j2
    b7: cython.double = j6 * j3 + j7 * j4 + j8 * j5
    b8: cython.double = j6 * j6 + j7 * j7 + j8 * j8 + lam2
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = _adjugate(b0, b1, b2, b3, b4, b5, b6, b7, b8)
    inv = 1.0 / (b0 * c0 + b1 * c3 + b2 * c6)
    c0 = c0 * inv
    c1 = c1 * inv
    c2 = c2 * inv
    c3 = c3 * inv
    c4 = c4 * inv
    c5 = c5 * inv
    c6 = c6 * inv
    c7 = c7 * inv
    c8 = c8 * inv
    return (j0 * c0 + j3 * c3 + j6 * c6, j0 * c1 + j3 * c4 + j6 * c7, j0 * c2 + j3 * c5 + j6 * c8,
            j1 * c0 + j4 * c3 + j7 * c6, j1 * c1 + j4 * c4 + j7 * c7, j1 * c2 + j4 * c5 + j7 * c8,
            j2 * c0 + j5 * c3 + j8 * c6, j2 * c1 + j5 * c4 + j8 * c7, j2 * c2 + j5 * c5 + j8 * c8,
            True, sqrt(lam2))


def inverse_map(j: Mat9, onset: float, lambda_max: float) -> tuple:
    """:func:`_inverse` of a row-major J: (m11, ..., m33, damped, lambda)."""
    return _inverse(j[0], j[1], j[2], j[3], j[4], j[5], j[6], j[7], j[8], onset, lambda_max)


# ----------------------------------------------------------------------- TS inference
@cython.cclass
class Surface:
    """A rule base ready for :func:`evaluate`: the universes' inverse half-widths [-]
    and the consequents a1, a2, a0 of rule (i, j) at 3 i + j (sets N, Z, P)."""

    inv_w1: cython.double
    inv_w2: cython.double
    a1: tuple
    a2: tuple
    a0: tuple

    def __init__(self, inv_w1: float, inv_w2: float, a1: tuple, a2: tuple, a0: tuple):
        self.inv_w1, self.inv_w2 = inv_w1, inv_w2
        self.a1, self.a2, self.a0 = a1, a2, a0


@cython.cfunc
@cython.inline
def _weighted(a: tuple, k: cython.Py_ssize_t, w00: cython.double, w01: cython.double,
              w10: cython.double, w11: cython.double) -> cython.double:
    """The weighted consequent coefficient of the four rules from rule k."""
    r00: cython.double = a[k]
    r01: cython.double = a[k + 1]
    r10: cython.double = a[k + 3]
    r11: cython.double = a[k + 4]
    return w00 * r00 + w01 * r01 + w10 * r10 + w11 * r11


@cython.cfunc
def _evaluate(s: Surface, z1: cython.double, z2: cython.double) -> cython.double:
    """Equation 9 over the at most four rules with non-zero weight
    (components.fuzzy.TSFuzzySystem.evaluate)."""
    i: cython.Py_ssize_t
    j: cython.Py_ssize_t
    t1: cython.double
    t2: cython.double
    u: cython.double = z1 * s.inv_w1
    if u >= 0.0:
        i = 1
        t1 = u if u < 1.0 else 1.0
    else:
        i = 0
        t1 = 1.0 + u if u > -1.0 else 0.0
    u = z2 * s.inv_w2
    if u >= 0.0:
        j = 1
        t2 = u if u < 1.0 else 1.0
    else:
        j = 0
        t2 = 1.0 + u if u > -1.0 else 0.0
    s1: cython.double = 1.0 - t1
    s2: cython.double = 1.0 - t2
    w00: cython.double = s1 * s2
    w01: cython.double = s1 * t2
    w10: cython.double = t1 * s2
    w11: cython.double = t1 * t2
    k: cython.Py_ssize_t = 3 * i + j        # rule (i, j); (i, j+1) = k+1; (i+1, j) = k+3
    c1: cython.double = _weighted(s.a1, k, w00, w01, w10, w11)
    c2: cython.double = _weighted(s.a2, k, w00, w01, w10, w11)
    c0: cython.double = _weighted(s.a0, k, w00, w01, w10, w11)
    return (c1 * z1 + c2 * z2 + c0) / (w00 + w01 + w10 + w11)


def evaluate(s: Surface, z1: float, z2: float) -> float:
    """f(z1, z2), equation 9 [-]."""
    return _evaluate(s, z1, z2)


# ----------------------------------------------------------------------- the laws
@cython.cclass
class Law:
    """Everything a controller's output reads besides its inputs and state.

    The controller's DH lengths ``a2 a3 d3 d4`` [m]; the inverse map's ``onset`` and
    ``lambda_max`` [m/rad]; the fuzzy law's ``surface``, ``Ku`` [V], ``ratio`` A2/A1 [s],
    ``v_max`` [V], the scaling mechanism's ``A0`` [1/rad] and per joint ``thr`` [rad],
    ``adaptive``; the feed-forward gains ``ff`` [V s/rad] (``feedforward`` on) and the
    ``integral`` switch with its gains ``ki`` [V/(rad s)]; the scaling state's growth
    rho A0 [1/(rad s)] and bounds ``top`` [1/rad]; the PD gains ``kp`` [V/rad], ``kd``
    [V s/rad] (``pd`` on).
    """

    a2: cython.double
    a3: cython.double
    d3: cython.double
    d4: cython.double
    onset: cython.double
    lambda_max: cython.double
    surface: Surface
    Ku: cython.double
    ratio: cython.double
    v_max: cython.double
    A0: cython.double
    thr1: cython.double
    thr2: cython.double
    thr3: cython.double
    adaptive: cython.bint
    feedforward: cython.bint
    ff1: cython.double
    ff2: cython.double
    ff3: cython.double
    integral: cython.bint
    ki1: cython.double
    ki2: cython.double
    ki3: cython.double
    growth: cython.double
    top1: cython.double
    top2: cython.double
    top3: cython.double
    pd: cython.bint
    kp1: cython.double
    kp2: cython.double
    kp3: cython.double
    kd1: cython.double
    kd2: cython.double
    kd3: cython.double

    def __init__(self, dh: tuple, singularity: tuple, surface: Surface | None = None,
                 Ku: float = 0.0, ratio: float = 0.0, v_max: float = 0.0, A0: float = 0.0,
                 threshold: tuple = (0.0, 0.0, 0.0), adaptive: bool = False,
                 ff: tuple | None = None, integral: bool = False,
                 kp: tuple | None = None, kd: tuple = (0.0, 0.0, 0.0),
                 ki: tuple = (0.0, 0.0, 0.0), growth: float = 0.0,
                 top: tuple = (0.0, 0.0, 0.0)):
        self.a2, self.a3, self.d3, self.d4 = dh
        self.onset, self.lambda_max = singularity
        self.surface = surface
        self.Ku, self.ratio, self.v_max, self.A0 = Ku, ratio, v_max, A0
        self.thr1, self.thr2, self.thr3 = threshold
        self.adaptive = adaptive
        self.feedforward = ff is not None
        self.ff1, self.ff2, self.ff3 = ff if ff is not None else (0.0, 0.0, 0.0)
        self.integral = integral
        self.ki1, self.ki2, self.ki3 = ki
        self.growth = growth
        self.top1, self.top2, self.top3 = top
        self.pd = kp is not None
        self.kp1, self.kp2, self.kp3 = kp if kp is not None else (0.0, 0.0, 0.0)
        self.kd1, self.kd2, self.kd3 = kd


@cython.cfunc
@cython.inline
def _clip(v: cython.double, top: cython.double) -> cython.double:
    return min(top, max(-top, v))


@cython.cfunc
def _output(law: Law, s1: cython.double, s2: cython.double, s3: cython.double,
            n1: cython.double, n2: cython.double, n3: cython.double, pos_ref, vel_ref, pos,
            vel, q, pos_dist
            ) -> tuple[cython.bint, cython.double, cython.double, cython.double,
                       cython.double, cython.double, cython.double, cython.double,
                       cython.double, cython.double, cython.bint]:
    """:func:`output` in C: whether inputs and results are finite, then v, A, dq and
    damped."""
    pr1: cython.double = pos_ref[0]
    pr2: cython.double = pos_ref[1]
    pr3: cython.double = pos_ref[2]
    vr1: cython.double = vel_ref[0]
    vr2: cython.double = vel_ref[1]
    vr3: cython.double = vel_ref[2]
    p1: cython.double = pos[0]
    p2: cython.double = pos[1]
    p3: cython.double = pos[2]
    w1: cython.double = vel[0]
    w2: cython.double = vel[1]
    w3: cython.double = vel[2]
    q1: cython.double = q[0]
    q2: cython.double = q[1]
    q3: cython.double = q[2]
    d1: cython.double = pos_dist[0]
    d2: cython.double = pos_dist[1]
    d3: cython.double = pos_dist[2]
    if not (isfinite(pr1) and isfinite(pr2) and isfinite(pr3) and isfinite(vr1)
            and isfinite(vr2) and isfinite(vr3) and isfinite(p1) and isfinite(p2)
            and isfinite(p3) and isfinite(w1) and isfinite(w2) and isfinite(w3)
            and isfinite(q1) and isfinite(q2) and isfinite(q3) and isfinite(d1)
            and isfinite(d2) and isfinite(d3)):
        return (False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
    x, y, z, j0, j1, j2, j3, j4, j5, j6, j7, j8 = _kinematics(law.a2, law.a3, law.d3, law.d4,
                                                              q1, q2, q3)
    m0, m1, m2, m3, m4, m5, m6, m7, m8, damped, lam = _inverse(j0, j1, j2, j3, j4, j5, j6, j7, j8,
                                                       law.onset, law.lambda_max)
    x1: cython.double = pr1 - (p1 + d1)                     # task-space errors
    x2: cython.double = pr2 - (p2 + d2)
    x3: cython.double = pr3 - (p3 + d3)
    y1: cython.double = vr1 - w1
    y2: cython.double = vr2 - w2
    y3: cython.double = vr3 - w3
    e1: cython.double = m0 * x1 + m1 * x2 + m2 * x3          # joint-space errors
    e2: cython.double = m3 * x1 + m4 * x2 + m5 * x3
    e3: cython.double = m6 * x1 + m7 * x2 + m8 * x3
    de1: cython.double = m0 * y1 + m1 * y2 + m2 * y3
    de2: cython.double = m3 * y1 + m4 * y2 + m5 * y3
    de3: cython.double = m6 * y1 + m7 * y2 + m8 * y3
    v1: cython.double
    v2: cython.double
    v3: cython.double
    a1: cython.double = law.A0
    a2: cython.double = law.A0
    a3: cython.double = law.A0
    top: cython.double = law.v_max
    if law.pd:
        v1 = _clip(law.kp1 * e1 + law.kd1 * de1, top)
        v2 = _clip(law.kp2 * e2 + law.kd2 * de2, top)
        v3 = _clip(law.kp3 * e3 + law.kd3 * de3, top)
    else:
        if law.adaptive:
            a1 = s1 if fabs(e1) < law.thr1 else law.A0
            a2 = s2 if fabs(e2) < law.thr2 else law.A0
            a3 = s3 if fabs(e3) < law.thr3 else law.A0
        ku: cython.double = law.Ku
        r: cython.double = law.ratio
        v1 = ku * _evaluate(law.surface, a1 * e1, r * a1 * de1)
        v2 = ku * _evaluate(law.surface, a2 * e2, r * a2 * de2)
        v3 = ku * _evaluate(law.surface, a3 * e3, r * a3 * de3)
        if law.feedforward:                                  # J^-1 vel_ref, per joint
            v1 = v1 + law.ff1 * (m0 * vr1 + m1 * vr2 + m2 * vr3)
            v2 = v2 + law.ff2 * (m3 * vr1 + m4 * vr2 + m5 * vr3)
            v3 = v3 + law.ff3 * (m6 * vr1 + m7 * vr2 + m8 * vr3)
        if law.integral:
            v1 = v1 + n1
            v2 = v2 + n2
            v3 = v3 + n3
        v1 = _clip(v1, top)
        v2 = _clip(v2, top)
        v3 = _clip(v3, top)
    if not isfinite(v1 + v2 + v3 + e1 + e2 + e3):
        return (False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
    return (True, v1, v2, v3, a1, a2, a3, e1, e2, e3, damped)


def output(law: Law, state: tuple, pos_ref, vel_ref, pos, vel, q, pos_dist):
    """The outputs for the inputs held now (docs/controller.md): the voltages v [V], the
    scaling factors used A [1/rad] (None for the PD law), the joint errors dq [rad], 3
    each, and whether the inverse map was damped; or None if an input or a result is
    not finite.

    ``state``: the scaling state [1/rad] and the integral parts [V] of the fuzzy law;
    then the reference ``pos_ref`` [m] and ``vel_ref`` [m/s], the measured position
    ``pos`` [m] and velocity ``vel`` [m/s], the joint angles ``q`` [rad] and the
    position disturbance ``pos_dist`` [m], 3 each.
    """
    ok, v1, v2, v3, a1, a2, a3, e1, e2, e3, damped = _output(
        law, state[0], state[1], state[2], state[3], state[4], state[5], pos_ref, vel_ref,
        pos, vel, q, pos_dist)
    if not ok:
        return None
    return ((v1, v2, v3), None if law.pd else (a1, a2, a3), (e1, e2, e3), damped)


@cython.cfunc
@cython.inline
def _grown(s: cython.double, e: cython.double, thr: cython.double, inc: cython.double,
           top: cython.double, a0: cython.double) -> cython.double:
    return (s + inc if s + inc < top else top) if fabs(e) < thr else a0


def scale_next(s1: float, s2: float, s3: float, e1: float, e2: float, e3: float,
               t1: float, t2: float, t3: float, inc: float, top1: float, top2: float,
               top3: float, a0: float) -> tuple:
    """The scaling state after a step (components.scaling.scale_next): per joint, grown by
    ``inc`` up to its ``top`` while |e| < its threshold ``t``, else ``a0``."""
    return (_grown(s1, e1, t1, inc, top1, a0), _grown(s2, e2, t2, inc, top2, a0),
            _grown(s3, e3, t3, inc, top3, a0))


@cython.cfunc
@cython.inline
def _integrated(n: cython.double, v: cython.double, e: cython.double, ki: cython.double,
                h: cython.double, top: cython.double) -> cython.double:
    return n if fabs(v) >= top and e * v > 0.0 else n + ki * h * e


def integral_next(n1: float, n2: float, n3: float, v1: float, v2: float, v3: float,
                  e1: float, e2: float, e3: float, k1: float, k2: float, k3: float,
                  h: float, top: float) -> tuple:
    """The integral parts after a step of ``h`` [s] (components.controllers.integral_next):
    per joint n + ki h e, or n while the voltage v is held at the limit ``top`` in the
    direction the error e pushes it."""
    return (_integrated(n1, v1, e1, k1, h, top), _integrated(n2, v2, e2, k2, h, top),
            _integrated(n3, v3, e3, k3, h, top))


@cython.cclass
class Stepper:
    """A controller's state between communication steps and the outputs it published,
    stepped in place: what an FMU's doStep and the in-process loop call.

    State: the scaling state ``s`` [1/rad] and the integral parts ``n`` [V]; outputs: the
    voltages ``v`` [V], the scaling factors used ``a`` [1/rad], the joint errors ``e``
    [rad] and ``damped``, 3 each. Inputs are any six indexable triples (lists or tuples):
    pos_ref [m], vel_ref [m/s], pos [m], vel [m/s], q [rad], pos_dist [m].
    """

    law: Law
    s1: cython.double
    s2: cython.double
    s3: cython.double
    n1: cython.double
    n2: cython.double
    n3: cython.double
    v1: cython.double
    v2: cython.double
    v3: cython.double
    a1: cython.double
    a2: cython.double
    a3: cython.double
    e1: cython.double
    e2: cython.double
    e3: cython.double
    damped: cython.bint

    def __init__(self, law: Law):
        self.law = law
        self.load((law.A0, law.A0, law.A0, 0.0, 0.0, 0.0))
        self.hold((0.0, 0.0, 0.0), (law.A0, law.A0, law.A0), (0.0, 0.0, 0.0), False)

    def load(self, state) -> None:
        """Take the state (s1, s2, s3, n1, n2, n3)."""
        self.s1, self.s2, self.s3, self.n1, self.n2, self.n3 = state

    def state(self) -> tuple:
        """The state (s1, s2, s3, n1, n2, n3)."""
        return (self.s1, self.s2, self.s3, self.n1, self.n2, self.n3)

    def hold(self, v, a, e, damped: bool) -> None:
        """Take published outputs: v, a (None for the PD law), e (3 each) and damped."""
        self.v1, self.v2, self.v3 = v
        if a is not None:
            self.a1, self.a2, self.a3 = a
        self.e1, self.e2, self.e3 = e
        self.damped = damped

    def last(self) -> tuple:
        """The published outputs: (v, a or None for the PD law, e, damped)."""
        return ((self.v1, self.v2, self.v3),
                None if self.law.pd else (self.a1, self.a2, self.a3),
                (self.e1, self.e2, self.e3), self.damped)

    @cython.cfunc
    def _take(self, pos_ref, vel_ref, pos, vel, q, pos_dist) -> cython.bint:
        ok, v1, v2, v3, a1, a2, a3, e1, e2, e3, damped = _output(
            self.law, self.s1, self.s2, self.s3, self.n1, self.n2, self.n3, pos_ref,
            vel_ref, pos, vel, q, pos_dist)
        if not ok:
            return False
        self.v1, self.v2, self.v3, self.a1, self.a2, self.a3 = v1, v2, v3, a1, a2, a3
        self.e1, self.e2, self.e3, self.damped = e1, e2, e3, damped
        return True

    def initialize(self, pos_ref, vel_ref, pos, vel, q, pos_dist) -> cython.bint:
        """The outputs of the inputs (exitInitializationMode), the state not advanced;
        False, nothing changed, if an input or a result is not finite."""
        return self._take(pos_ref, vel_ref, pos, vel, q, pos_dist)

    @cython.ccall
    def advance(self, h: cython.double, pos_ref, vel_ref, pos, vel, q, pos_dist
                ) -> cython.bint:
        """doStep(t_n, h [s]): the outputs of the inputs with the state of t_n, then the
        state advanced to t_n + h (components.scaling.scale_next, integral_next); False,
        nothing changed, if an input or a result is not finite."""
        if not self._take(pos_ref, vel_ref, pos, vel, q, pos_dist):
            return False
        law: Law = self.law
        if law.pd:
            return True
        if law.adaptive:
            inc: cython.double = law.growth * h
            self.s1 = _grown(self.s1, self.e1, law.thr1, inc, law.top1, law.A0)
            self.s2 = _grown(self.s2, self.e2, law.thr2, inc, law.top2, law.A0)
            self.s3 = _grown(self.s3, self.e3, law.thr3, inc, law.top3, law.A0)
        else:
            self.s1 = self.s2 = self.s3 = law.A0
        if law.integral:
            self.n1 = _integrated(self.n1, self.v1, self.e1, law.ki1, h, law.v_max)
            self.n2 = _integrated(self.n2, self.v2, self.e2, law.ki2, h, law.v_max)
            self.n3 = _integrated(self.n3, self.v3, self.e3, law.ki3, h, law.v_max)
        return True

    @cython.ccall
    def publish(self, v: list, e: list, a) -> None:
        """Write the published outputs into ``v``, ``e`` and ``a`` (lists; ``a`` may be
        None)."""
        v[0], v[1], v[2] = self.v1, self.v2, self.v3
        e[0], e[1], e[2] = self.e1, self.e2, self.e3
        if a is not None:
            a[0], a[1], a[2] = self.a1, self.a2, self.a3


@cython.cclass
class Connected:
    """A :class:`Stepper` connected to an FMU's lists, for its usual doStep
    (``components.clock_kernel.Clock.advance``): the six inputs in (:meth:`Stepper.advance`),
    the voltages into ``v``, the joint errors into ``e`` and the scaling factors into
    ``a`` (None for the PD law)."""

    stepper: Stepper
    pos_ref: object
    vel_ref: object
    pos: object
    vel: object
    q: object
    pos_dist: object
    v: list
    e: list
    a: object

    def __init__(self, stepper: Stepper, inputs, v: list, e: list, a):
        self.stepper = stepper
        self.pos_ref, self.vel_ref, self.pos, self.vel, self.q, self.pos_dist = inputs
        self.v, self.e, self.a = v, e, a

    def advance(self, t: cython.double, h: cython.double) -> cython.bint:
        """The step from ``t`` [s] (unused) of ``h`` [s], the outputs written; False,
        nothing changed, where :meth:`Stepper.advance` declines."""
        if not self.stepper.advance(h, self.pos_ref, self.vel_ref, self.pos, self.vel,
                                    self.q, self.pos_dist):
            return False
        self.stepper.publish(self.v, self.e, self.a)
        return True
