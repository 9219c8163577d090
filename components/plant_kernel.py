"""The plant's inner loop in typed locals: closed-form arm terms, motor equations, RK4.

The equations are those of :mod:`components.plant` (docs/model.md) and of
:func:`components.dynamics.terms`; this module evaluates them with one float per
local variable and no tuple or list between the pieces, so that Cython compiles it
to plain C arithmetic (``puma-cosim build --model-code compiled``; docs/performance.md).
The same source is the pure-Python path. Every expression keeps the order of
operations of the reference code, so both give the same bits:
:func:`components.plant.derivatives` and :func:`components.integrators.integrate`
are the references it is tested against.

State x = (q [rad], dq [rad/s], i [A]) and input u = (v [V], tau_ext [N m]), 3 each.
"""

from __future__ import annotations

try:
    import cython
except ImportError:                      # plain Python without Cython
    from . import cython_shim as cython

if cython.compiled:
    from cython.cimports.libc.math import cos, isfinite, sin, tanh
else:
    from math import cos, isfinite, sin, tanh

NAN = float("nan")


@cython.cclass
class Coefficients:
    """Everything the right-hand side reads, one float each.

    ``p0`` .. ``p21``: the explicit D(q) (components.dynamics, ``d_coef``);
    ``va`` .. ``vd``: the potential energy's harmonics (``v_coef[1:]``) [J];
    per joint k: ``jr`` Jm r^2 [kg m^2], ``br`` Bm r^2 [N m s/rad], ``rkm`` r Km [N m/A],
    ``kbr`` Kb r [V s/rad], ``ra`` Ra [ohm], ``il`` 1/La [1/H], ``rtc`` r Tc [N m];
    ``inv_width`` 1/Tc_width [s/rad], ``coulomb`` whether any r Tc is non-zero.
    """

    p0: cython.double
    p1: cython.double
    p2: cython.double
    p3: cython.double
    p4: cython.double
    p5: cython.double
    p6: cython.double
    p7: cython.double
    p8: cython.double
    p9: cython.double
    p10: cython.double
    p11: cython.double
    p12: cython.double
    p13: cython.double
    p14: cython.double
    p15: cython.double
    p16: cython.double
    p17: cython.double
    p18: cython.double
    p19: cython.double
    p20: cython.double
    p21: cython.double
    va: cython.double
    vb: cython.double
    vc: cython.double
    vd: cython.double
    jr1: cython.double
    jr2: cython.double
    jr3: cython.double
    br1: cython.double
    br2: cython.double
    br3: cython.double
    rkm1: cython.double
    rkm2: cython.double
    rkm3: cython.double
    kbr1: cython.double
    kbr2: cython.double
    kbr3: cython.double
    ra1: cython.double
    ra2: cython.double
    ra3: cython.double
    il1: cython.double
    il2: cython.double
    il3: cython.double
    rtc1: cython.double
    rtc2: cython.double
    rtc3: cython.double
    inv_width: cython.double
    coulomb: cython.bint

    def __init__(self, d_coef: tuple, v_coef: tuple, jr: tuple, br: tuple, rkm: tuple,
                 kbr: tuple, ra: tuple, inv_la: tuple, rtc: tuple, inv_width: float,
                 coulomb: bool):
        (self.p0, self.p1, self.p2, self.p3, self.p4, self.p5, self.p6, self.p7, self.p8,
         self.p9, self.p10, self.p11, self.p12, self.p13, self.p14, self.p15, self.p16,
         self.p17, self.p18, self.p19, self.p20, self.p21) = d_coef
        self.va, self.vb, self.vc, self.vd = v_coef[1], v_coef[2], v_coef[3], v_coef[4]
        self.jr1, self.jr2, self.jr3 = jr
        self.br1, self.br2, self.br3 = br
        self.rkm1, self.rkm2, self.rkm3 = rkm
        self.kbr1, self.kbr2, self.kbr3 = kbr
        self.ra1, self.ra2, self.ra3 = ra
        self.il1, self.il2, self.il3 = inv_la
        self.rtc1, self.rtc2, self.rtc3 = rtc
        self.inv_width = inv_width
        self.coulomb = coulomb


