"""The model code's kernels against their references, and compiled against plain Python.

``components.plant_kernel`` and ``components.controller_kernel`` are the hot paths in
typed locals (docs/performance.md). Here:

* :func:`plant.step` is :func:`integrators.integrate` of :func:`plant.derivatives`, to the
  bit, with and without Coulomb friction and substeps;
* the kernels' source, run as plain Python (with Cython's own pure-mode module and with
  ``components/cython_shim.py`` alone), gives the same bits as the modules this package
  imports, compiled where the install compiled them;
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
from puma_cosim.components import (controller_kernel, controllers, integrators, kinematics,
                                   plant, plant_kernel, task_space, trajectory)
from puma_cosim.components.params import MotorParams, PlantParams
from puma_cosim.components.scaling import scale_used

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


def _controller(law: str, onset: float):
    sing = task_space.SingularityParams(sigma_onset=onset)
    if law == "pd":
        return controllers.PDController(controllers.PDControllerParams(singularity=sing))
    extended = law == "extended"
    return controllers.FuzzyController(controllers.FuzzyControllerParams(
        singularity=sing, feedforward=extended, integral=extended, A2_ratio=0.033,
        threshold=(0.02, 0.02, 0.02)))


def _law_in(src, ctrl):
    """``ctrl.law`` rebuilt from ``src`` (the plain-Python kernel)."""
    p = ctrl.params
    dh = (p.dh.a2, p.dh.a3, p.dh.d3, p.dh.d4)
    sing = (p.singularity.sigma_onset, p.singularity.lambda_max)
    if isinstance(ctrl, controllers.PDController):
        return src.Law(dh, sing, v_max=p.v_max, kp=p.Kp, kd=p.Kd)
    f = ctrl.fuzzy
    surface = src.Surface(f._inv_w1, f._inv_w2, f._a1, f._a2, f._a0)
    return src.Law(dh, sing, surface, p.Ku, p.A2_ratio, p.v_max, p.A0, p.threshold,
                   p.adaptive, ctrl._ff_gain, p.integral)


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
    """(The trajectory stays plain Python: compiled, it read its dataclass slower.)"""
    p = trajectory.SCENARIO_A
    for t in (0.0, 0.3, 1.2, 1.9999):
        (x, y, z), (vx, vy, _) = trajectory.reference(t, p)
        assert (x, y, z) == (p.radius * math.sin(p.rate * t), p.radius * math.cos(p.rate * t),
                             p.centre[2])
        assert (vx, vy) == (p.radius * p.rate * math.cos(p.rate * t),
                            -p.radius * p.rate * math.sin(p.rate * t))


def test_the_installed_package_runs_its_compiled_kernels_where_it_was_compiled():
    """The editable install of the test environment compiled them (setup.py); a stale
    or missing extension would fall back to the source without failing anything else."""
    if not list(FOLDER.glob("plant_kernel.cpython-*.so")):
        pytest.skip("this install of the package is plain Python (no Cython or compiler)")
    for module in (plant_kernel, controller_kernel):
        assert module.__file__.endswith(".so"), module.__file__
