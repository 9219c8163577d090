"""The PumaPlant FMU's link masses and inertias (``mass``, ``Ixx``, ``Iyy``, ``Izz``
``[1..6]``): set through FMI, they give the in-process plant of those parameters."""

import math
from dataclasses import replace

import numpy as np

from puma_cosim.components import integrators, plant
from puma_cosim.components.params import LinkInertia, PlantParams
from puma_cosim.study.scenarios import start_angles

V3 = lambda name: [f"{name}[{k}]" for k in (1, 2, 3)]  # noqa: E731
STATE = V3("q") + V3("dq") + V3("i")


def test_the_links_set_through_fmi_are_the_plants(instance):
    nominal = PlantParams()
    factors = [0.6, 1.4, 0.8, 1.2, 0.5, 1.5]
    start, links = {}, []
    for k, (link, f) in enumerate(zip(nominal.arm.links, factors), start=1):
        inertia = tuple(f * (1.1 - 0.1 * j) * v for j, v in enumerate(link.inertia))
        links.append(LinkInertia(f * link.mass, link.com, inertia))
        start.update({f"mass[{k}]": f * link.mass, f"Ixx[{k}]": inertia[0],
                      f"Iyy[{k}]": inertia[1], f"Izz[{k}]": inertia[2]})
    p = replace(nominal, arm=replace(nominal.arm, links=tuple(links)))
    q0, h = start_angles(), 1e-3
    fmu = instance("PumaPlant", {**dict(zip(V3("q_start"), q0)), **start})
    assert fmu.get([f"mass[{k}]" for k in range(1, 7)]) == [link.mass for link in links]
    x = x_nominal = list(q0) + [0.0] * 6
    for n in range(200):
        u = [20 * math.sin(9 * n * h), -10.0, 5.0, 0.0, 0.0, 0.0]
        fmu.set(dict(zip(V3("v") + V3("tau_ext"), u)))
        fmu.slave.doStep(n * h, h)
        x = integrators.integrate(plant.derivatives, n * h, x, h, u, p, 1)
        x_nominal = integrators.integrate(plant.derivatives, n * h, x_nominal, h, u, nominal, 1)
    assert np.allclose(fmu.get(STATE), x, rtol=1e-12, atol=1e-12)
    assert max(abs(a - b) for a, b in zip(x[3:6], x_nominal[3:6])) > 1e-3  # they mattered