def arm_coefficients(d_coef: tuple, v_coef: tuple) -> Coefficients:
    """The arm's closed form alone (every motor constant 0), for :func:`arm_terms`."""
    zero = (0.0, 0.0, 0.0)
    return Coefficients(d_coef, v_coef, zero, zero, zero, zero, zero, zero, zero, 0.0, False)


@cython.cfunc
@cython.inline
def _arm(k: Coefficients, q2: cython.double, q3: cython.double, dq1: cython.double,
         dq2: cython.double, dq3: cython.double
         ) -> tuple[cython.double, cython.double, cython.double, cython.double, cython.double,
                    cython.double, cython.double, cython.double, cython.double, cython.double,
                    cython.double]:
    """D11, D12, D13, D22, D23, D33 [kg m^2], c1, c2, c3 [N m], g2, g3 [N m] (g1 = 0):
    the closed form of :func:`components.dynamics.terms`."""
    c2: cython.double = cos(q2)
    s2: cython.double = sin(q2)
    c3: cython.double = cos(q3)
    s3: cython.double = sin(q3)
    c23: cython.double = c2 * c3 - s2 * s3
    s23: cython.double = s2 * c3 + c2 * s3
    ca: cython.double = c2 * c2 - s2 * s2
    sa: cython.double = 2.0 * s2 * c2
    cb: cython.double = c23 * c23 - s23 * s23
    sb: cython.double = 2.0 * s23 * c23
    cc: cython.double = c2 * c23 - s2 * s23
    sc: cython.double = s2 * c23 + c2 * s23
    t5: cython.double = k.p6 * cb - k.p5 * sb
    t7: cython.double = k.p8 * cc - k.p7 * sc
    t12: cython.double = k.p12 * c23 - k.p11 * s23           # d(D12)/dq3
    t13: cython.double = k.p14 * c23 - k.p13 * s23           # d(D13)/dq2 = d(D13)/dq3
    a11: cython.double = 2.0 * (k.p4 * ca - k.p3 * sa + t5 + t7)   # d(D11)/dq2
    b11: cython.double = k.p2 * c3 - k.p1 * s3 + 2.0 * t5 + t7     # d(D11)/dq3
    a12: cython.double = k.p10 * c2 - k.p9 * s2 + t12              # d(D12)/dq2
    b22: cython.double = k.p17 * c3 - k.p16 * s3                   # d(D22)/dq3
    b23: cython.double = k.p20 * c3 - k.p19 * s3                   # d(D23)/dq3
    e11: cython.double = a11 * dq2 + b11 * dq3                     # entries of dD/dt
    e12: cython.double = a12 * dq2 + t12 * dq3
    e13: cython.double = t13 * (dq2 + dq3)
    e22: cython.double = b22 * dq3
    e23: cython.double = b23 * dq3
    g3: cython.double = k.vd * c23 - k.vc * s23
    return (k.p0 + k.p1 * c3 + k.p2 * s3 + k.p3 * ca + k.p4 * sa + k.p5 * cb + k.p6 * sb
            + k.p7 * cc + k.p8 * sc,
            k.p9 * c2 + k.p10 * s2 + k.p11 * c23 + k.p12 * s23,
            k.p13 * c23 + k.p14 * s23,
            k.p15 + k.p16 * c3 + k.p17 * s3,
            k.p18 + k.p19 * c3 + k.p20 * s3,
            k.p21,
            e11 * dq1 + e12 * dq2 + e13 * dq3,
            e12 * dq1 + e22 * dq2 + e23 * dq3
            - (0.5 * a11 * dq1 + a12 * dq2 + t13 * dq3) * dq1,
            e13 * dq1 + e23 * dq2
            - (0.5 * b11 * dq1 * dq1 + (t12 * dq1 + b23 * dq3) * dq2
               + t13 * dq1 * dq3 + 0.5 * b22 * dq2 * dq2),
            k.vb * c2 - k.va * s2 + g3,
            g3)


