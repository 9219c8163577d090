"""Every exchanged sample of a scenario run through this master (test helper)."""
import numpy as np

from puma_cosim import master
from puma_cosim.master.recorders import MemoryRecorder
from puma_cosim.study import scenarios

COLUMNS = [f"{inst}.{var}[{k}]" for inst, names in
           (("trajectory", ("pos_ref", "vel_ref", "pos_dist")),
            ("plant", ("q", "dq", "i", "pos", "vel")), ("controller", ("v", "dq_err")))
           for var in names for k in (1, 2, 3)]
"""The exchanged variables of the scenarios, as the master names them."""


def fmi_samples(fmu_dir, name, algorithm, step, stop, variant):
    """The :data:`COLUMNS` after every communication step of scenario ``name`` run with
    the FMUs in ``fmu_dir``: an array of (steps + 1) rows (a step-aware ``variant`` as
    derived for ``step`` and ``algorithm``)."""
    memory = MemoryRecorder(COLUMNS, interval=1)
    spec = scenarios.scenario(name, variant=variant, step=step, algorithm=algorithm)
    sim = master.Simulation(scenarios.system(spec, fmu_dir), step=step, stop=stop,
                            algorithm=algorithm, observers=[memory], log=lambda *a: None)
    assert sim.run().ok
    return np.column_stack([memory.table()[c] for c in COLUMNS])
