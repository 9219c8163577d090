"""What a slave in a child process costs: one step's doStep with its setReal and getReal.

Where the host runs another Python, each instance's slave runs in a child process and
every FMI call is forwarded through shared memory (cosim/building/native/child_client.c).
This times, per step, ``setReal(inputs) + doStep + getReal(outputs)`` through fmpy's
FMU2Slave on the project's FMUs, in this Python in-process (the baseline) and with
``PUMA_COSIM_FMU_PROCESS=child``, and in the other Python versions found (always a child):
the round trip is the difference per step. It also reports the FMUs' sizes, how long
an instantiation takes in each case, and scenario A through this master (three FMUs,
Jacobi, 20000 steps) with every slave in-process and in a child.

    python bench/child_round_trip.py [--steps N]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

LOOP = textwrap.dedent("""
    import json, sys, time
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    fmu, steps = sys.argv[1], int(sys.argv[2])
    md = read_model_description(fmu)
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="bench")
    t0 = time.perf_counter()
    s.instantiate()
    t_inst = time.perf_counter() - t0
    s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
    values = [0.1] * len(ins)
    h = 1e-4
    times = []
    for rep in range(5):
        t0 = time.perf_counter()
        for k in range(rep * steps, (rep + 1) * steps):
            if ins:
                s.setReal(ins, values)
            s.doStep(k * h, h)
            s.getReal(outs)
        times.append((time.perf_counter() - t0) / steps)
    s.terminate(); s.freeInstance()
    print(json.dumps({"step": min(times), "instantiate": t_inst}))
""")


def measure(python: str, fmu: Path, steps: int, child: bool) -> dict:
    env = {**os.environ, "PUMA_COSIM_FMU_PROCESS": "child" if child else "auto"}
    proc = subprocess.run([python, "-c", LOOP, str(fmu), str(steps)], capture_output=True, text=True, env=env,
                          check=True)
    return json.loads(proc.stdout)


def paper_a(child: bool) -> float:
    """The stepping wall time ``puma-cosim run paper-a`` reports, in seconds."""
    import re
    import tempfile

    env = {**os.environ, "PUMA_COSIM_FMU_PROCESS": "child" if child else "auto"}
    with tempfile.TemporaryDirectory() as out:
        proc = subprocess.run([sys.executable, "-m", "puma_cosim.cli", "run", "paper-a", "--out", out, "--force"],
                              capture_output=True, text=True, env=env, check=True)
    return float(re.search(r"in ([0-9.]+) s wall", proc.stdout).group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="steps per repetition (5 repetitions)")
    args = parser.parse_args()
    from puma_cosim.building.builder import cached_fmus
    sys.path.insert(0, str(Path(__file__).parents[1] / "tests" / "fmus"))
    from test_child_process import _other_pythons

    from puma_cosim import cache

    folder = cached_fmus()
    others = []
    for exe in _other_pythons():     # the venvs tests/fmus/test_child_process.py makes
        found = sorted((cache.root() / "hosts").glob(f"fmpy-{exe.parent.parent.name}-*/bin/python"))
        if found:
            others.append(str(found[-1]))
    print(f"FMUs: {folder}")
    for fmu in sorted(folder.glob("*.fmu")):
        print(f"  {fmu.name:22s} {fmu.stat().st_size / 2**20:5.1f} MiB")
    print(f"\nper step: setReal(inputs) + doStep + getReal(outputs), h = 1e-4 s, best of 5 x {args.steps}")
    print(f"{'FMU':18s} {'host':22s} {'step/us':>8s} {'over in-process/us':>19s} {'instantiate/ms':>15s}")
    for model in ("CircleTrajectory", "FuzzyController", "PumaPlant"):
        fmu = folder / f"{model}.fmu"
        base = measure(sys.executable, fmu, args.steps, child=False)
        rows = [("this Python, in-process", base),
                ("this Python, child", measure(sys.executable, fmu, args.steps, child=True))]
        rows += [(f"Python {Path(p).parents[1].name.split('-')[1]}, child", measure(p, fmu, args.steps, False))
                 for p in others]
        for label, r in rows:
            extra = r["step"] - base["step"]
            print(f"{model:18s} {label:22s} {r['step'] * 1e6:8.2f} {extra * 1e6:19.2f} {r['instantiate'] * 1e3:15.1f}")
    runs = {"in-process": [], "child": []}
    for _ in range(3):
        for place in runs:
            runs[place].append(paper_a(place == "child"))
    here, child = sorted(runs["in-process"])[1], sorted(runs["child"])[1]
    print(f"\npaper-a through this master, stepping wall (median of 3): in-process {here:.2f} s, "
          f"every slave in a child {child:.2f} s ({child / here:.2f}x; "
          f"{(child - here) / (3 * 20000) * 1e6:.1f} us per FMU and step)")


if __name__ == "__main__":
    main()
