"""The model code's kernels against their references, and compiled against plain Python.

``components.plant_kernel``, ``components.controller_kernel`` and
``components.trajectory_kernel`` are the hot paths in typed locals (docs/performance.md).
Here:

* :func:`plant.step` is :func:`integrators.integrate` of :func:`plant.derivatives`, to the
  bit, with and without Coulomb friction and substeps;
* the kernels' source, run as plain Python (with Cython's own pure-mode module and with
  ``components/cython_shim.py`` alone), gives the same bits as the modules this package
  imports, compiled where the install compiled them;
* the steppers the FMUs and the in-process loop use (the plant's, the controllers', the
  trajectory's circle) are the functional API stepped in place, to the bit;
* the fuzzy law of ``controller_kernel.output`` equals the readable law
  ``controllers.fuzzy_voltage`` on the literal nine-rule equation 9, within rounding.
"""
from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puma_cosim import components
from puma_cosim.components import (clock_kernel, controller_kernel, controllers, integrators,
                                   kinematics, plant, plant_kernel, task_space, trajectory,
                                   trajectory_kernel)
from puma_cosim.master import fmi_rules
from puma_cosim.components.params import MotorParams, PlantParams
from puma_cosim.components.scaling import bounds, scale_next, scale_used

FOLDER = Path(components.__file__).parent
angle = st.floats(-math.pi, math.pi)
rate = st.floats(-3.0, 3.0)
current = st.floats(-20.0, 20.0)
volt = st.floats(-60.0, 60.0)
COULOMB = PlantParams(motors=MotorParams(Tc=(0.05, 0.08, 0.03)))


def pure(name: str, shim_only: bool):
    """The module ``components.<name>`` loaded from its source as plain Python."""
    saved = sys.modules.get("cython")
    if shim_only:
        sys.modules["cython"] = None           # import cython raises ImportError
    try:
        spec = importlib.util.spec_from_file_location(
            f"{components.__name__}.pure_{name}", FOLDER / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        if shim_only:
            if saved is None:
                del sys.modules["cython"]
            else:
                sys.modules["cython"] = saved
    return module


def test_the_pure_loads_are_plain_python():
    for shim_only in (False, True):
        assert not pure("plant_kernel", shim_only).cython.compiled
    assert pure("plant_kernel", True).cython.__name__.endswith("cython_shim")


@settings(max_examples=60, deadline=None)
@given(st.tuples(angle, angle, angle, rate, rate, rate, current, current, current),
       st.tuples(volt, volt, volt, st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)),
       st.sampled_from([1e-4, 1e-3, 4e-3]), st.sampled_from([1, 3]), st.booleans())
def test_plant_step_is_rk4_of_the_derivatives_to_the_bit(x, u, h, n, coulomb):
    p = COULOMB if coulomb else PlantParams()
    assert plant.step(0.25, list(x), h, list(u), p, n) == integrators.integrate(
        plant.derivatives, 0.25, list(x), h, list(u), p, n)


@pytest.mark.parametrize("shim_only", [False, True])
@settings(max_examples=40, deadline=None)
@given(x=st.tuples(angle, angle, angle, rate, rate, rate, current, current, current),
       u=st.tuples(volt, volt, volt, st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)),
       coulomb=st.booleans())
def test_the_plant_kernel_gives_the_same_bits_compiled_and_as_plain_python(shim_only, x, u,
                                                                            coulomb):
    src = pure("plant_kernel", shim_only)
    k = plant.constants(COULOMB if coulomb else PlantParams())
    model = k.model
    ks = src.Coefficients(model.d_coef, model.v_coef, k.jr2, k.br2, k.rkm, k.kbr, k.ra,
                          k.inv_la, k.rtc, k.inv_width, k.coulomb)
    assert src.rhs(ks, list(x), list(u)) == plant_kernel.rhs(k.kernel, list(x), list(u))
    assert src.rk4(ks, list(x), list(u), 1e-3, 2) == plant_kernel.rk4(k.kernel, list(x),
                                                                      list(u), 1e-3, 2)


