"""A changed set of link masses and inertias (the plant FMU's ``mass``, ``Ixx``, ``Iyy``,
``Izz`` parameters) reaches the closed-form dynamics, checked against derivations
independent of ``rne``: this file's own DH forward kinematics for gravity, the joint-1
axis for an inertia."""

import math
from dataclasses import replace

import numpy as np
import pytest

from puma_cosim.components import dynamics, plant
from puma_cosim.components.params import ArmParams, LinkInertia, PlantParams

ARM = ArmParams()
POSES = [(0.3, -0.7, 0.4), (-1.2, 0.9, -2.1), (2.0, 0.1, 1.3)]


def with_link(arm: ArmParams, k: int, **changes) -> ArmParams:
    links = list(arm.links)
    links[k] = replace(links[k], **changes)
    return replace(arm, links=tuple(links))


def dh(theta, d, a, alpha):
    """The standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha), 4x4."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0, sa, ca, d], [0, 0, 0, 1.0]])


def com2_height(q, arm) -> float:
    """z0 of link 2's centre of mass [m] (frames 1, 2 of the DH table, docs/model.md)."""
    t = dh(q[0], 0.0, 0.0, math.pi / 2) @ dh(q[1], 0.0, arm.dh.a2, 0.0)
    return float((t @ np.array([*arm.links[1].com, 1.0]))[2])


@pytest.mark.parametrize("q", POSES)
def test_a_heavier_link_2_adds_its_own_gravity_torque(q):
    """g = dV/dq with V = sum m g0 z: 0.5 kg more on link 2 adds 0.5 g0 dz2/dq2 to
    joint 2 and nothing to joints 1 and 3."""
    extra = 0.5
    heavier = with_link(ARM, 1, mass=ARM.links[1].mass + extra)
    eps = 1e-6
    dz = (com2_height((q[0], q[1] + eps, q[2]), ARM)
          - com2_height((q[0], q[1] - eps, q[2]), ARM)) / (2 * eps)
    change = np.subtract(dynamics.gravity(q, heavier), dynamics.gravity(q, ARM))
    assert change == pytest.approx([0.0, extra * ARM.gravity * dz, 0.0], abs=1e-8)
    assert abs(change[1]) > 0.1        # the pose has a lever


@pytest.mark.parametrize("q", POSES)
def test_link_1s_inertia_about_the_joint_1_axis_adds_to_D11_alone(q):
    """Link 1's y axis is z0 (alpha1 = +90 deg): its Iyy adds to D11 and nothing else."""
    i = ARM.links[0].inertia
    more = with_link(ARM, 0, inertia=(i[0], i[1] + 0.2, i[2]))
    change = np.subtract(dynamics.mass_matrix(q, more), dynamics.mass_matrix(q, ARM))
    assert np.abs(change - np.diag([0.2, 0.0, 0.0])).max() < 1e-12


def test_the_plant_uses_the_changed_links():
    """A new parameter set is re-fitted, not served from the nominal set's cache."""
    x = [0.3, -0.7, 0.4, 0.5, -0.2, 0.1, 1.0, -2.0, 0.5]
    u = [10.0, -5.0, 3.0, 0.0, 0.0, 0.0]
    nominal = PlantParams()
    links = tuple(LinkInertia(1.3 * l.mass, l.com, tuple(0.7 * v for v in l.inertia))
                  for l in nominal.arm.links)
    changed = replace(nominal, arm=replace(nominal.arm, links=links))
    assert plant.constants(changed).model is not plant.constants(nominal).model
    a, b = plant.derivatives(0.0, x, u, nominal), plant.derivatives(0.0, x, u, changed)
    assert a[:3] == b[:3] and a[6:] == b[6:]               # rates and currents: no inertia
    assert max(abs(p - r) for p, r in zip(a[3:6], b[3:6])) > 1e-2
    again = replace(nominal, arm=replace(nominal.arm, links=links))
    assert plant.derivatives(0.0, x, u, again) == b        # the same values, the same model