def arm_terms(k: Coefficients, q2: float, q3: float, dq1: float, dq2: float, dq3: float
              ) -> tuple:
    """:func:`_arm` for Python callers: (D11, D12, D13, D22, D23, D33, c1, c2, c3, g2, g3)."""
    return _arm(k, q2, q3, dq1, dq2, dq3)


@cython.cfunc
def _rhs(k: Coefficients, q1: cython.double, q2: cython.double, q3: cython.double,
         w1: cython.double, w2: cython.double, w3: cython.double, i1: cython.double,
         i2: cython.double, i3: cython.double, v1: cython.double, v2: cython.double,
         v3: cython.double, e1: cython.double, e2: cython.double, e3: cython.double
         ) -> tuple[cython.double, cython.double, cython.double, cython.double, cython.double,
                    cython.double, cython.double, cython.double, cython.double]:
    """dx/dt (docs/model.md); NaN in every entry if an angle is not finite (plain
    Python's cos would raise there, C's would not: both paths give NaN instead)."""
    if not isfinite(q1 + q2 + q3):
        return (NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
    d11, d12, d13, d22, d23, d33, c1, c2, c3, g2, g3 = _arm(k, q2, q3, w1, w2, w3)
    b1: cython.double = k.rkm1 * i1 + e1 - c1 - 0.0 - k.br1 * w1
    b2: cython.double = k.rkm2 * i2 + e2 - c2 - g2 - k.br2 * w2
    b3: cython.double = k.rkm3 * i3 + e3 - c3 - g3 - k.br3 * w3
    if k.coulomb:
        b1 -= k.rtc1 * tanh(w1 * k.inv_width)
        b2 -= k.rtc2 * tanh(w2 * k.inv_width)
        b3 -= k.rtc3 * tanh(w3 * k.inv_width)
    # Symmetric 3x3 solve by the adjugate (M is positive definite).
    m11: cython.double = d11 + k.jr1
    m22: cython.double = d22 + k.jr2
    m33: cython.double = d33 + k.jr3
    a11: cython.double = m22 * m33 - d23 * d23
    a12: cython.double = d13 * d23 - d12 * m33
    a13: cython.double = d12 * d23 - d13 * m22
    a22: cython.double = m11 * m33 - d13 * d13
    a23: cython.double = d12 * d13 - m11 * d23
    a33: cython.double = m11 * m22 - d12 * d12
    inv: cython.double = 1.0 / (m11 * a11 + d12 * a12 + d13 * a13)
    return (w1, w2, w3,
            (a11 * b1 + a12 * b2 + a13 * b3) * inv,
            (a12 * b1 + a22 * b2 + a23 * b3) * inv,
            (a13 * b1 + a23 * b2 + a33 * b3) * inv,
            (v1 - k.ra1 * i1 - k.kbr1 * w1) * k.il1,
            (v2 - k.ra2 * i2 - k.kbr2 * w2) * k.il2,
            (v3 - k.ra3 * i3 - k.kbr3 * w3) * k.il3)


def rhs(k: Coefficients, x: list, u: list) -> list:
    """dx/dt at state ``x`` (9 floats) and input ``u`` (6 floats), as a list of 9 floats."""
    return list(_rhs(k, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8],
                     u[0], u[1], u[2], u[3], u[4], u[5]))