def test_a_non_finite_angle_gives_nan_in_both_paths_and_the_plant_names_it():
    k = plant.constants(PlantParams())
    x = [math.inf] + [0.0] * 8
    assert all(math.isnan(v) for v in plant_kernel.rhs(k.kernel, x, [0.0] * 6))
    assert all(math.isnan(v) for v in pure("plant_kernel", True).rhs(k.kernel, x, [0.0] * 6))
    with pytest.raises(plant.NonFiniteError, match=r"state q\[1\] is inf"):
        plant.step(0.0, x, 1e-3, [0.0] * 6, PlantParams())


@pytest.mark.parametrize("shim_only", [False, True])
@settings(max_examples=40, deadline=None)
@given(x=st.tuples(angle, angle, angle, rate, rate, rate, current, current, current),
       u=st.tuples(volt, volt, volt, st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)),
       n=st.sampled_from([1, 2]), coulomb=st.booleans())
def test_the_plant_stepper_is_rk4_in_place_compiled_and_as_plain_python(shim_only, x, u, n,
                                                                         coulomb):
    """Three steps of Stepper.advance are three of plant.step, to the bit; the plain source
    gives the same; publish writes the state into the caller's lists."""
    p = COULOMB if coulomb else PlantParams()
    k = plant.constants(p)
    src = pure("plant_kernel", shim_only)
    ks = src.Coefficients(k.model.d_coef, k.model.v_coef, k.jr2, k.br2, k.rkm, k.kbr, k.ra,
                          k.inv_la, k.rtc, k.inv_width, k.coulomb)
    steppers = [plant.stepper(x, p), src.Stepper(ks, list(x))]
    want = list(x)
    for _ in range(3):
        want = plant.step(0.0, want, 1e-3, list(u), p, n)
        for stepper in steppers:
            assert stepper.advance(list(u[:3]), list(u[3:]), 1e-3, n)
    assert steppers[0].state() == steppers[1].state() == want
    q, dq, i = [0.0] * 3, [0.0] * 3, [0.0] * 3
    steppers[0].publish(q, dq, i)
    assert q + dq + i == want


