"""The in-process loop takes the FMUs' parameter names as the FMUs do: the plant's link
masses and inertias, the bound per joint and its one-value shorthand."""

import numpy as np

from puma_cosim.master import Simulation
from puma_cosim.master.recorders import MemoryRecorder
from puma_cosim.study import compare, reference, scenarios

OVERRIDES = {"plant.mass[2]": 22.0, "plant.Iyy[1]": 0.5, "plant.Izz[3]": 0.02,
             "plant.Ixx[4]": 2.5e-3, "controller.scale_max[3]": 12.5,
             "controller.scale_max": 40.0, "controller.rate": 200.0,
             "controller.threshold[1]": 10.0,
             "controller.threshold[2]": 10.0, "controller.threshold[3]": 10.0}


def test_in_process_loop_with_changed_links_and_bounds_equals_the_fmus():
    lp = reference.loop("paper-a", "fuzzy", dict(OVERRIDES))
    assert lp.controller.scale_max == (40.0, 40.0, 12.5)
    assert lp.plant.arm.links[1].mass == 22.0 and lp.plant.arm.links[2].inertia[2] == 0.02
    mine = reference.simulate(lp, step=1e-4, stop=0.03)
    system = scenarios.system(scenarios.scenario("paper-a"), compare.fmu_dir())
    memory = MemoryRecorder(interval=10)
    sim = Simulation(system, step=1e-4, stop=0.03, overrides=OVERRIDES,
                     observers=[memory], log=lambda *args: None)
    assert sim.run().ok
    fmus = memory.table()
    assert len(fmus) == len(mine)
    for name in ("plant.pos[1]", "plant.q[2]", "controller.v[3]", "controller.scale[3]",
                 "controller.scale[1]"):
        np.testing.assert_allclose(mine[name], fmus[name], rtol=1e-10, atol=1e-12)
    assert fmus["controller.scale[3]"].max() == 12.5      # joint 3 reached its own bound
    assert fmus["controller.scale[1]"].max() == 40.0
    nominal = reference.simulate(reference.loop("paper-a", "fuzzy", {
        k: v for k, v in OVERRIDES.items() if k.startswith("controller")}), 1e-4, stop=0.03)
    assert np.abs(nominal["plant.q[2]"] - mine["plant.q[2]"]).max() > 1e-6  # links mattered
