"""Cost of the plant right-hand side and of one RK4 communication step.

Run: ``.venv/bin/python bench/plant.py``. Prints medians over repetitions
[us] for

* ``plant.derivatives`` (explicit model, plain floats: the product),
* the same right-hand side with numpy arrays and ``numpy.linalg.solve``,
* the same right-hand side with D, c + g straight from four ``rne`` calls,
* one ``integrators.integrate`` communication step at h = 1e-4 s and 1e-3 s
  with the plant FMU's default substep count (what the PumaPlant FMU runs),
* one fmi2DoStep of the built PumaPlant FMU through fmpy at h = 1e-4 s and 1e-3 s
  (set the six inputs, step, get the 15 outputs: what a master pays per step),

and the ratios to the product, all measured in the same run.
"""

from __future__ import annotations

import statistics
import sys
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from puma_cosim.components import dynamics, integrators, plant  # noqa: E402
from puma_cosim.components.params import PlantParams  # noqa: E402

DEFAULT_SUBSTEPS = 1        # the PumaPlant FMU's default `substeps`


def derivatives_numpy(t, x, u, p):
    """The plant RHS with numpy arrays and numpy.linalg.solve (baseline)."""
    k = plant.constants(p)
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    q, dq, i = x[0:3], x[3:6], x[6:9]
    d, c, g = dynamics.terms(q, dq, k.model)
    m = np.array([[d[0], d[1], d[2]], [d[1], d[3], d[4]], [d[2], d[4], d[5]]])
    m[np.diag_indices(3)] += k.jr2
    rhs = np.asarray(k.rkm) * i + u[3:6] - np.asarray(c) - np.asarray(g) - np.asarray(k.br2) * dq
    ddq = np.linalg.solve(m, rhs)
    di = (u[0:3] - np.asarray(k.ra) * i - np.asarray(k.kbr) * dq) * np.asarray(k.inv_la)
    return np.concatenate([dq, ddq, di])


def derivatives_rne(t, x, u, p):
    """The plant RHS with D from rne(q, 0, e_j) and c + g from rne(q, dq, 0)."""
    k = plant.constants(p)
    bodies, g0 = k.model.bodies, k.model.gravity
    q, dq, i = x[0:3], x[3:6], x[6:9]
    zero = (0.0, 0.0, 0.0)
    cols = [dynamics.rne_bodies(q, zero, e, bodies, 0.0)
            for e in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]
    h = dynamics.rne_bodies(q, dq, zero, bodies, g0)
    m = [[cols[j][r] + (k.jr2[r] if r == j else 0.0) for j in range(3)] for r in range(3)]
    rhs = [k.rkm[j] * i[j] + u[3 + j] - h[j] - k.br2[j] * dq[j] for j in range(3)]
    ddq = np.linalg.solve(m, rhs).tolist()
    di = [(u[j] - k.ra[j] * i[j] - k.kbr[j] * dq[j]) * k.inv_la[j] for j in range(3)]
    return list(dq) + ddq + di


def fmu_step_us(h: float, steps: int = 2000, repeat: int = 7) -> float:
    """Median cost [us] of one set-inputs, doStep, get-outputs cycle of PumaPlant via fmpy."""
    import tempfile

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from puma_cosim.building.builder import build_fmu

    with tempfile.TemporaryDirectory() as tmp:
        fmu = build_fmu("PumaPlant", Path(tmp))
        md = read_model_description(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        inputs = [vr[f"{n}[{k}]"] for n in ("v", "tau_ext") for k in (1, 2, 3)]
        outputs = [vr[f"{n}[{k}]"] for n in ("q", "dq", "i", "pos", "vel") for k in (1, 2, 3)]
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), tmp + "/x"),
                          modelIdentifier="PumaPlant", instanceName="plant")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        values = [1.0, 2.0, -1.0, 0.0, 0.0, 0.0]
        costs, n = [], 0
        for _ in range(repeat):
            start = timeit.default_timer()
            for _ in range(steps):
                slave.setReal(inputs, values)
                slave.doStep(n * h, h)
                slave.getReal(outputs)
                n += 1
            costs.append((timeit.default_timer() - start) / steps * 1e6)
        slave.terminate()
        slave.freeInstance()
    return statistics.median(costs)


def median_us(fn, number):
    runs = timeit.repeat(fn, number=number, repeat=15)
    return statistics.median(runs) / number * 1e6


def main() -> None:
    p = PlantParams()
    x = [3.13621448, 0.52788797, 0.60235615, 0.5, -0.3, 0.8, 1.0, 2.0, -1.0]
    u = [10.0, 5.0, -3.0, 0.1, 0.0, -0.1]
    plant.derivatives(0.0, x, u, p)         # build the model outside the timing
    assert np.allclose(derivatives_numpy(0.0, x, u, p), plant.derivatives(0.0, x, u, p),
                       rtol=1e-12, atol=1e-9)
    assert np.allclose(derivatives_rne(0.0, x, u, p), plant.derivatives(0.0, x, u, p),
                       rtol=1e-9, atol=1e-9)
    base = median_us(lambda: plant.derivatives(0.0, x, u, p), 20000)
    rows = [("rhs  plant.derivatives (explicit model, floats)", base, 1.0)]
    for name, fn, n in (("rhs  numpy arrays + numpy.linalg.solve", derivatives_numpy, 5000),
                        ("rhs  4 x rne + numpy.linalg.solve", derivatives_rne, 1000)):
        cost = median_us(lambda: fn(0.0, x, u, p), n)
        rows.append((name, cost, cost / base))
    for h in (1e-4, 1e-3):
        cost = median_us(lambda: integrators.integrate(plant.derivatives, 0.0, x, h, u, p,
                                                       DEFAULT_SUBSTEPS), 5000)
        rows.append((f"step RK4 h = {h:g} s, substeps = {DEFAULT_SUBSTEPS}", cost, cost / base))
        cost_np = median_us(lambda: integrators.integrate(derivatives_numpy, 0.0, x, h, u, p,
                                                          DEFAULT_SUBSTEPS), 1000)
        rows.append((f"step RK4 h = {h:g} s, numpy rhs", cost_np, cost_np / base))
    for h in (1e-4, 1e-3):
        cost = fmu_step_us(h)
        rows.append((f"FMU  PumaPlant set + doStep + get via fmpy, h = {h:g} s", cost,
                     cost / base))
    print(f"{'case':60s} {'median [us]':>12s} {'/ rhs':>8s}")
    for name, cost, ratio in rows:
        print(f"{name:60s} {cost:12.2f} {ratio:8.2f}")
    steps = 2.0 / 1e-4
    print(f"2 s of plant at h = 1e-4 s: {steps * rows[3][1] * 1e-6:.2f} s of RK4 "
          "(plant only, no FMI)")


if __name__ == "__main__":
    main()