def test_the_plant_stepper_declines_what_the_checked_step_must_name():
    """A non-finite input, a state that blows up, substeps < 1 or h <= 0: False, and the
    state is the step's start (the FMU then takes its checked path, which names it)."""
    p = PlantParams()
    x = [0.1, -0.5, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    stepper = plant.stepper(x, p)
    for v, e, h, n in (([math.nan, 0.0, 0.0], [0.0] * 3, 1e-3, 1),
                       ([0.0] * 3, [0.0, math.inf, 0.0], 1e-3, 1),
                       ([1e300, 0.0, 0.0], [0.0] * 3, 1e-3, 1),
                       ([1.0, 0.0, 0.0], [0.0] * 3, 1e-3, 0),
                       ([1.0, 0.0, 0.0], [0.0] * 3, 0.0, 1)):
        assert not stepper.advance(v, e, h, n)
        assert stepper.state() == x


@pytest.mark.parametrize("shim_only", [False, True])
@settings(max_examples=40, deadline=None)
@given(q=st.tuples(angle, angle, angle), w=st.tuples(rate, rate, rate))
def test_the_wrist_writes_what_outputs_returns(shim_only, q, w):
    p = PlantParams()
    dh = p.arm.dh
    src = pure("controller_kernel", shim_only)
    for wrist in (plant.wrist(p), src.Wrist(dh.a2, dh.a3, dh.d3, dh.d4)):
        pos, vel = [0.0] * 3, [0.0] * 3
        wrist.publish(list(q), list(w), pos, vel)
        assert (tuple(pos), tuple(vel)) == plant.outputs(list(q) + list(w) + [0.0] * 3, p)


q_near = st.tuples(angle, st.floats(-2.0, 2.0), st.floats(-3.0, 0.5))
small = st.floats(-0.02, 0.02)


@pytest.mark.parametrize("shim_only", [False, True])
@settings(max_examples=40, deadline=None)
@given(q=q_near, dx=st.tuples(small, small, small), s=st.tuples(*[st.floats(10, 60)] * 3),
       n=st.tuples(*[st.floats(-5, 5)] * 3), law=st.sampled_from(["calm", "extended", "pd"]),
       onset=st.sampled_from([1e-3, 0.3]))
def test_the_controller_kernel_gives_the_same_bits_compiled_and_as_plain_python(
        shim_only, q, dx, s, n, law, onset):
    """Both branches of the inverse map (onset 0.3 m/rad damps most poses), every law."""
    src = pure("controller_kernel", shim_only)
    ctrl = _controller(law, onset)
    laws = [ctrl.law, _law_in(src, ctrl)]
    pos_ref = tuple(a + b for a, b in zip((0.0, 0.2, 0.4), dx))
    args = ((*s, *n), pos_ref, (0.6, -0.1, 0.0), (0.0, 0.2, 0.4), (0.01, 0.02, -0.03), q,
            (0.001, 0.0, 0.0))
    assert src.output(laws[1], *args) == controller_kernel.output(laws[0], *args)
    j = kinematics.jacobian(q, ctrl.params.dh)
    flat = tuple(v for row in j for v in row)
    assert src.inverse_map(flat, onset, 1e-3) == controller_kernel.inverse_map(flat, onset, 1e-3)
    assert src.wrist(0.43, 0.02, 0.15, 0.43, *q, 0.1, -0.2, 0.3) == controller_kernel.wrist(
        0.43, 0.02, 0.15, 0.43, *q, 0.1, -0.2, 0.3)


@pytest.mark.parametrize("shim_only", [False, True])
@settings(max_examples=40, deadline=None)
@given(q=q_near, dx=st.tuples(small, small, small), law=st.sampled_from(["calm", "extended",
                                                                          "pd", "fixed"]))
def test_the_controller_stepper_is_the_output_then_the_state_advanced(shim_only, q, dx, law):
    """Stepper.advance publishes output() of the state held and then holds scale_next and
    integral_next of it (components.scaling, components.controllers), step after step;
    the plain source's stepper gives the same bits."""
    src = pure("controller_kernel", shim_only)
    ctrl = _controller(law, 1e-3)
    plain = src.Stepper(_law_in(src, ctrl))
    pos_ref = tuple(a + b for a, b in zip((0.0, 0.2, 0.4), dx))
    args = (pos_ref, (0.6, -0.1, 0.0), (0.0, 0.2, 0.4), (0.01, 0.02, -0.03), q,
            (0.001, 0.0, 0.0))
    state, h = ctrl.stepper.state(), 2e-3
    for _ in range(4):
        want = controller_kernel.output(ctrl.law, state, *args)
        assert ctrl.stepper.advance(h, *args) and plain.advance(h, *args)
        assert ctrl.stepper.last() == plain.last() == want
        out = controllers.ControllerOutput(*want)
        if law != "pd":
            scale = scale_next(state[:3], out.dq_err, h, ctrl.scaling)
            held = (controllers.integral_next(state[3:], out, h, ctrl.params)
                    if ctrl.params.integral else state[3:])
            state = scale + held
        assert ctrl.stepper.state() == plain.state() == state
    v, e, a = [0.0] * 3, [0.0] * 3, [0.0] * 3
    ctrl.stepper.publish(v, e, a)
    assert (tuple(v), tuple(a) if law != "pd" else None, tuple(e)) == want[:3]
    bad = (args[0], args[1], (math.nan, 0.2, 0.4), *args[3:])
    assert not ctrl.stepper.advance(h, *bad)
    assert ctrl.stepper.last() == want and ctrl.stepper.state() == state


def _controller(law: str, onset: float):
    sing = task_space.SingularityParams(sigma_onset=onset)
    if law == "pd":
        return controllers.PDController(controllers.PDControllerParams(singularity=sing))
    extended = law == "extended"
    return controllers.FuzzyController(controllers.FuzzyControllerParams(
        singularity=sing, feedforward=extended, integral=extended, A2_ratio=0.033,
        threshold=(0.02, 0.02, 0.02), adaptive=law != "fixed", rate=40.0,
        scale_max=(12.0, 30.0, 11.0), Ki=(300.0, 0.0, 900.0) if extended else (0.0,) * 3))


def _law_in(src, ctrl):
    """``ctrl.law`` rebuilt from ``src`` (the plain-Python kernel)."""
    p = ctrl.params
    dh = (p.dh.a2, p.dh.a3, p.dh.d3, p.dh.d4)
    sing = (p.singularity.sigma_onset, p.singularity.lambda_max)
    if isinstance(ctrl, controllers.PDController):
        return src.Law(dh, sing, v_max=p.v_max, kp=p.Kp, kd=p.Kd)
    f = ctrl.fuzzy
    surface = src.Surface(f._inv_w1, f._inv_w2, f._a1, f._a2, f._a0)
    sp = ctrl.scaling
    return src.Law(dh, sing, surface, p.Ku, p.A2_ratio, p.v_max, p.A0, p.threshold,
                   p.adaptive, ctrl._ff_gain, p.integral, ki=p.Ki, growth=sp.rate * sp.A0,
                   top=bounds(sp))


@settings(max_examples=60, deadline=None)
@given(q=q_near, dx=st.tuples(small, small, small), dv=st.tuples(small, small, small),
       s=st.tuples(*[st.floats(10, 60)] * 3))
def test_the_fuzzy_output_is_the_readable_law_on_the_nine_rule_equation(q, dx, dv, s):
    ctrl = _controller("calm", 1e-3)
    ctrl.scale_state = s
    pos = (0.0, 0.2, 0.4)
    pos_ref = tuple(a + b for a, b in zip(pos, dx))
    out = ctrl.output(pos_ref, dv, pos, (0.0, 0.0, 0.0), q)
    dx = tuple(r - (p + 0.0) for r, p in zip(pos_ref, pos))      # as the controller forms it
    e, de, _ = task_space.joint_errors(q, dx, dv, ctrl.params.dh, ctrl.params.singularity)
    a = scale_used(s, e, ctrl.scaling)
    want = controllers.fuzzy_voltage(ctrl.params, ctrl.fuzzy.evaluate_reference, a, e, de)
    assert out.scale == a and out.dq_err == e
    assert out.v == pytest.approx(want, rel=1e-12, abs=1e-9)


def test_the_trajectory_is_the_circle_to_the_bit_of_math():
    p = trajectory.SCENARIO_A
    for t in (0.0, 0.3, 1.2, 1.9999):
        (x, y, z), (vx, vy, _) = trajectory.reference(t, p)
        assert (x, y, z) == (p.radius * math.sin(p.rate * t), p.radius * math.cos(p.rate * t),
                             p.centre[2])
        assert (vx, vy) == (p.radius * p.rate * math.cos(p.rate * t),
                            -p.radius * p.rate * math.sin(p.rate * t))


@pytest.mark.parametrize("shim_only", [False, True])
@settings(max_examples=40, deadline=None)
@given(t=st.floats(0.0, 3.0), radius=st.floats(0.05, 0.3), rate=st.floats(0.5, 6.0),
       centre=st.tuples(*[st.floats(-0.3, 0.5)] * 3), amplitude=st.sampled_from([0.0, 0.005]))
def test_the_trajectory_kernel_gives_the_same_bits_compiled_and_as_plain_python(
        shim_only, t, radius, rate, centre, amplitude):
    """Reference, pulse (on its edges too) and the lists publish writes."""
    src = pure("trajectory_kernel", shim_only)
    p = trajectory.CircleTrajectoryParams(radius, centre, rate, amplitude, 1.2, 0.1)
    plain = src.Circle(radius, centre, rate, amplitude, 1.2, 0.1, trajectory.EDGE_TOL)
    for time in (t, 1.2, 1.2 - 2e-9, 1.3 - 2e-9, 1.3):
        assert plain.reference(time) == trajectory.reference(time, p)
        assert plain.disturbance(time) == trajectory.disturbance(time, p)
        want = (amplitude if amplitude and trajectory.pulse_active(time, p) else 0.0, 0.0, 0.0)
        assert trajectory.disturbance(time, p) == want
        lists = [0.0] * 3, [0.0] * 3, [0.0] * 3
        trajectory.circle(p).publish(time, *lists)
        pos, vel = trajectory.reference(time, p)
        assert tuple(map(tuple, lists)) == (pos, vel, want)


def test_the_installed_package_runs_its_compiled_kernels_where_it_was_compiled():
    """The editable install of the test environment compiled them (setup.py); a stale
    or missing extension would fall back to the source without failing anything else."""
    if not list(FOLDER.glob("plant_kernel.cpython-*.so")):
        pytest.skip("this install of the package is plain Python (no Cython or compiler)")
    for module in (plant_kernel, controller_kernel, trajectory_kernel, clock_kernel):
        assert module.__file__.endswith(".so"), module.__file__


TOL = fmi_rules.TIME_TOLERANCE
OWN_TIMES = [0.0, 0.5, 1.0, 3.0, 1e3, -2.0]


def _step_cases():
    """(own time, t, h): on the own time, within and just beyond the tolerance
    (relative to max(1, |own|)), and bad step sizes."""
    for own in OWN_TIMES:
        room = TOL * max(1.0, abs(own))
        for t in (own, own + 0.9 * room, own - 0.9 * room, own + 1.1 * room, own - 1.1 * room,
                  own + 1e-4, math.nan, math.inf):
            for h in (1e-4, 0.0, -1e-4, math.inf, -math.inf, math.nan, 5e-324):
                yield own, t, h


@pytest.mark.parametrize("shim_only", [False, True])
def test_the_clock_takes_the_usual_step_by_the_fmi_time_rule_compiled_and_as_plain_python(
        shim_only):
    """usual() is fmi_rules.same_time with h > 0 and finite, while initialized, not
    terminated, not stale and no start value refused; the plain source decides the same."""
    clocks = [clock_kernel.Clock(TOL), pure("clock_kernel", shim_only).Clock(TOL)]
    for own, t, h in _step_cases():
        want = fmi_rules.same_time(t, own) and 0.0 < h < math.inf
        for clock in clocks:
            clock.time, clock.initialized = own, True
            assert clock.usual(t, h) == want, (own, t, h)
    for flag, value in (("initialized", False), ("terminated", True), ("stale", True),
                        ("refused_start", "Ra < 0")):
        for clock in clocks:
            clock.time, clock.initialized = 1.0, True
            clock.terminated = clock.stale = False
            clock.refused_start = None
            setattr(clock, flag, value)
            assert not clock.usual(1.0, 1e-4), flag


@pytest.mark.parametrize("shim_only", [False, True])
def test_the_clock_steps_through_advance_and_hands_the_rest_to_checked(shim_only):
    """step(t, h): advance(t, h) with the very objects given, then the time t + h; checked(t,
    h) when the step is not the usual one or advance declines, the time kept."""
    for clock in (clock_kernel.Clock(TOL), pure("clock_kernel", shim_only).Clock(TOL)):
        calls = []
        clock.advance = lambda t, h: (calls.append(("advance", t, h))
                                      or [c[0] for c in calls].count("advance") < 3)
        clock.checked = lambda t, h: calls.append(("checked", t, h)) or "checked"
        t0, h = 0.30000000000000004, 0.1
        assert clock.step(t0, h) == "checked" and clock.time == 0.0     # not initialized
        clock.initialized, clock.time = True, t0
        assert clock.step(t0, h) is True and clock.time == t0 + h
        assert calls[-1][1] is t0 and calls[-1][2] is h
        assert clock.step(clock.time, h) is True and clock.time == t0 + h + h
        assert clock.step(clock.time, h) == "checked"                   # advance declined
        assert [c[0] for c in calls] == ["checked", "advance", "advance", "advance", "checked"]
        assert clock.time == t0 + h + h


def test_a_python_subclass_of_the_compiled_clock_keeps_its_own_attributes():
    """fmu_src's StepDiscipline is one: Python attributes beside the clock's C fields."""
    class Discipline(clock_kernel.Clock):
        pass

    d = Discipline(TOL)
    d.slave, d.time, d.refused_start = "slave", 2.5, None
    assert (d.slave, d.time, d.tolerance, d.stale) == ("slave", 2.5, TOL, False)


@pytest.mark.parametrize("shim_only", [False, True])
@settings(max_examples=30, deadline=None)
@given(x=st.tuples(angle, angle, angle, rate, rate, rate, current, current, current),
       u=st.tuples(volt, volt, volt, st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)),
       n=st.sampled_from([1, 2]))
