"""The plant: three DC motors driving joints 1-3 of the PUMA 560 (wrist rigid).

State x = (q1, q2, q3, dq1, dq2, dq3, i1, i2, i3) [rad, rad/s, A];
input u = (v1, v2, v3, tau_ext1, tau_ext2, tau_ext3) [V, N m].
Per joint, gear ratio r (motor angle theta_m = r q):

    La di/dt = v - Ra i - Kb r dq
    (D(q) + diag(Jm r^2)) ddq + C(q, dq) dq + g(q) + diag(Bm r^2) dq
        + r Tc tanh(dq / Tc_width) = diag(r Km) i + tau_ext

(the Coulomb term is optional, Tc = 0 by default). See docs/model.md.

Energy and power (per joint, summed):

    E = 1/2 dq' D dq + 1/2 Jm r^2 dq^2 + V(q) + 1/2 La i^2
    dE/dt = v i - Ra i^2 - Bm r^2 dq^2 - r Tc tanh(dq/w) dq + tau_ext dq
            + (Km - Kb) r dq i

The last term vanishes for an ideal motor (Km = Kb in SI units); with the
paper's Table 3 (Km = 0.2611 N m/A, Kb = 0.19 V s/rad) the electromechanical
conversion is not power-conserving and the model generates (Km - Kb) r dq i.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from . import controller_kernel, dynamics, integrators, plant_kernel
from .errors import ModelError
from .memo import per_parameter_set
from .params import PlantParams

STATE_NAMES = ("q[1]", "q[2]", "q[3]", "dq[1]", "dq[2]", "dq[3]", "i[1]", "i[2]", "i[3]")
INPUT_NAMES = ("v[1]", "v[2]", "v[3]", "tau_ext[1]", "tau_ext[2]", "tau_ext[3]")


class NonFiniteError(ModelError, ArithmeticError):
    """A state, input or derivative is NaN or infinite.

    Attributes
    ----------
    name : str
        The FMI name of the first offending variable, e.g. ``"v[2]"``.
    value : float
    time : float
        Simulation time [s].
    """

    def __init__(self, name: str, value: float, time: float, what: str):
        self.name, self.value, self.time = name, value, time
        super().__init__(f"{what} {name} is {value!r} at t = {time!r} s")


def check_finite(names: Sequence[str], values: Sequence[float]) -> str | None:
    """The name of the first non-finite value, or None if all are finite."""
    for name, value in zip(names, values):
        if not math.isfinite(value):
            return name
    return None


class _Constants(NamedTuple):
    model: dynamics.ArmModel
    jr2: tuple[float, float, float]      # Jm r^2 [kg m^2]
    br2: tuple[float, float, float]      # Bm r^2 [N m s/rad]
    rkm: tuple[float, float, float]      # r Km [N m/A]
    kbr: tuple[float, float, float]      # Kb r [V s/rad]
    ra: tuple[float, float, float]       # Ra [ohm]
    inv_la: tuple[float, float, float]   # 1/La [1/H]
    rtc: tuple[float, float, float]      # r Tc [N m]
    inv_width: float                     # 1/Tc_width [s/rad]
    coulomb: bool
    kernel: plant_kernel.Coefficients    # all of the above for the inner loop


@per_parameter_set
def constants(p: PlantParams) -> _Constants:
    """Joint-side motor constants and the arm model of ``p``, built once per set."""
    mo = p.motors
    r = mo.gear
    rtc = tuple(ri * tc for ri, tc in zip(r, mo.Tc))
    arm = dynamics.model(p.arm)
    motors = (tuple(j * ri * ri for j, ri in zip(mo.Jm, r)),
              tuple(b * ri * ri for b, ri in zip(mo.Bm, r)),
              tuple(ri * k for ri, k in zip(r, mo.Km)),
              tuple(k * ri for k, ri in zip(mo.Kb, r)),
              tuple(mo.Ra),
              tuple(1.0 / la for la in mo.La),
              rtc,
              1.0 / mo.Tc_width if any(rtc) else 0.0,
              any(rtc))
    return _Constants(arm, *motors, plant_kernel.Coefficients(arm.d_coef, arm.v_coef, *motors))


def _diagnose(t, x, u, out):
    bad = check_finite(STATE_NAMES, x)
    if bad is not None:
        raise NonFiniteError(bad, x[STATE_NAMES.index(bad)], t, "state")
    bad = check_finite(INPUT_NAMES, u)
    if bad is not None:
        raise NonFiniteError(bad, u[INPUT_NAMES.index(bad)], t, "input")
    names = ["d/dt " + n for n in STATE_NAMES]
    bad = check_finite(names, out)
    raise NonFiniteError(bad, out[names.index(bad)], t, "derivative")


def _as_list(values: Sequence[float]) -> list:
    """``values`` as the list the kernel takes (a list itself is not copied)."""
    return values if type(values) is list else list(values)


def derivatives(t: float, x: Sequence[float], u: Sequence[float],
                p: PlantParams) -> list[float]:
    """Right-hand side dx/dt of the plant.

    Parameters
    ----------
    t : float
        Time [s] (the plant is time-invariant; used in error messages).
    x : sequence of 9 float
        q [rad], dq [rad/s], i [A].
    u : sequence of 6 float
        v [V], tau_ext [N m].
    p : PlantParams

    Returns
    -------
    list of 9 float
        dq [rad/s], ddq [rad/s^2], di/dt [A/s].

    Raises
    ------
    NonFiniteError
        If a state, input or the result is NaN or infinite; names the first
        offending variable (``"v[2]"``, ``"q[1]"``, ...) and ``t``.
    """
    out = plant_kernel.rhs(constants(p).kernel, _as_list(x), _as_list(u))
    if not math.isfinite(out[3] + out[4] + out[5] + out[6] + out[7] + out[8]
                         + out[0] + out[1] + out[2]):
        _diagnose(t, x, u, out)
    return out


def step(t: float, x: Sequence[float], h: float, u: Sequence[float], p: PlantParams,
         substeps: int = 1) -> list[float]:
    """The state at t + h [s] from ``x`` at ``t``, ``u`` held: RK4 in ``substeps`` equal
    substeps, :func:`components.integrators.integrate` of :func:`derivatives` to the bit.

    Raises
    ------
    NonFiniteError
        If the state turns NaN or infinite in the step (found by stepping again with
        :func:`derivatives`, which names the variable and the time).
    """
    if not (h > 0.0 and isinstance(substeps, int) and substeps >= 1):
        return integrators.integrate(derivatives, t, x, h, u, p, substeps)
    y = plant_kernel.rk4(constants(p).kernel, _as_list(x), _as_list(u), h, substeps)
    if not math.isfinite(y[0] + y[1] + y[2] + y[3] + y[4] + y[5] + y[6] + y[7] + y[8]):
        return integrators.integrate(derivatives, t, x, h, u, p, substeps)
    return y


def stepper(x: Sequence[float], p: PlantParams) -> plant_kernel.Stepper:
    """The plant of ``p`` at state ``x`` (9 floats), stepped in place
    (:class:`components.plant_kernel.Stepper`: :func:`step` to the bit, for an FMU's
    doStep and the in-process loop; its closed form is fitted now)."""
    return plant_kernel.Stepper(constants(p).kernel, list(x))


def wrist(p: PlantParams) -> controller_kernel.Wrist:
    """:func:`outputs` of ``p`` into the caller's lists."""
    dh = p.arm.dh
    return controller_kernel.Wrist(dh.a2, dh.a3, dh.d3, dh.d4)


