"""Pre-run check: does the reference trajectory stay inside the plant's workspace?

For a system with one ``CircleTrajectory`` and one ``PumaPlant`` instance (found by
their model names, so built-in scenarios and SSP files alike), the reference
``x = c_x + R sin(w t), y = c_y + R cos(w t), z = c_z`` (``components.trajectory``)
is sampled at every communication point of the run (at most :data:`MAX_SAMPLES`
evenly spaced points) and each point is checked against the plant's DH lengths
(start values of the model description, then the system's bindings, then overrides):

* within d3 of the z0 axis: no arm pose reaches it (``inverse_kinematics`` refuses it);
* its distance from the z0 axis equals d3 to within :data:`SHOULDER_MARGIN` of the arm
  plane's reach r: the shoulder singularity (r = 0, where the IK branch flips);
* its distance from the shoulder beyond ``a2 + sqrt(a3^2 + d4^2)`` or below
  ``|a2 - sqrt(a3^2 + d4^2)|``: out of reach;
* within :data:`ELBOW_MARGIN` of either bound: the elbow singularity (arm stretched or
  folded).

The first violating sample is reported with its time and point. The check is
geometric only: it does not predict whether the controller can follow the path.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from puma_cosim.components.params import DHParams

SHOULDER_MARGIN = 1e-3
"""Smallest accepted |r| [m], the reach of the arm plane (r = 0: shoulder singularity)."""
ELBOW_MARGIN = 1e-3
"""Smallest accepted distance [m] of the wrist centre from the reach bounds."""
MAX_SAMPLES = 200_001
TRAJECTORY_MODEL, PLANT_MODEL = "CircleTrajectory", "PumaPlant"


@dataclass(frozen=True)
class Violation:
    """The first point of the reference outside the workspace."""

    time: float
    point: tuple[float, float, float]
    message: str

    def __str__(self) -> str:
        return self.message


def _value(md, parameters: Mapping, overrides: Mapping, instance: str, name: str) -> float:
    full = f"{instance}.{name}"
    if full in overrides:
        return float(overrides[full])
    if name in parameters.get(instance, {}):
        return float(parameters[instance][name])
    var = next((v for v in md.modelVariables if v.name == name), None)
    if var is None or var.start is None:
        raise KeyError(full)
    return float(var.start)


def check_circle(radius: float, centre, rate: float, dh: DHParams, times: np.ndarray,
                 names: tuple[str, str] = ("trajectory", "plant")) -> Violation | None:
    """The first sample of the circle at ``times`` outside the workspace of ``dh``, or None."""
    t = np.asarray(times, dtype=float)
    x = centre[0] + radius * np.sin(rate * t)
    y = centre[1] + radius * np.cos(rate * t)
    z = np.full_like(t, float(centre[2]))
    axis = np.hypot(x, y)                       # distance from the z0 axis
    rho2 = axis ** 2 - dh.d3 ** 2
    r = np.sqrt(np.maximum(rho2, 0.0))          # |reach| in the arm plane
    dist = np.hypot(r, z)                       # distance from the shoulder in the arm plane
    forearm = math.hypot(dh.a3, dh.d4)
    outer, inner = dh.a2 + forearm, abs(dh.a2 - forearm)
    checks = [
        (rho2 < 0.0, "lies within d3 = {d3:g} m of the z0 axis ({axis:.6g} m from it): "
                     "no arm pose reaches it"),
        (r < SHOULDER_MARGIN, "is {axis:.6g} m from the z0 axis, which equals d3 = {d3:g} m "
                              "(arm-plane reach |r| = {r_mm:.3g} mm < {sm_mm:g} mm): the shoulder "
                              "singularity"),
        (dist > outer, "is {dist:.6g} m from the shoulder, beyond the reach "
                       "a2 + sqrt(a3^2 + d4^2) = {outer:.6g} m"),
        (dist > outer - ELBOW_MARGIN, "is {dist:.6g} m from the shoulder, within {em:g} m of "
                                      "the full reach {outer:.6g} m: the elbow singularity "
                                      "(arm stretched)"),
        (dist < inner, "is {dist:.6g} m from the shoulder, inside the inner reach "
                       "|a2 - sqrt(a3^2 + d4^2)| = {inner:.6g} m"),
        (dist < inner + ELBOW_MARGIN, "is {dist:.6g} m from the shoulder, within {em:g} m of "
                                      "the inner reach {inner:.6g} m: the elbow singularity "
                                      "(arm folded)"),
    ]
    first = None
    for mask, text in checks:  # in order of severity; the earliest time wins
        hits = np.flatnonzero(mask)
        if hits.size and (first is None or hits[0] < first[0]):
            first = (int(hits[0]), text)
    if first is None:
        return None
    i, text = first
    point = (float(x[i]), float(y[i]), float(z[i]))
    detail = text.format(d3=dh.d3, axis=axis[i], r_mm=r[i] * 1e3, sm_mm=SHOULDER_MARGIN * 1e3,
                         em=ELBOW_MARGIN, dist=dist[i], outer=outer, inner=inner)
    where = ", ".join(f"{c:.6g}" for c in point)
    trajectory, plant = names
    message = (f"the reference of '{trajectory}' leaves the workspace of '{plant}' at "
               f"t = {float(t[i]):.6g} s: point ({where}) m {detail}")
    return Violation(float(t[i]), point, message)


def sample_times(start: float, stop: float, step: float) -> np.ndarray:
    """Every communication point ``start + n*step`` up to ``stop`` (thinned to MAX_SAMPLES)."""
    n = max(0, round((stop - start) / step))
    if n + 1 <= MAX_SAMPLES:
        return start + np.arange(n + 1) * step
    return np.linspace(start, stop, MAX_SAMPLES)


def check_system(system, model_descriptions: Mapping, overrides: Mapping,
                 start: float, stop: float, step: float) -> Violation | None:
    """Check the reference of a system's CircleTrajectory against its PumaPlant.

    Returns None when the system has not exactly one instance of each, or when the
    reference stays inside the workspace over ``[start, stop]``.
    """
    by_model: dict[str, list[str]] = {}
    for name, md in model_descriptions.items():
        by_model.setdefault(md.modelName, []).append(name)
    trajectories, plants = by_model.get(TRAJECTORY_MODEL, []), by_model.get(PLANT_MODEL, [])
    if len(trajectories) != 1 or len(plants) != 1:
        return None
    (traj,), (plant,) = trajectories, plants
    params, over = system.parameters, overrides or {}
    try:
        tv = lambda n: _value(model_descriptions[traj], params, over, traj, n)  # noqa: E731
        pv = lambda n: _value(model_descriptions[plant], params, over, plant, n)  # noqa: E731
        radius, rate = tv("radius"), tv("rate")
        centre = tuple(tv(f"centre[{k}]") for k in (1, 2, 3))
        dh = DHParams(a2=pv("a2"), a3=pv("a3"), d3=pv("d3"), d4=pv("d4"))
    except (KeyError, TypeError, ValueError):
        return None  # not the interface this check knows
    return check_circle(radius, centre, rate, dh, sample_times(start, stop, step),
                        (traj, plant))