def test_the_connected_plant_is_advance_publish_and_the_wrist(shim_only, x, u, n):
    """Connected.advance: Stepper.advance with the lists' inputs, then Stepper.publish and
    Wrist.publish into the lists, to the bit; the plain source the same; a declined step
    writes nothing."""
    p = PlantParams()
    k = plant.constants(p)
    src = pure("plant_kernel", shim_only)
    ks = src.Coefficients(k.model.d_coef, k.model.v_coef, k.jr2, k.br2, k.rkm, k.kbr, k.ra,
                          k.inv_la, k.rtc, k.inv_width, k.coulomb)
    reference, wrist = plant.stepper(x, p), plant.wrist(p)
    for kernel, stepper in ((plant_kernel, plant.stepper(x, p)), (src, src.Stepper(ks, list(x)))):
        v, e = list(u[:3]), list(u[3:])
        outs = [[0.0] * 3 for _ in range(5)]
        connected = kernel.Connected(stepper, wrist, n, v, e, *outs)
        assert connected.advance(0.7, 1e-3)
        assert stepper.state() == plant.step(0.0, list(x), 1e-3, list(u), p, n)
        want = [[0.0] * 3 for _ in range(5)]
        stepper.publish(*want[:3])
        wrist.publish(want[0], want[1], want[3], want[4])
        assert outs == want
        v[1] = math.nan
        assert not connected.advance(0.7, 1e-3) and outs == want
    assert reference.advance(list(u[:3]), list(u[3:]), 1e-3, n)


