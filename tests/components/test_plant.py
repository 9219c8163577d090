"""The plant: motor conventions, energy balance, RK4 integrator, non-finite handling."""

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings, strategies as st

from puma_cosim.components import dynamics as dyn
from puma_cosim.components import integrators, kinematics, plant
from puma_cosim.components.params import MotorParams, PlantParams

P = PlantParams()
X0 = [0.2, 0.5, -0.4, 0.5, -0.3, 0.8, 0.0, 0.0, 0.0]


def voltage(t):
    """A lively, smooth test input: voltages [V] and joint torques [N m]."""
    return [20.0 * math.sin(5.0 * t), 10.0 - 15.0 * math.cos(3.0 * t), 10.0, 0.5, -1.0, 0.3]


def with_work(t, y, u, p):
    """Plant state plus two accumulators: net power and resistive loss [W]."""
    x = y[:9]
    pw = plant.power(x, u, p)
    return plant.derivatives(t, x, u, p) + [pw.net, pw.resistive]


def balance(p, substeps, h=1e-3, stop=0.3):
    y = list(X0) + [0.0, 0.0]
    e0 = plant.energy(X0, p).total
    for k in range(round(stop / h)):
        t = k * h
        y = integrators.integrate(with_work, t, y, h, voltage(t), p, substeps)
    return plant.energy(y[:9], p).total - e0, y[9], y[10]


def test_energy_balance_of_powered_motion():
    """Change of stored energy = integral of net power, to RK4's accuracy.

    Both sides come from the same RK4 trajectory (the work integral is a ninth
    state), so their difference is the method's O(dt^4) global error: at
    dt = 0.25 ms it is 3e-8 of the energy dissipated in the armatures, and it
    shrinks 16-fold when dt halves.
    """
    gaps = []
    for n in (4, 8):
        d_energy, work, loss = balance(P, n)
        gaps.append(abs(d_energy - work))
        assert gaps[-1] < 2e-7 * loss
    assert 12.0 < gaps[0] / gaps[1] < 20.0


def test_energy_balance_needs_the_conversion_term():
    """Km = 0.2611 N m/A != Kb = 0.19 V s/rad: the motors are not passive.

    With Kb = Km the conversion power is zero and the balance still holds;
    with Table 3 it is a real term, far above the integration error.
    """
    ideal = replace(P, motors=replace(P.motors, Kb=P.motors.Km))
    x = X0[:6] + [1.0, -2.0, 0.5]
    assert plant.power(x, voltage(0.0), ideal).conversion == 0.0
    d_energy, work, loss = balance(ideal, 4)
    assert abs(d_energy - work) < 2e-7 * loss

    def conversion_only(t, y, u, p):
        return plant.derivatives(t, y[:9], u, p) + [plant.power(y[:9], u, p).conversion]
    y = list(X0) + [0.0]
    for k in range(300):
        y = integrators.integrate(conversion_only, k * 1e-3, y, 1e-3, voltage(k * 1e-3), P, 4)
    assert abs(y[9]) > 1e-3 * loss


def test_energy_balance_with_coulomb_friction():
    rough = replace(P, motors=replace(P.motors, Tc=(0.02, 0.03, 0.01), Tc_width=0.05))
    d_energy, work, loss = balance(rough, 8)
    assert abs(d_energy - work) < 2e-7 * loss
    x = X0[:6] + [1.0, 1.0, 1.0]
    assert plant.power(x, voltage(0.0), rough).coulomb > 0.0


def test_rk4_order_on_the_plant():
    """Global error of one 40 ms step falls ~16-fold per halving of the substep.

    (measured 17.1 and 16.6 at dt = 1.25 ms and 0.63 ms, approaching 16 from
    above as the next-order term fades; the electrical time constant is 3 ms)."""
    u = voltage(0.1)
    h = 0.04
    exact = integrators.integrate(plant.derivatives, 0.0, X0, h, u, P, 2048)

    def err(n):
        x = integrators.integrate(plant.derivatives, 0.0, X0, h, u, P, n)
        return max(abs(a - b) / (1.0 + abs(b)) for a, b in zip(x, exact))
    errors = [err(n) for n in (32, 64, 128)]
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(14.0 < r < 18.0 for r in ratios), (errors, ratios)


