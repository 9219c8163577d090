"""Per-step cost of the FMI 3.0 FMUs against the FMI 2.0 FMUs, in our master and in fmpy.

Run: ``.venv/bin/python bench/fmi3.py [--reps N]`` (about a minute at the default 5).
The same four FMUs are built once as FMI 2.0 and as FMI 3.0 (``install_shim(fmi_version=3)``
on copies); each repetition measures, the two versions interleaved so that load from
other processes hits them alike:

* ``master``: scenario A (paper-a, Jacobi, h = 1e-4 s, 0.5 s) through our master, the
  stepping loop only (``Simulation.step_to``), in this process;
* ``fmpy``:   the plant alone through fmpy's FMU2Slave / FMU3Slave: 5000 steps of
  setReal/setFloat64 (three voltages), doStep, getReal/getFloat64 (six outputs);
* ``fmpy-raw``: the same calls through the raw functions fmpy binds, with the arrays
  made once: what the FMU itself costs, without fmpy's per-call Python (whose FMI 3.0
  wrappers do more per call than its FMI 2.0 ones).

Printed: the median time per step [us] of each, and the median over repetitions of the
ratio 3.0 / 2.0 of the same repetition (target: <= 1.05).
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MASTER_STEP, MASTER_STOP = 1e-4, 0.5
FMPY_STEPS, FMPY_H = 5000, 1e-4
INPUTS = ("v[1]", "v[2]", "v[3]")
OUTPUTS = ("q[1]", "q[2]", "q[3]", "dq[1]", "dq[2]", "dq[3]")


def prepare(folder: Path) -> dict[int, Path]:
    """``{2: folder of the FMI 2.0 FMUs, 3: of the FMI 3.0 ones}``."""
    from puma_cosim.building import builder
    from puma_cosim.building.shim import install_shim

    built = builder.build_all(folder / "fmi2")
    (folder / "fmi3").mkdir()
    for fmu in built.values():
        install_shim(shutil.copy2(fmu, folder / "fmi3" / fmu.name), fmi_version=3)
    return {2: folder / "fmi2", 3: folder / "fmi3"}


def master_step_us(fmu_dir: Path) -> float:
    """Our master's stepping loop over scenario A: microseconds per communication step."""
    from puma_cosim import master
    from puma_cosim.study import scenarios

    sim = master.Simulation(scenarios.system(scenarios.scenario("paper-a"), fmu_dir),
                            step=MASTER_STEP, stop=MASTER_STOP, log=lambda *a: None)
    assert sim.initialize().ok
    t0 = time.perf_counter()
    assert sim.step_to(sim.stop).ok
    elapsed = time.perf_counter() - t0
    sim.close()
    return 1e6 * elapsed / sim.n


def fmpy_step_us(fmu: Path, version: int, tmp: Path, raw: bool = False) -> float:
    """The plant through fmpy: microseconds per set + doStep + get (``raw``: through the
    ctypes functions fmpy binds, the arrays made once)."""
    import ctypes

    import fmpy
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = fmpy.read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(fmu), str(tmp / f"plant{version}{'raw' if raw else ''}"))
    cls = FMU2Slave if version == 2 else FMU3Slave
    slave = cls(guid=md.guid if version == 2 else md.instantiationToken, unzipDirectory=unzipped,
                modelIdentifier="PumaPlant", instanceName="plant")
    slave.instantiate()
    if version == 2:
        slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    inputs, outputs = [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]
    if raw:
        dll, c = slave.dll, slave.component
        ni, no = len(inputs), len(outputs)
        vin, vout = (ctypes.c_uint32 * ni)(*inputs), (ctypes.c_uint32 * no)(*outputs)
        xin, xout = (ctypes.c_double * ni)(1.0, 2.0, 0.5), (ctypes.c_double * no)()
        flags, reached = [ctypes.c_bool() for _ in range(3)], ctypes.c_double()
        refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(reached)]
        if version == 2:
            set_values, do_step, get_values = dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal

            def step(t):
                set_values(c, vin, ni, xin)
                do_step(c, t, FMPY_H, 1)
                get_values(c, vout, no, xout)
        else:
            set_values, do_step, get_values = dll.fmi3SetFloat64, dll.fmi3DoStep, dll.fmi3GetFloat64

            def step(t):
                set_values(c, vin, ni, xin, ni)
                do_step(c, t, FMPY_H, True, *refs)
                get_values(c, vout, no, xout, no)
    else:
        set_values, get_values = ((slave.setReal, slave.getReal) if version == 2
                                  else (slave.setFloat64, slave.getFloat64))

        def step(t):
            set_values(inputs, [1.0, 2.0, 0.5])
            slave.doStep(t, FMPY_H)
            get_values(outputs)
    t0 = time.perf_counter()
    for k in range(FMPY_STEPS):
        step(k * FMPY_H)
    elapsed = time.perf_counter() - t0
    slave.terminate()
    slave.freeInstance()          # fmpy unloads the library here too
    return 1e6 * elapsed / FMPY_STEPS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_fmi3_") as tmp:
        folders = prepare(Path(tmp))
        cases = ("master", "fmpy", "fmpy-raw")
        runs = {(where, v): [] for where in cases for v in (2, 3)}
        for rep in range(args.reps):
            for v in (2, 3) if rep % 2 == 0 else (3, 2):
                plant, scratch = folders[v] / "PumaPlant.fmu", Path(tmp) / f"r{rep}"
                runs["master", v].append(master_step_us(folders[v]))
                runs["fmpy", v].append(fmpy_step_us(plant, v, scratch))
                runs["fmpy-raw", v].append(fmpy_step_us(plant, v, scratch, raw=True))
            print(f"repetition {rep + 1}/{args.reps} done", file=sys.stderr)
    print(f"{'case':8} {'FMI 2.0 [us/step]':>18} {'FMI 3.0 [us/step]':>18} {'3.0 / 2.0':>10}  target")
    for where in cases:
        ratio = statistics.median(b / a for a, b in zip(runs[where, 2], runs[where, 3]))
        print(f"{where:8} {statistics.median(runs[where, 2]):18.2f} "
              f"{statistics.median(runs[where, 3]):18.2f} {ratio:10.3f}  <= 1.05")


if __name__ == "__main__":
    main()