@pytest.mark.parametrize("shim_only", [False, True])
def test_the_connected_controller_is_advance_then_publish(shim_only):
    src = pure("controller_kernel", shim_only)
    ctrl = _controller("extended", 1e-3)
    twin = _controller("extended", 1e-3)
    inputs = ([0.01, 0.2, 0.41], [0.6, -0.1, 0.0], [0.0, 0.2, 0.4], [0.01, 0.02, -0.03],
              [0.1, -0.5, 0.9], [0.001, 0.0, 0.0])
    for kernel, stepper in ((controller_kernel, ctrl.stepper),
                            (src, src.Stepper(_law_in(src, twin)))):
        v, e, a = [0.0] * 3, [0.0] * 3, [0.0] * 3
        connected = kernel.Connected(stepper, inputs, v, e, a)
        reference = controller_kernel.Stepper(ctrl.law)
        for _ in range(3):
            assert connected.advance(0.0, 1e-3) and reference.advance(1e-3, *inputs)
            want = [[0.0] * 3 for _ in range(3)]
            reference.publish(*want)
            assert [v, e, a] == want and stepper.state() == reference.state()
        inputs[2][0] = math.nan
        assert not connected.advance(0.0, 1e-3) and [v, e, a] == want
        inputs[2][0] = 0.0


@pytest.mark.parametrize("shim_only", [False, True])
def test_the_connected_trajectory_publishes_the_end_of_the_step(shim_only):
    src = pure("trajectory_kernel", shim_only)
    p = trajectory.CircleTrajectoryParams(dist_amplitude=0.005, dist_start=0.2,
                                          dist_duration=0.1)
    for kernel, circle in ((trajectory_kernel, trajectory.circle(p)),
                           (src, src.Circle(p.radius, p.centre, p.rate, p.dist_amplitude,
                                            p.dist_start, p.dist_duration,
                                            trajectory.EDGE_TOL))):
        lists = [[0.0] * 3 for _ in range(3)]
        connected = kernel.Connected(circle, *lists)
        for t in (0.0, 0.1999, 0.25):
            assert connected.advance(t, 1e-4)
            want = [[0.0] * 3 for _ in range(3)]
            trajectory.circle(p).publish(t + 1e-4, *want)
            assert lists == want