def test_integrator_times_are_computed_and_inputs_held():
    seen = []

    def f(t, x, u, p):
        seen.append((t, u))
        return [4.0 * t ** 3]
    t0, h, n = 0.1, 0.3, 3
    u = (1.0, 2.0)
    x = integrators.integrate(f, t0, [0.0], h, u, None, n)
    times = sorted({t for t, _ in seen})
    expect = sorted({t0 + k * h / n for k in range(n + 1)}
                    | {t0 + (k + 0.5) * h / n for k in range(n)})
    assert times == expect                    # exact equality: computed, not accumulated
    assert all(v is u for _, v in seen)       # ZOH: the same input in every stage
    # RK4 integrates a cubic in t exactly.
    assert x[0] == pytest.approx((t0 + h) ** 4 - t0 ** 4, rel=1e-14)
    assert integrators.integrate(f, t0, [1.0], 0.0, u, None, 2) == [1.0]
    with pytest.raises(ValueError):
        integrators.integrate(f, t0, [0.0], h, u, None, 0)
    with pytest.raises(ValueError):
        integrators.integrate(f, t0, [0.0], h, u, None, 1.5)


def test_gear_convention_at_equilibrium():
    """Holding currents i = g / (r Km) and v = Ra i keep the arm at rest."""
    q = [0.3, 0.6, -0.8]
    g = dyn.gravity(q, P.arm)
    mo = P.motors
    i = [gi / (r * k) for gi, r, k in zip(g, mo.gear, mo.Km)]
    v = [ra * c for ra, c in zip(mo.Ra, i)]
    dx = plant.derivatives(0.0, q + [0.0] * 3 + i, v + [0.0] * 3, P)
    assert max(map(abs, dx)) < 1e-12
    # Back-EMF: at a rate dq the armature needs Kb r dq more volts to hold i.
    dq = [1.0, -0.5, 2.0]
    v_run = [a + kb * r * w for a, kb, r, w in zip(v, mo.Kb, mo.gear, dq)]
    dx = plant.derivatives(0.0, q + dq + i, v_run + [0.0] * 3, P)
    assert max(map(abs, dx[6:])) < 1e-10


def test_motor_inertia_and_friction_enter_at_the_joint_as_r_squared():
    x = [0.0, 0.3, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    light = replace(P, motors=replace(P.motors, Jm=(0.0, 0.0, 0.0)))
    tau = [1.0, 0.0, 0.0]
    a_heavy = plant.derivatives(0.0, x, [0.0] * 3 + tau, P)[3:6]
    a_light = plant.derivatives(0.0, x, [0.0] * 3 + tau, light)[3:6]
    g = dyn.gravity(x[:3], P.arm)
    d = dyn.mass_matrix(x[:3], P.arm)
    jr2 = [j * r * r for j, r in zip(P.motors.Jm, P.motors.gear)]
    for a, extra in ((a_heavy, jr2), (a_light, [0.0] * 3)):
        resid = [sum((d[i][j] + (extra[i] if i == j else 0.0)) * a[j] for j in range(3))
                 + g[i] - tau[i] for i in range(3)]
        assert max(map(abs, resid)) < 1e-12


@settings(max_examples=25, deadline=None)
@given(st.tuples(*[st.floats(-3.0, 3.0)] * 6))
def test_outputs_are_wrist_position_and_velocity(qdq):
    x = list(qdq) + [0.0] * 3
    pos, vel = plant.outputs(x, P)
    assert pos == kinematics.wrist_position(x[:3], P.arm.dh)
    assert vel == kinematics.wrist_velocity(x[:3], x[3:6], P.arm.dh)


def test_non_finite_values_are_named():
    u = [1.0, float("nan"), 0.0, 0.0, 0.0, 0.0]
    with pytest.raises(plant.NonFiniteError, match=r"v\[2\] is nan at t = 0.123 s") as info:
        plant.derivatives(0.123, X0, u, P)
    assert info.value.name == "v[2]" and info.value.time == 0.123
    x = list(X0)
    x[0] = float("inf")
    with pytest.raises(plant.NonFiniteError, match=r"q\[1\] is inf"):
        plant.derivatives(0.0, x, [0.0] * 6, P)
    x = list(X0)
    x[7] = float("-inf")
    with pytest.raises(plant.NonFiniteError, match=r"i\[2\]"):
        plant.derivatives(0.0, x, [0.0] * 6, P)
    assert plant.check_finite(plant.INPUT_NAMES, u) == "v[2]"
    assert plant.check_finite(plant.STATE_NAMES, X0) is None


def test_parameter_sets_are_cached_by_identity_and_value():
    p2 = PlantParams(motors=MotorParams())
    assert plant.constants(p2).model is plant.constants(P).model
    changed = replace(P, arm=replace(P.arm, gravity=0.0))
    assert plant.constants(changed).model is not plant.constants(P).model
    assert dyn.gravity([0.1, 0.2, 0.3], changed.arm) == (0.0, 0.0, 0.0)