def outputs(x: Sequence[float], p: PlantParams) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Wrist centre position [m] and velocity [m/s] in the base frame."""
    dh = p.arm.dh
    return controller_kernel.wrist(dh.a2, dh.a3, dh.d3, dh.d4, x[0], x[1], x[2],
                                   x[3], x[4], x[5])


class Energy(NamedTuple):
    """Stored energy of the plant [J]."""

    kinetic_arm: float      # 1/2 dq' D(q) dq
    kinetic_rotor: float    # sum 1/2 Jm r^2 dq^2
    potential: float        # V(q), zero with every COM at z0 = 0
    magnetic: float         # sum 1/2 La i^2

    @property
    def total(self) -> float:
        return self.kinetic_arm + self.kinetic_rotor + self.potential + self.magnetic


class Power(NamedTuple):
    """Power flows of the plant [W]; ``net`` = dE/dt."""

    electric: float         # v . i, into the motors
    resistive: float        # Ra i^2, lost
    viscous: float          # Bm r^2 dq^2, lost
    coulomb: float          # r Tc tanh(dq/w) dq, lost
    external: float         # tau_ext . dq, into the arm
    conversion: float       # (Km - Kb) r dq i, generated by a Km != Kb motor

    @property
    def net(self) -> float:
        return (self.electric - self.resistive - self.viscous - self.coulomb
                + self.external + self.conversion)


def energy(x: Sequence[float], p: PlantParams) -> Energy:
    """Kinetic (arm and rotors), potential and magnetic energy at state ``x``."""
    q, dq, i = x[0:3], x[3:6], x[6:9]
    k = constants(p)
    return Energy(dynamics.kinetic_energy(q, dq, p.arm),
                  0.5 * sum(j * w * w for j, w in zip(k.jr2, dq)),
                  dynamics.potential_energy(q, p.arm),
                  0.5 * sum(la * c * c for la, c in zip(p.motors.La, i)))


def power(x: Sequence[float], u: Sequence[float], p: PlantParams) -> Power:
    """Power flows at state ``x`` and input ``u``; d(energy.total)/dt = net."""
    dq, i, v, tau = x[3:6], x[6:9], u[0:3], u[3:6]
    k = constants(p)
    mo = p.motors
    coulomb = (sum(rtc * math.tanh(w * k.inv_width) * w for rtc, w in zip(k.rtc, dq))
               if k.coulomb else 0.0)
    return Power(sum(a * b for a, b in zip(v, i)),
                 sum(r * c * c for r, c in zip(mo.Ra, i)),
                 sum(b * w * w for b, w in zip(k.br2, dq)),
                 coulomb,
                 sum(a * b for a, b in zip(tau, dq)),
                 sum((km - kb) * r * w * c
                     for km, kb, r, w, c in zip(mo.Km, mo.Kb, mo.gear, dq, i)))