@cython.cfunc
def _rk4(k: Coefficients, y1: cython.double, y2: cython.double, y3: cython.double,
         y4: cython.double, y5: cython.double, y6: cython.double, y7: cython.double,
         y8: cython.double, y9: cython.double, v1: cython.double, v2: cython.double,
         v3: cython.double, e1: cython.double, e2: cython.double, e3: cython.double,
         h: cython.double, n: cython.Py_ssize_t
         ) -> tuple[cython.double, cython.double, cython.double, cython.double, cython.double,
                    cython.double, cython.double, cython.double, cython.double]:
    """The state after a communication step of ``h`` [s] from y, the inputs held: classical
    RK4 in ``n`` >= 1 equal substeps of :func:`_rhs`."""
    m: cython.Py_ssize_t
    dt: cython.double = h / n
    half: cython.double = 0.5 * dt
    sixth: cython.double = dt / 6.0
    for m in range(n):
        a1, a2, a3, a4, a5, a6, a7, a8, a9 = _rhs(
            k, y1, y2, y3, y4, y5, y6, y7, y8, y9, v1, v2, v3, e1, e2, e3)
        b1, b2, b3, b4, b5, b6, b7, b8, b9 = _rhs(
            k, y1 + half * a1, y2 + half * a2, y3 + half * a3, y4 + half * a4,
            y5 + half * a5, y6 + half * a6, y7 + half * a7, y8 + half * a8, y9 + half * a9,
            v1, v2, v3, e1, e2, e3)
        c1, c2, c3, c4, c5, c6, c7, c8, c9 = _rhs(
            k, y1 + half * b1, y2 + half * b2, y3 + half * b3, y4 + half * b4,
            y5 + half * b5, y6 + half * b6, y7 + half * b7, y8 + half * b8, y9 + half * b9,
            v1, v2, v3, e1, e2, e3)
        f1, f2, f3, f4, f5, f6, f7, f8, f9 = _rhs(
            k, y1 + dt * c1, y2 + dt * c2, y3 + dt * c3, y4 + dt * c4, y5 + dt * c5,
            y6 + dt * c6, y7 + dt * c7, y8 + dt * c8, y9 + dt * c9, v1, v2, v3, e1, e2, e3)
        y1 = y1 + sixth * (a1 + 2.0 * (b1 + c1) + f1)
        y2 = y2 + sixth * (a2 + 2.0 * (b2 + c2) + f2)
        y3 = y3 + sixth * (a3 + 2.0 * (b3 + c3) + f3)
        y4 = y4 + sixth * (a4 + 2.0 * (b4 + c4) + f4)
        y5 = y5 + sixth * (a5 + 2.0 * (b5 + c5) + f5)
        y6 = y6 + sixth * (a6 + 2.0 * (b6 + c6) + f6)
        y7 = y7 + sixth * (a7 + 2.0 * (b7 + c7) + f7)
        y8 = y8 + sixth * (a8 + 2.0 * (b8 + c8) + f8)
        y9 = y9 + sixth * (a9 + 2.0 * (b9 + c9) + f9)
    return (y1, y2, y3, y4, y5, y6, y7, y8, y9)


def rk4(k: Coefficients, x: list, u: list, h: float, substeps: int) -> list:
    """The state after a communication step of ``h`` [s] > 0 from ``x`` (9 floats), ``u`` (6)
    held, by classical RK4 in ``substeps`` >= 1 equal substeps:
    :func:`components.integrators.integrate` of :func:`rhs`, to the bit (the plant is
    time-invariant, so no time is needed)."""
    return list(_rk4(k, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8],
                     u[0], u[1], u[2], u[3], u[4], u[5], h, substeps))


