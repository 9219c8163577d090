"""The compiled model code against the same source as plain Python, per call and per step.

Run: ``.venv/bin/python bench/model_code.py [--reps N]`` (about a minute). Each
repetition measures both kinds in fresh child processes, interleaved: the installed
package's compiled modules, and the same sources run as plain Python
(``PUMA_COSIM_MODEL_CODE=python``). Printed per case: the median over the repetitions
[us] and the median of the repetitions' ratios compiled / plain. Cases:

* ``plant.step``: one RK4 communication step of the plant at h = 1e-4 s (one substep),
  the functional API (lists in and out);
* ``plant stepper``: the same step as the plant FMU's doStep makes it: the stepper in
  place (``plant.stepper``), then its state and the wrist written into the output lists;
* ``controller.step``: one step of the fuzzy controller (calm set) on scenario A's inputs,
  the Python API (a ``ControllerOutput`` back);
* ``controller stepper``: the same step as the controller FMU's doStep makes it: the
  kernel's stepper on the input lists, the outputs written into lists;
* ``trajectory``: the reference and the disturbance at one time;
* ``in-process step``: one step of scenario A's closed loop stepped from ``components``
  (``puma_cosim.study.reference.simulate``, h = 1e-4 s, Jacobi, 0.5 s), recorder included.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time, timeit
from puma_cosim.components import plant, plant_kernel, trajectory
from puma_cosim.study import reference
compiled = plant_kernel.__file__.endswith(".so")
lp = reference.loop("paper-a")
ctrl = lp.make_controller()
x = list(lp.q_start) + [0.0] * 6
pos, vel = plant.outputs(x, lp.plant)
ref, rate = trajectory.reference(0.01, lp.trajectory)
args = (ref, rate, pos, vel, tuple(x[:3]), (0.0, 0.0, 0.0))
u = [1.0, 2.0, 3.0, 0.0, 0.0, 0.0]
body, wrist = plant.stepper(x, lp.plant), plant.wrist(lp.plant)
q, dq, i, p, w = ([0.0] * 3 for _ in range(5))
v, e, a = [0.0] * 3, [0.0] * 3, [0.0] * 3
lists = [list(arg) for arg in args]
def plant_stepper():
    body.load(x)
    body.advance(u[:3], u[3:], 1e-4, 1)
    body.publish(q, dq, i)
    wrist.publish(q, dq, p, w)
def controller_stepper():
    ctrl.stepper.advance(1e-4, *lists)
    ctrl.stepper.publish(v, e, a)
def best(f, n):
    return min(timeit.repeat(f, number=n, repeat=5)) / n * 1e6
out = {"compiled": compiled,
       "plant.step": best(lambda: plant.step(0.0, x, 1e-4, u, lp.plant), 5000),
       "plant stepper": best(plant_stepper, 5000),
       "controller.step": best(lambda: ctrl.step(1e-4, *args), 5000),
       "controller stepper": best(controller_stepper, 5000),
       "trajectory": best(lambda: (trajectory.reference(0.3, lp.trajectory),
                                   trajectory.disturbance(0.3, lp.trajectory)), 5000)}
t = time.perf_counter()
reference.simulate(lp, step=1e-4, stop=0.5)
out["in-process step"] = (time.perf_counter() - t) / 5000 * 1e6
print(json.dumps(out))
"""
CASES = ("plant.step", "plant stepper", "controller.step", "controller stepper",
         "trajectory", "in-process step")


def measure(plain: bool) -> dict:
    env = dict(os.environ)
    if plain:
        env["PUMA_COSIM_MODEL_CODE"] = "python"
    run = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                         text=True, check=True, cwd=ROOT)
    result = json.loads(run.stdout)
    assert result["compiled"] != plain, "the package's model code is not compiled here"
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=5)
    reps = parser.parse_args().reps
    runs = [(measure(False), measure(True)) for _ in range(reps)]
    print(f"{'case':<20}{'compiled [us]':>15}{'plain [us]':>13}{'compiled / plain':>19}")
    for case in CASES:
        fast = statistics.median(c[case] for c, _ in runs)
        slow = statistics.median(p[case] for _, p in runs)
        ratio = statistics.median(c[case] / p[case] for c, p in runs)
        print(f"{case:<20}{fast:>15.3f}{slow:>13.3f}{ratio:>19.3f}")
    print(f"({reps} repetitions; load average {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
