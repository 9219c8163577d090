"""The speed work changes no result: optimized paths equal the unoptimized ones to 1e-12.

* an FMI run of paper-a (Jacobi, h = 1e-4 s) and of paper-b (Gauss-Seidel, h = 1e-3 s,
  through the disturbance pulse) under our master equals the closed loop stepped
  in-process from ``components`` (``cosim.study.reference.simulate``), every exchanged sample,
  to 1e-12 (it is in fact bit-equal);
* the slaves' batched ``get_real``/``set_real`` (``slave_support``) give what pythonfmu's
  per-variable loop gives, and fall back to it for anything outside their tables.
"""
import random
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import master
from cosim.study import reference, scenarios
from cosim.master.recorders import MemoryRecorder

ROOT = Path(__file__).resolve().parents[2]

TOL = 1e-12
COLUMNS = [f"{inst}.{var}[{k}]" for inst, names in
           (("trajectory", ("pos_ref", "vel_ref", "pos_dist")),
            ("plant", ("q", "dq", "i", "pos", "vel")), ("controller", ("v", "dq_err")))
           for var in names for k in (1, 2, 3)]


def fmi_samples(fmu_dir, name, algorithm, step, stop, variant):
    memory = MemoryRecorder(COLUMNS, interval=1)
    spec = scenarios.scenario(name, variant=variant)
    sim = master.Simulation(scenarios.system(spec, fmu_dir), step=step, stop=stop,
                            algorithm=algorithm, observers=[memory], log=lambda *a: None)
    assert sim.run().ok
    return np.column_stack([memory.table()[c] for c in COLUMNS])


@pytest.mark.parametrize("name, algorithm, step, stop, variant", [
    ("paper-a", "jacobi", 1e-4, 0.1, "calm"),
    ("paper-b", "gauss-seidel", 1e-3, 1.4, "calm"),
    ("paper-b", "jacobi", 1e-3, 1.4, "extended"),
])
def test_fmi_run_equals_the_unoptimized_in_process_loop(project_fmus, name, algorithm,
                                                        step, stop, variant):
    fmu_dir = Path(project_fmus["PumaPlant"]).parent
    got = fmi_samples(fmu_dir, name, algorithm, step, stop, variant)
    loop = reference.simulate(reference.loop(name, "fuzzy", variant=variant), step=step,
                              algorithm=algorithm, stop=stop, interval=1)
    want = np.column_stack([loop[c] for c in COLUMNS])
    assert got.shape == want.shape == (round(stop / step) + 1, len(COLUMNS))
    assert np.max(np.abs(got - want)) <= TOL


def test_batched_real_access_equals_pythonfmu_loop():
    sys.path.insert(0, str(ROOT / "fmu_src"))
    from pythonfmu import Fmi2Slave
    from fuzzy_controller import FuzzyController
    from puma_plant import PumaPlant

    for slave in (PumaPlant(instance_name="p"), FuzzyController(instance_name="c")):
        reals = [vr for vr, v in slave.vars.items() if type(v).__name__ == "UnitReal"]
        rng = random.Random(3)
        for _ in range(20):
            vrs = rng.sample(reals, rng.randint(1, len(reals)))
            assert slave.get_real(vrs) == Fmi2Slave.get_real(slave, vrs)
            assert slave.get_real(vrs) == Fmi2Slave.get_real(slave, vrs)   # cached pattern
        inputs = [vr for vr in reals if slave.vars[vr].causality.name == "input"]
        values = [rng.uniform(-1, 1) for _ in inputs]
        slave.set_real(inputs, values)
        assert Fmi2Slave.get_real(slave, inputs) == values
        outputs = [vr for vr in reals if slave.vars[vr].causality.name == "output"]
        with pytest.raises(TypeError):          # outputs have no setter, as in pythonfmu
            slave.set_real(outputs[:1], [1.0])
        with pytest.raises(KeyError):           # unknown value reference, as in pythonfmu
            slave.get_real([10_000])
