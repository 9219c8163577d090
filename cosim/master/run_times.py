"""The times of a run: start, stop and communication step [s], from the arguments, else
the system's default experiment, else the FMUs' own; and the whole number of steps
between two communication points (``t_n = t0 + n*h``, computed, never accumulated)."""
from __future__ import annotations

import math

from puma_cosim.master.fmi_rules import TIME_TOLERANCE
from puma_cosim.master.run_result import SimulationError
from puma_cosim.master.system import System


def steps_between(t_from: float, t_to: float, step: float) -> int:
    """Number of steps of ``step`` [s] from ``t_from`` to ``t_to`` [s]; SimulationError
    unless integral.

    Integral means within :data:`fmi_rules.TIME_TOLERANCE` relative of an integer.
    """
    x = (t_to - t_from) / step
    n = round(x)
    if not math.isfinite(x) or abs(x - n) > TIME_TOLERANCE * max(1.0, abs(x)):
        raise SimulationError(f"{t_to - t_from!r} s is not a whole number of {step!r} s steps")
    return n


def _fmu_defaults(mds, attribute: str) -> dict[str, float | None]:
    """``{instance: DefaultExperiment.<attribute>}`` of each model description."""
    found = {}
    for name, md in mds.items():
        value = getattr(md.defaultExperiment, attribute, None) if md.defaultExperiment else None
        found[name] = float(value) if value not in (None, "") else None
    return found


def run_times(system: System, start, stop, step, mds, log) -> tuple[float, float, float, int]:
    """(start [s], stop [s], step [s], steps) of a run: from the arguments (None: not
    given), else the system's default experiment, else the FMUs' own (``DefaultExperiment``
    of each model description ``mds``: the smallest stepSize, a stopTime they all agree
    on), said in the ``log``. SimulationError if they do not give a usable run."""
    de = system.default_experiment
    start = float(de.start if start is None else start)
    step = de.step if step is None else step
    stop = de.stop if stop is None else stop
    if step is None:
        sizes = _fmu_defaults(mds, "stepSize")
        if not sizes or None in sizes.values():
            raise SimulationError(
                "no communication step: none given, none in the system's default experiment "
                "and not every FMU's DefaultExperiment has a stepSize ("
                + ", ".join(f"{n}: {v if v is not None else 'none'}" for n, v in sizes.items())
                + ")")
        step = min(sizes.values())
        log("master", "INFO", "experiment", f"communication step {step!r} s: the smallest "
            "DefaultExperiment stepSize of the FMUs (" + ", ".join(
                f"{n}: {v!r}" for n, v in sizes.items()) + ")")
    if not step > 0:
        raise SimulationError(f"communication step must be > 0, got {step!r}")
    if stop is None:
        stops = _fmu_defaults(mds, "stopTime")
        if not stops or None in stops.values() or len(set(stops.values())) > 1:
            raise SimulationError("no stop time: none given, none in the system's default "
                                  "experiment, and the FMUs' DefaultExperiment stopTime "
                                  "do not give one")
        stop = next(iter(stops.values()))
        log("master", "INFO", "experiment", f"stop time {stop!r} s: the FMUs' "
            "DefaultExperiment stopTime")
    step, stop = float(step), float(stop)
    if not all(map(math.isfinite, (step, stop, start))):
        raise SimulationError(f"start {start!r} s, stop {stop!r} s and step "
                              f"{step!r} s must be finite")
    if stop < start:
        raise SimulationError(f"stop time {stop!r} s is before start time {start!r} s")
    if stop > start and step > stop - start:
        raise SimulationError(f"the step {step!r} s is longer than the run from "
                              f"{start!r} s to {stop!r} s")
    return start, stop, step, steps_between(start, stop, step)
