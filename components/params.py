"""Physical parameters of the PUMA 560 arm and its joint motors, in SI units.

Every value cites its source; docs/model.md tabulates them with the readings chosen.
All parameter sets are frozen dataclasses, so a set can be shared freely and
varied with :func:`dataclasses.replace`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class DHParams:
    """The link lengths of the standard DH table [m] (paper section 2, Table 1).

    Joint 1: alpha = +90 deg, a = 0, d = 0; joint 2: alpha = 0, a = a2, d = 0;
    joint 3: alpha = -90 deg, a = a3, d = d3; wrist: alpha = +90 deg, a = 0, d = d4.
    """

    a2: float = 0.4318
    a3: float = 0.0203
    d3: float = 0.15005
    d4: float = 0.4318


@dataclass(frozen=True)
class LinkInertia:
    """Mass [kg], centre of mass in the link's own DH frame [m] and principal
    inertias about the centre of mass, along that frame's axes [kg m^2]."""

    mass: float
    com: Vec3
    inertia: Vec3


def _puma_links() -> tuple[LinkInertia, ...]:
    # Corke and Armstrong-Helouvry consensus set (Corke, "A search for
    # consensus among model parameters reported for the PUMA 560 robot",
    # ICRA 1994), as tabulated in docs/model.md.
    return (
        LinkInertia(0.0, (0.0, 0.0, 0.0), (0.0, 0.35, 0.0)),
        LinkInertia(17.4, (-0.3638, 0.006, 0.2275), (0.13, 0.524, 0.539)),
        LinkInertia(4.8, (-0.0203, -0.0141, 0.070), (0.066, 0.086, 0.0125)),
        LinkInertia(0.82, (0.0, 0.019, 0.0), (1.8e-3, 1.3e-3, 1.8e-3)),
        LinkInertia(0.34, (0.0, 0.0, 0.0), (0.3e-3, 0.4e-3, 0.3e-3)),
        LinkInertia(0.09, (0.0, 0.0, 0.032), (0.15e-3, 0.15e-3, 0.04e-3)),
    )


@dataclass(frozen=True)
class ArmParams:
    """Kinematics and inertia of the arm; links 4-6 ride rigidly on link 3
    (wrist joints locked at zero). Gravity [m/s^2] acts along -z0."""

    dh: DHParams = field(default_factory=DHParams)
    links: tuple[LinkInertia, ...] = field(default_factory=_puma_links)
    gravity: float = 9.81


@dataclass(frozen=True)
class MotorParams:
    """The three joint DC motors, paper Table 3 as printed.

    ``gear`` is r_i, motor turns per joint turn (theta_m = r q); see
    docs/model.md for the paper's notation issue.
    """

    Ra: Vec3 = (1.6, 1.6, 1.6)                 # armature resistance [ohm]
    La: Vec3 = (4.8e-3, 4.8e-3, 4.8e-3)        # armature inductance [H]
    Jm: Vec3 = (2e-4, 2e-4, 2e-4)              # rotor + gear inertia [kg m^2]
    Bm: Vec3 = (1.48e-3, 8.17e-4, 1.38e-3)     # viscous friction [N m s/rad]
    Km: Vec3 = (0.2611, 0.2611, 0.2611)        # torque constant [N m/A]
    Kb: Vec3 = (0.19, 0.19, 0.19)              # back-EMF constant [V s/rad]
    gear: Vec3 = (62.55, 107.81, 53.15)        # gear ratio r [-]
    # Optional Coulomb friction, off for the paper's scenarios (docs/model.md):
    # motor-side torque Tc [N m], acting at the joint as r Tc tanh(dq / Tc_width),
    # smoothed over a joint rate Tc_width [rad/s] so fixed-step RK4 stays accurate.
    Tc: Vec3 = (0.0, 0.0, 0.0)                 # Coulomb friction, motor side [N m]
    Tc_width: float = 1e-3                     # tanh smoothing rate [rad/s]


@dataclass(frozen=True)
class PlantParams:
    """Arm plus motors: the complete plant."""

    arm: ArmParams = field(default_factory=ArmParams)
    motors: MotorParams = field(default_factory=MotorParams)
