"""The paper's closed loop stepped in-process from ``components`` (no FMI).

The same computation as the three FMUs under our master, sample for sample
(docs/master.md): plant RK4 over each communication step with the voltage held,
the controller component stepped with the inputs held, the trajectory giving the
reference at the end of the step. ``fast=True`` integrates the plant with
``components.plant.stepper`` (what the PumaPlant FMU runs), ``fast=False`` with
``integrators.integrate(plant.derivatives, ...)``, the unoptimized reference path.
Used by ``bench/paper_a.py`` (the no-FMI baseline) and by
``tests/test_performance_equivalence.py`` (FMI run == this, to 1e-12).
"""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from components import controllers, integrators, plant, trajectory  # noqa: E402
from components.params import DHParams, PlantParams  # noqa: E402
from cosim import scenarios  # noqa: E402

#: names of the recorded row, in the order of :func:`run`'s samples
COLUMNS = ("pos_ref", "vel_ref", "pos_dist", "q", "dq", "i", "pos", "vel", "v", "dq_err")


def parts(name: str = "paper-a", controller: str = "fuzzy"):
    """Plant parameters, controller component and trajectory parameters of a scenario."""
    spec = scenarios.scenario(name, controller)
    pp = spec.parameters
    q0 = tuple(pp["plant"][f"q_start[{k}]"] for k in (1, 2, 3))
    cp = dict(pp["controller"])
    dh = replace(DHParams(), **{k: cp.pop(k) for k in ("a2", "a3", "d3", "d4") if k in cp})
    if controller == "pd":
        cls, make = controllers.PDControllerParams, controllers.PDController
    else:
        cls, make = controllers.FuzzyControllerParams, controllers.FuzzyController
    ctrl = make(_with(cls(dh=dh), cp))
    tp = _with(trajectory.CircleTrajectoryParams(), pp["trajectory"])
    return PlantParams(), q0, ctrl, tp


def _with(params, values: dict):
    """``params`` with FMI start values ``{"x": v, "y[2]": v}`` applied (1-based)."""
    changes: dict = {}
    for key, value in values.items():
        name, _, index = key.partition("[")
        if index:
            vec = list(changes.get(name, getattr(params, name)))
            vec[int(index.rstrip("]")) - 1] = float(value)
            changes[name] = tuple(vec)
        else:
            changes[name] = float(value)
    return replace(params, **changes)


def run(name: str = "paper-a", controller: str = "fuzzy", step: float = 1e-4,
        stop: float = 2.0, algorithm: str = "jacobi", fast: bool = True, substeps: int = 1,
        every: int = 0) -> tuple[list[list[float]], int]:
    """Run the loop; samples every ``every``-th step (0: none) as flat rows of COLUMNS.

    ``algorithm`` is ``jacobi`` or ``gauss-seidel`` in the default order (trajectory,
    plant, controller). Returns (samples, steps).
    """
    p, q0, ctrl, tp = parts(name, controller)
    steps = round(stop / step)
    x = list(q0) + [0.0] * 6
    tau = [0.0, 0.0, 0.0]
    step_fn = (plant.stepper(p) if fast else
               (lambda t, x, h, u, n: integrators.integrate(plant.derivatives, t, x, h, u, p, n)))
    outputs, reference, disturbance = plant.outputs, trajectory.reference, trajectory.disturbance
    ref, vref = reference(0.0, tp)
    dist = disturbance(0.0, tp)
    pos, vel = outputs(x, p)
    out = ctrl.initialize(tuple(ref), tuple(vref), tuple(pos), tuple(vel), tuple(x[0:3]),
                          tuple(dist))
    rows: list[list[float]] = []

    def sample():
        rows.append([*ref, *vref, *dist, *x, *pos, *vel, *out.v, *out.dq_err])

    if every:
        sample()
    gs = algorithm == "gauss-seidel"
    q = tuple(q0)
    for n in range(steps):
        t = n * step
        t_next = t + step                    # the trajectory FMU's own clock: t_n + h
        x = step_fn(t, x, step, list(out.v) + tau, substeps)
        if gs:                               # trajectory, plant, controller: newest values
            ref, vref = reference(t_next, tp)
            dist = disturbance(t_next, tp)
            pos, vel = outputs(x, p)
            out = ctrl.step(step, ref, vref, pos, vel, tuple(x[0:3]), dist)
        else:                                # everyone saw the outputs of t_n
            out = ctrl.step(step, ref, vref, pos, vel, q, dist)
            ref, vref = reference(t_next, tp)
            dist = disturbance(t_next, tp)
            pos, vel = outputs(x, p)
        q = tuple(x[0:3])
        if every and (n + 1) % every == 0:
            sample()
    return rows, steps
