"""Arm dynamics: reference values, structure of D and C, gravity as a gradient,
the explicit model against its rne primitive, energy conservation.

Reference values: tests/data/puma560_arm_terms.json (an independent RNE,
printed to 12 decimals, hence the 1e-9 relative bound).
"""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from puma_cosim.components import dynamics as dyn
from puma_cosim.components.params import ArmParams, DHParams, LinkInertia

ARM = ArmParams()
_REFERENCE_FILES = [Path(__file__).parents[1] / "data" / "puma560_arm_terms.json"]
REFERENCE = json.loads(next(f for f in _REFERENCE_FILES if f.exists()).read_text())["poses"]
angle = st.floats(-math.pi, math.pi, allow_nan=False)
joints = st.tuples(angle, angle, angle)
rates = st.tuples(*[st.floats(-3.0, 3.0, allow_nan=False)] * 3)


def rel(a, b):
    """max |a - b| / max |b| over arrays (b the reference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_reference_terms(name):
    pose = REFERENCE[name]
    q, dq = pose["q"], pose["dq"]
    for d in (dyn.mass_matrix(q, ARM), dyn.mass_matrix_rne(q, ARM)):
        assert rel(d, pose["D"]) < 1e-9
    for g in (dyn.gravity(q, ARM), dyn.gravity_rne(q, ARM)):
        assert rel(g, pose["g"]) < 1e-9
    if any(pose["c"]):
        for c in (dyn.coriolis(q, dq, ARM), dyn.coriolis_rne(q, dq, ARM),
                  np.asarray(dyn.coriolis_matrix(q, dq, ARM)) @ dq):
            assert rel(c, pose["c"]) < 1e-9
    else:
        assert max(map(abs, dyn.coriolis(q, dq, ARM))) == 0.0
    # rne composes the three: D ddq + c + g.
    ddq = (0.3, -1.2, 2.0)
    tau = dyn.rne(q, dq, ddq, ARM)
    expect = np.asarray(pose["D"]) @ ddq + np.asarray(pose["c"]) + np.asarray(pose["g"])
    assert rel(tau, expect) < 1e-9


@settings(max_examples=40, deadline=None)
@given(joints)
def test_mass_matrix_symmetric_positive_definite(q):
    for d in (np.asarray(dyn.mass_matrix(q, ARM)), np.asarray(dyn.mass_matrix_rne(q, ARM))):
        assert np.max(np.abs(d - d.T)) <= 1e-12 * np.max(np.abs(d))
        assert np.min(np.linalg.eigvalsh(0.5 * (d + d.T))) > 0.01   # kg m^2, well clear of 0


@settings(max_examples=40, deadline=None)
@given(joints, rates)
def test_explicit_model_equals_rne(q, dq):
    assert rel(dyn.mass_matrix(q, ARM), dyn.mass_matrix_rne(q, ARM)) < 1e-11
    c_ref = dyn.coriolis_rne(q, dq, ARM)
    if max(map(abs, c_ref)) > 1e-9:
        assert rel(dyn.coriolis(q, dq, ARM), c_ref) < 1e-10
    assert rel(dyn.gravity(q, ARM), dyn.gravity_rne(q, ARM)) < 1e-11


length = st.floats(0.01, 0.6)
mass = st.floats(0.1, 20.0)
offset = st.floats(-0.4, 0.4)
principal = st.floats(1e-3, 0.6)
link = st.builds(LinkInertia, mass, st.tuples(offset, offset, offset),
                 st.tuples(principal, principal, principal))


@settings(max_examples=15, deadline=None)
@given(st.builds(DHParams, length, length, length, length), st.lists(link, min_size=6,
                                                                        max_size=6),
       joints, rates)
def test_explicit_model_holds_for_any_parameters(dh, links, q, dq):
    """The closed-form structure is a property of the chain, not of the numbers."""
    arm = ArmParams(dh=dh, links=tuple(links))
    assert rel(dyn.mass_matrix(q, arm), dyn.mass_matrix_rne(q, arm)) < 1e-10
    assert rel(dyn.gravity(q, arm), dyn.gravity_rne(q, arm)) < 1e-10
    c_ref = dyn.coriolis_rne(q, dq, arm)
    if max(map(abs, c_ref)) > 1e-6:
        assert rel(dyn.coriolis(q, dq, arm), c_ref) < 1e-9


@settings(max_examples=40, deadline=None)
@given(joints, rates)
def test_ddot_minus_two_c_is_skew(q, dq):
    eps = 1e-5
    qp = [a + eps * b for a, b in zip(q, dq)]
    qm = [a - eps * b for a, b in zip(q, dq)]
    d_dot = (np.asarray(dyn.mass_matrix(qp, ARM)) - np.asarray(dyn.mass_matrix(qm, ARM))) / (2 * eps)
    c = np.asarray(dyn.coriolis_matrix(q, dq, ARM))
    n = d_dot - 2.0 * c
    # Central differences: truncation ~ eps^2 |D'''| relative to dD/dt, round-off
    # ~ 1e-16 |D| / eps absolute (independent of dq).
    d_norm = np.max(np.abs(np.asarray(dyn.mass_matrix(q, ARM))))
    tol = 1e-8 * np.max(np.abs(d_dot)) + 1e-15 * d_norm / eps
    assert np.max(np.abs(n + n.T)) < tol
    assert rel(c @ dq, dyn.coriolis(q, dq, ARM)) < 1e-12 or np.max(np.abs(c @ dq)) < 1e-12
    analytic = sum(np.asarray(dk) * w for dk, w in zip(dyn.dmass_dq(q, ARM), dq))
    assert np.max(np.abs(analytic - d_dot)) < tol


@settings(max_examples=40, deadline=None)
@given(joints)
def test_gravity_is_gradient_of_potential(q):
    eps = 1e-6
    grad = []
    for j in range(3):
        qp = list(q); qm = list(q)
        qp[j] += eps; qm[j] -= eps
        grad.append((dyn.potential_energy_direct(qp, ARM)
                     - dyn.potential_energy_direct(qm, ARM)) / (2 * eps))
    g = dyn.gravity_rne(q, ARM)
    # |g| up to ~40 N m; FD truncation ~ eps^2 * 40, round-off ~ 1e-16 * 20 J / eps.
    assert max(abs(a - b) for a, b in zip(g, grad)) < 1e-7
    assert abs(dyn.potential_energy(q, ARM) - dyn.potential_energy_direct(q, ARM)) < 1e-12


def test_free_motion_conserves_energy():
    """D ddq + C dq + g = 0 (no motors, no friction): T + V constant."""
    def rhs(t, y):
        q, dq = y[:3], y[3:]
        d = np.asarray(dyn.mass_matrix(q, ARM))
        tau = np.asarray(dyn.coriolis(q, dq, ARM)) + np.asarray(dyn.gravity(q, ARM))
        return np.concatenate([dq, np.linalg.solve(d, -tau)])

    y0 = [0.3, 0.4, -0.5, 1.5, -1.0, 2.0]
    sol = solve_ivp(rhs, (0.0, 1.5), y0, method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=False, t_eval=np.linspace(0.0, 1.5, 31))
    assert sol.success
    energy = [dyn.kinetic_energy(y[:3], y[3:], ARM) + dyn.potential_energy(y[:3], ARM)
              for y in sol.y.T]
    kinetic = [dyn.kinetic_energy(y[:3], y[3:], ARM) for y in sol.y.T]
    drift = max(abs(e - energy[0]) for e in energy)
    # The motion is lively (kinetic energy swings by tens of J); at rtol 1e-12
    # the energy drifts by about 1e-12 of that swing.
    swing = max(kinetic) - min(kinetic)
    assert swing > 1.0
    assert drift < 1e-10 * swing


def test_identification_rejects_a_chain_outside_the_structure(monkeypatch):
    """The build-time check fails loudly if rne and the closed form disagree."""
    arm = replace(ARM, gravity=9.80665)
    monkeypatch.setattr(dyn, "_PATTERN", ((0,), (1, 2, 3, 4), (3, 4), (0, 5, 6), (0, 5, 6), (0,)))
    with pytest.raises(ArithmeticError):
        dyn._identify(arm, dyn._bodies(arm))


def test_the_stored_fit_of_the_papers_arm_is_the_fit_to_the_bit():
    """components/fitted_arms.py holds what _identify gives for ArmParams(), and model()
    takes it for that arm (an edited model or arm must rewrite the literal: printed)."""
    from puma_cosim.components import fitted_arms

    fresh = dyn._identify(ARM, dyn._bodies(ARM))
    assert fitted_arms.FITS == {repr(ARM): (fresh.d_coef, fresh.v_coef)}, (
        f"components/fitted_arms.py is stale; the fit now: {fresh.d_coef!r}, {fresh.v_coef!r}")
    stored = dyn._model_by_value(ARM)
    assert (stored.d_coef, stored.v_coef, stored.bodies, stored.gravity) == (
        fresh.d_coef, fresh.v_coef, fresh.bodies, fresh.gravity)
    other = replace(ARM, gravity=9.8)
    assert repr(other) not in fitted_arms.FITS and dyn.model(other).v_coef != fresh.v_coef