@cython.cclass
class Stepper:
    """A plant's state between communication steps, stepped in place: what an FMU's
    doStep and the in-process loop call, with no list between the steps.

    ``advance`` is :func:`rk4` to the bit; ``publish`` writes q [rad], dq [rad/s] and
    i [A] into the caller's lists.
    """

    k: Coefficients
    y1: cython.double
    y2: cython.double
    y3: cython.double
    y4: cython.double
    y5: cython.double
    y6: cython.double
    y7: cython.double
    y8: cython.double
    y9: cython.double

    def __init__(self, k: Coefficients, x: list):
        self.k = k
        self.load(x)

    def load(self, x: list) -> None:
        """Take the state ``x`` (9 floats: q, dq, i)."""
        self.y1, self.y2, self.y3 = x[0], x[1], x[2]
        self.y4, self.y5, self.y6 = x[3], x[4], x[5]
        self.y7, self.y8, self.y9 = x[6], x[7], x[8]

    def state(self) -> list:
        """The state as a list of 9 floats (q, dq, i)."""
        return [self.y1, self.y2, self.y3, self.y4, self.y5, self.y6, self.y7, self.y8,
                self.y9]

    @cython.ccall
    def advance(self, v: list, e: list, h: cython.double, substeps: cython.Py_ssize_t
                ) -> cython.bint:
        """One communication step of ``h`` [s] > 0 in ``substeps`` RK4 substeps, the
        voltages ``v`` [V] and external torques ``e`` [N m] (3 each) held. False, and the
        state unchanged, if an input or the new state is not finite or ``substeps`` < 1
        (the caller's checked path then names what)."""
        v1: cython.double = v[0]
        v2: cython.double = v[1]
        v3: cython.double = v[2]
        e1: cython.double = e[0]
        e2: cython.double = e[1]
        e3: cython.double = e[2]
        if substeps < 1 or not (h > 0.0 and isfinite(v1 + v2 + v3 + e1 + e2 + e3)):
            return False
        y1, y2, y3, y4, y5, y6, y7, y8, y9 = _rk4(
            self.k, self.y1, self.y2, self.y3, self.y4, self.y5, self.y6, self.y7, self.y8,
            self.y9, v1, v2, v3, e1, e2, e3, h, substeps)
        if not isfinite(y1 + y2 + y3 + y4 + y5 + y6 + y7 + y8 + y9):
            return False
        self.y1, self.y2, self.y3, self.y4, self.y5 = y1, y2, y3, y4, y5
        self.y6, self.y7, self.y8, self.y9 = y6, y7, y8, y9
        return True

    @cython.ccall
    def publish(self, q: list, dq: list, i: list) -> None:
        """Write the state into ``q``, ``dq`` and ``i`` (3 floats each)."""
        q[0], q[1], q[2] = self.y1, self.y2, self.y3
        dq[0], dq[1], dq[2] = self.y4, self.y5, self.y6
        i[0], i[1], i[2] = self.y7, self.y8, self.y9


@cython.cclass
class Connected:
    """A :class:`Stepper` connected to an FMU's lists, for its usual doStep
    (``components.clock_kernel.Clock.advance``): the voltages ``v`` [V] and external
    torques ``e`` [N m] in, the state into ``q``, ``dq``, ``i`` and, by ``wrist`` (a
    ``controller_kernel.Wrist``), the wrist centre into ``pos`` [m] and ``vel`` [m/s]."""

    stepper: Stepper
    wrist: object
    substeps: cython.Py_ssize_t
    v: list
    e: list
    q: list
    dq: list
    i: list
    pos: list
    vel: list

    def __init__(self, stepper: Stepper, wrist, substeps: int, v: list, e: list, q: list,
                 dq: list, i: list, pos: list, vel: list):
        self.stepper, self.wrist, self.substeps = stepper, wrist, substeps
        self.v, self.e, self.q, self.dq, self.i, self.pos, self.vel = v, e, q, dq, i, pos, vel

    def advance(self, t: cython.double, h: cython.double) -> cython.bint:
        """The step from ``t`` [s] (unused: the plant is time-invariant) of ``h`` [s], the
        outputs written; False, nothing written, where :meth:`Stepper.advance` declines."""
        if not self.stepper.advance(self.v, self.e, h, self.substeps):
            return False
        self.stepper.publish(self.q, self.dq, self.i)
        self.wrist.publish(self.q, self.dq, self.pos, self.vel)
        return True
