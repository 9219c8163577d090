"""Wall time, real-time factor and peak memory of paper-a, FMI against no FMI and libcosim.

Run: ``.venv/bin/python bench/paper_a.py [--reps N] [--quick]`` (a few minutes at the
default 5 repetitions). Every figure is the median of N repetitions, each measured in
a fresh child process (what ``puma-cosim run`` pays: extraction, loading, stepping),
the cases interleaved within each repetition so that load from other processes hits
them alike. Cases, for h = 1e-4 s and 1e-3 s over the 2 s of scenario A:

* ``fmi``        our master, Jacobi, three FMUs, no observer;
* ``fmi+rec``    the same with the CSV recorder at the CLI's default (every 1 ms);
* ``fmi+cli``    the observers of ``puma-cosim run``: the recorder, the every-step metrics
                 (puma_cosim.study.metrics.TrackingMetrics) and the voltages' every-step envelope;
* ``inproc``     the same closed loop stepped from ``components`` (puma_cosim.study.reference.simulate);
                 its ``wall`` includes importing ``components`` and building the loop;
* ``libcosim``   the same SSP (``puma-cosim build`` output) in libcosim (libcosimpy);
* ``floor``      one empty FMU as pythonfmu builds it (tests/tiny_fmus/affine.py) under
                 our master: the per-FMU, per-step cost of pythonfmu + fmpy + the master loop;
* ``fmi-pyloop`` ``fmi`` with the master's Python loop (stepping.run_python) instead of
                 the compiled one, h = 1e-4 s only;
* ``fmi-pyfmu``  ``fmi`` with the FMUs as pythonfmu builds them: its own C++ binary
                 instead of the project's native layer (``build_all(native=False)``),
                 h = 1e-4 s only;

and, for growth, ``fmi`` and ``fmi+rec`` at h = 1e-4 s with a 10x longer stop time (20 s).
Printed: ``wall`` (the whole run), ``loop`` (stepping only), real-time factor
(simulated / wall), peak RSS of the child, and the ratios against the targets of
docs/performance.md: each the median over the repetitions of the ratio of two figures
of the same repetition.

Whole processes, side by side in every repetition (``wall``: from starting the process
to its exit, as a user waits for it; :data:`PROCESSES`):

* ``cli``          ``puma-cosim run paper-a.ssp`` with its results and six figures;
* ``cli-nofig``    the same with ``--no-figures``;
* ``libcosim``     libcosimpy's whole process on the same SSP (import, load, run);
* ``cli-1step`` and ``libcosim-1step``: both for one step (``--stop`` = h, no figures:
                   one recorded row), what starting up costs;
* ``cli-cold``     ``cli`` with the figures' texts and blanks that earlier runs kept in
                   the cache removed first (what a machine's first run pays);

and the figures alone (paper-a's six, from a recorded run): ``figures-here`` draws them
in one process after importing matplotlib (``loop``: the import), ``figures-forked``
through :class:`puma_cosim.study.figure_process.FigureProcess`, whose child has
imported matplotlib meanwhile, as it does while a run steps (also printed: the CPU time
of the busier of its two drawing processes, less dependent on the machine's load), and
``figures-cold`` the same with no texts or blanks kept from earlier runs.
``--processes`` runs only these; ``--against PUMA_COSIM`` times another ``puma-cosim``'s
runs beside (another checkout's, say main's), each ratio of the same repetition. With
the in-process cases, the compiled / python ratio of ``run --no-figures`` is also
printed as it would be with the compiled model code at no cost (the compiled run less
``inproc``'s stepping): a lower bound of that ratio on this machine, whatever the model
code's speed.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.append(str(ROOT / "bench"))


# ------------------------------------------------------------------ child side
def peak_rss_mb() -> float:
    """High-water mark of this process's resident memory [MB] (VmHWM; ru_maxrss on Linux
    keeps the parent's peak across exec, so it is not used)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child(case: str, step: float, stop: float, fmu_dir: str, out: str) -> dict:
    t_start = time.perf_counter()
    if case in ("fmi", "fmi+rec", "fmi+cli", "floor", "fmi-pyloop", "fmi-pyfmu"):
        from puma_cosim import master
        from puma_cosim.master import ssp, stepping
        from puma_cosim.study import metrics, scenarios
        from puma_cosim.master.recorders import Recorder, StepEnvelope, interval_for

        observers = []
        interval = interval_for(step)
        if case in ("fmi+rec", "fmi+cli"):
            observers = [Recorder(Path(out) / "results.csv", interval=interval)]
        if case == "fmi+cli":
            observers += [metrics.TrackingMetrics(),
                          StepEnvelope([f"controller.v[{k}]" for k in (1, 2, 3)], interval)]
        if case == "floor":
            system = ssp.System(components={"a": Path(fmu_dir) / "Affine.fmu"}, connections=(),
                                parameters={},
                                default_experiment=ssp.DefaultExperiment(0.0, stop, step))
        else:
            folder = Path(fmu_dir) / "pythonfmu" if case == "fmi-pyfmu" else Path(fmu_dir)
            system = scenarios.system(scenarios.scenario("paper-a"), folder)
        runner = stepping.run_python if case == "fmi-pyloop" else None
        sim = master.Simulation(system, step=step, stop=stop, observers=observers,
                                log=lambda *a: None, runner=runner)
        t0 = time.perf_counter()
        assert sim.initialize().ok
        t1 = time.perf_counter()
        assert sim.step_to(sim.stop).ok
        t2 = time.perf_counter()
        sim.close()
        t3 = time.perf_counter()
        wall, loop = t3 - t0, t2 - t1
    elif case == "inproc":          # wall: loading the model code too, as an FMU does
        import numpy  # noqa: F401  (loaded before an FMU's code, too: fmpy imports it)

        t0 = time.perf_counter()
        import puma_cosim.components.controllers  # noqa: F401  (what the loop steps)
        import puma_cosim.components.plant  # noqa: F401
        import puma_cosim.components.trajectory  # noqa: F401
        loading = time.perf_counter() - t0
        from puma_cosim.study import reference

        t0 = time.perf_counter()
        lp = reference.loop("paper-a", "fuzzy")
        t1 = time.perf_counter()
        reference.simulate(lp, step=step, stop=stop, interval=round(stop / step))
        t2 = time.perf_counter()
        wall, loop = loading + t2 - t0, t2 - t1
    elif case.startswith("figures-"):
        return figures_child(case, fmu_dir, out)
    elif case == "libcosim":
        from libcosimpy.CosimExecution import CosimExecution

        t0 = time.perf_counter()
        execution = CosimExecution.from_ssp_file(str(Path(fmu_dir) / "paper-a.ssp"),
                                                 step_size=round(step * 1e9))
        t1 = time.perf_counter()
        assert execution.simulate_until(target_time=round(stop * 1e9))
        t2 = time.perf_counter()
        wall, loop = t2 - t0, t2 - t1
    else:
        raise ValueError(case)
    rss_mb = peak_rss_mb()
    return {"wall": wall, "loop": loop, "rss_mb": rss_mb,
            "process": time.perf_counter() - t_start}


def figures_child(case: str, fmu_dir: str, out: str) -> dict:
    """Draw paper-a's six figures from the run recorded by :func:`record_run`: ``wall``
    the drawing, ``loop`` importing matplotlib in this process (0 when forked)."""
    import pickle

    with open(Path(fmu_dir) / FIGURE_DATA, "rb") as f:
        data, table = pickle.load(f)
    loading, cpu = 0.0, []
    if case in ("figures-forked", "figures-cold"):
        from puma_cosim.study import figure_process

        if case == "figures-cold":
            forget_kept()

        times = Path(out) / "cpu.txt"
        times.unlink(missing_ok=True)
        figure_process._draw_all = _timed(figure_process._draw_all, times)
        drawer = figure_process.FigureProcess(span=(0.0, 2.0))
        time.sleep(3.0)                   # its child imports matplotlib, as beside a run
        t0 = time.perf_counter()
        written = drawer.draw(data, out, "paper-a.ssp", table)
        cpu = sorted(float(line) for line in times.read_text().split())
    else:
        t0 = time.perf_counter()
        from puma_cosim.study import plots
        loading = time.perf_counter() - t0

        class Envelope:
            def table(self):
                return table
        t0 = time.perf_counter()
        written = plots.write_figures(data, out, "paper-a.ssp", envelope=Envelope())
    wall = time.perf_counter() - t0
    assert len(written) == 6, written
    return {"wall": wall, "loop": loading, "rss_mb": peak_rss_mb(),
            "process": time.perf_counter() - t0, "cpu": cpu}


def _timed(draw_all, times: Path):
    """``draw_all`` (figure_process._draw_all, run in each drawing process), appending
    the CPU time [s] it took to ``times``."""
    def timed(jobs):
        start = time.process_time()
        try:
            return draw_all(jobs)
        finally:
            with open(times, "a") as f:
                f.write(f"{time.process_time() - start:.4f}\n")
    return timed


FIGURE_DATA = "figure-data.pkl"


def record_run(fmu_dir: str) -> None:
    """paper-a as ``puma-cosim run`` records it (every 1 ms, the voltages' every-step
    envelope), pickled into ``fmu_dir`` for :func:`figures_child`."""
    import pickle

    from puma_cosim import master
    from puma_cosim.master.recorders import Recorder, StepEnvelope, interval_for, read_results
    from puma_cosim.master import ssp

    with tempfile.TemporaryDirectory(prefix="bench_") as tmp:
        interval = interval_for(1e-4)
        envelope = StepEnvelope([f"controller.v[{k}]" for k in (1, 2, 3)], interval)
        recorder = Recorder(Path(tmp) / "results.csv", interval=interval)
        sim = master.Simulation(ssp.read_ssp(Path(fmu_dir) / "paper-a.ssp"),
                                observers=[recorder, envelope], log=lambda *a: None)
        assert sim.initialize().ok and sim.step_to(sim.stop).ok
        sim.close()
        data = read_results(recorder.path)
    with open(Path(fmu_dir) / FIGURE_DATA, "wb") as f:
        pickle.dump((data, envelope.table()), f)


# ------------------------------------------------------------------ whole processes
def cli_command() -> list[str]:
    """``puma-cosim`` as installed beside this Python (else ``python -m puma_cosim.cli``)."""
    script = Path(sys.executable).with_name("puma-cosim")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "puma_cosim.cli"]


LIBCOSIM = ("import sys\n"
            "from libcosimpy.CosimExecution import CosimExecution\n"
            "ex = CosimExecution.from_ssp_file(sys.argv[1], step_size=round(float(sys.argv[2]) * 1e9))\n"
            "assert ex.simulate_until(target_time=round(float(sys.argv[3]) * 1e9))\n")


AGAINST: list[str] = []
"""Another ``puma-cosim`` (``--against``, say another checkout's): its ``cli*`` cases too."""


def process_argv(case: str, step: float, stop: float, fmu_dir: Path, out: str) -> list[str]:
    """The command line of a whole-process case (:data:`PROCESSES`)."""
    ssp = str(fmu_dir / ("python-model-code" if case.startswith("cli-py") else ".")
              / "paper-a.ssp")
    if case.startswith("libcosim"):
        return [sys.executable, "-c", LIBCOSIM, ssp, repr(step), repr(stop)]
    cli = AGAINST if case.endswith("@against") else cli_command()
    extra = ["--no-figures"] if case.startswith(("cli-nofig", "cli-py-nofig")) else []
    return [*cli, "run", ssp, "--step", repr(step), "--stop", repr(stop), "--out", out,
            *extra]


PROCESSES = [("cli", 1e-4, 2.0), ("cli-nofig", 1e-4, 2.0), ("libcosim", 1e-4, 2.0),
             ("cli-1step", 1e-4, 1e-4), ("libcosim-1step", 1e-4, 1e-4),
             ("cli-py-nofig", 1e-4, 2.0), ("cli-cold", 1e-4, 2.0)]
"""The whole-process cases, (case, h, stop); ``cli-py-nofig``: ``cli-nofig`` with the FMUs
built with ``--model-code python`` (the model's sources only, in ``python-model-code/``);
``cli-cold``: ``cli`` without what earlier runs kept of the figures (:func:`forget_kept`)."""
FIGURES = [("figures-here", 1e-4, 2.0), ("figures-forked", 1e-4, 2.0),
           ("figures-cold", 1e-4, 2.0)]


def forget_kept() -> None:
    """Remove the figures' texts and blanks that earlier runs kept in the cache
    (puma_cosim.study.figure_process.STORE, puma_cosim.study.blank_store.FOLDER): the next
    draws them as a first run does."""
    import shutil

    from puma_cosim import cache
    from puma_cosim.study.blank_store import FOLDER
    from puma_cosim.study.figure_process import STORE

    (cache.root() / STORE).unlink(missing_ok=True)
    shutil.rmtree(cache.root() / FOLDER, ignore_errors=True)


PROCESS_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
"""The processes' environment: this one's, with Python's bytecode cache as an installed
package has it (a checkout run with PYTHONDONTWRITEBYTECODE compiles its modules anew
in every process: 60-80 ms of each start here)."""


def measure_process(case, step, stop, fmu_dir) -> dict:
    """One whole-process case: its wall time, from starting it to its exit (``rss_mb``:
    NaN; ru_maxrss of a child counts the parent's pages it started with)."""
    if case.startswith("cli-cold"):
        forget_kept()
    with tempfile.TemporaryDirectory(prefix="bench_") as out, \
            tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.run(process_argv(case, step, stop, fmu_dir, out), env=PROCESS_ENV,
                              stdout=subprocess.DEVNULL, stderr=err)
        wall = time.perf_counter() - t0
        if proc.returncode:
            err.seek(0)
            raise RuntimeError(f"{case} h={step} stop={stop} failed:\n"
                               f"{err.read().decode(errors='replace')[-2000:]}")
    return {"wall": wall, "loop": float("nan"), "rss_mb": float("nan")}


# ------------------------------------------------------------------ parent side
def prepare(folder: Path, full: bool = True) -> Path:
    """The FMUs (with the native layer, and, if ``full``, with pythonfmu's binary in
    ``folder/pythonfmu``), paper-a.ssp, the empty Affine FMU and a recorded run of
    paper-a for the figures (:func:`record_run`) in ``folder``."""
    from pythonfmu.builder import FmuBuilder

    from puma_cosim.building import builder as build

    paper_a_ssp(folder)
    paper_a_ssp(folder / "python-model-code", model_code="python")
    if full:
        build.build_all(folder / "pythonfmu", native=False)
    FmuBuilder.build_FMU(ROOT / "tests" / "tiny_fmus" / "affine.py", dest=folder)
    subprocess.run([sys.executable, __file__, "--record", str(folder)], check=True,
                   capture_output=True)
    for case, step, stop in PROCESSES:       # the bytecode cache, and a first run of each
        measure_process(case, step, stop, folder)
    return folder


def paper_a_ssp(folder: Path, model_code: str = "compiled") -> Path:
    """paper-a's FMUs built into ``folder`` with ``model_code`` (puma-cosim build
    --model-code), and paper-a.ssp of them there."""
    from puma_cosim.building import builder
    from puma_cosim.master import ssp
    from puma_cosim.study import scenarios

    builder.build_all(folder, model_code=model_code)
    return ssp.write_ssp(scenarios.system(scenarios.scenario("paper-a"), folder),
                         folder / "paper-a.ssp")


def measure(case, step, stop, fmu_dir) -> dict:
    if (case, step, stop) in PROCESSES:     # (PROCESSES with --against's cases)
        return measure_process(case, step, stop, fmu_dir)
    with tempfile.TemporaryDirectory(prefix="bench_") as out:
        proc = subprocess.run([sys.executable, __file__, "--child", case, repr(step), repr(stop),
                               str(fmu_dir), out], capture_output=True, text=True,
                              env={**os.environ, "PYTHONHASHSEED": "0"})
    if proc.returncode:
        raise RuntimeError(f"{case} h={step} stop={stop} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def median(runs, key):
    return statistics.median(r[key] for r in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="3 repetitions, no 20 s runs")
    parser.add_argument("--json", type=Path, help="also write the medians here")
    parser.add_argument("--processes", action="store_true",
                        help="only the whole processes and the figures")
    parser.add_argument("--against", metavar="PUMA_COSIM",
                        help="also time this puma-cosim's runs (another checkout's)")
    args = parser.parse_args()
    if args.against:
        AGAINST[:] = [args.against]
        PROCESSES.extend([(f"{c}@against", h, stop) for c, h, stop in PROCESSES
                          if c.startswith("cli")])
    reps = 3 if args.quick else args.reps
    cases = [(c, h, 2.0) for h in (1e-4, 1e-3)
             for c in ("fmi", "fmi+rec", "fmi+cli", "inproc", "libcosim")]
    cases += [("floor", 1e-4, 2.0), ("fmi-pyloop", 1e-4, 2.0), ("fmi-pyfmu", 1e-4, 2.0)]
    if not args.quick:
        cases += [("fmi", 1e-4, 20.0), ("fmi+rec", 1e-4, 20.0), ("inproc", 1e-4, 20.0)]
    if args.processes:
        cases = []
    cases += PROCESSES + FIGURES
    with tempfile.TemporaryDirectory(prefix="bench_fmus_") as tmp:
        fmu_dir = prepare(Path(tmp), full=not args.processes)
        results: dict = {c: [] for c in cases}
        for rep in range(reps):
            for c in cases:
                results[c].append(measure(*c, fmu_dir))
            print(f"repetition {rep + 1}/{reps} done", file=sys.stderr)
    med = {c: {k: median(r, k) for k in ("wall", "loop", "rss_mb")} for c, r in results.items()}
    for forked in FIGURES[1:]:
        med[forked]["cpu"] = statistics.median(max(r["cpu"]) for r in results[forked])

    print(f"machine: {os.cpu_count()} cores, {os.uname().machine}, Python "
          f"{sys.version.split()[0]}; medians of {reps} repetitions (child processes)")
    print(f"\n{'case':14s} {'h [s]':>7s} {'stop':>6s} {'wall [s]':>9s} {'loop [s]':>9s} "
          f"{'RTF':>6s} {'us/step':>8s} {'peak RSS [MB]':>14s}")
    for (c, h, stop), m in med.items():
        steps = round(stop / h)
        print(f"{c:14s} {h:7.0e} {stop:6g} {m['wall']:9.3f} {m['loop']:9.3f} "
              f"{stop / m['wall']:6.2f} {m['loop'] / steps * 1e6:8.1f} {m['rss_mb']:14.1f}")

    def ratio(a, b, key="wall"):
        """Median over the repetitions of a/b, both of the same repetition (run one
        shortly after the other, so that a slow phase of the machine hits both)."""
        return statistics.median(x[key] / y[key] for x, y in zip(results[a], results[b]))

    rows = [] if args.processes else core_rows(args, med, ratio)
    rows += process_rows(med, ratio)
    if not args.processes:
        rows.append(model_code_bound(results))
    print(f"\n{'figure':48s} {'value':>9s}  target")
    for name, value, target in rows:
        print(f"{name:48s} {value:9.3f}  {target}")
    if args.json:
        args.json.write_text(json.dumps({f"{c}|{h}|{s}": m for (c, h, s), m in med.items()},
                                        indent=1))


def process_rows(med, ratio) -> list:
    """The whole processes' and the figures' rows: (name, value, target)."""
    rows = [("puma-cosim run paper-a.ssp, figures [s]", med[PROCESSES[0]]["wall"], "-"),
            ("  the same, --no-figures [s]", med[PROCESSES[1]]["wall"], "-"),
            ("libcosim's whole process [s]", med[PROCESSES[2]]["wall"], "-"),
            ("run with figures / libcosim, whole process", ratio(PROCESSES[0], PROCESSES[2]),
             "<= 0.5"),
            ("run --no-figures / libcosim, whole process", ratio(PROCESSES[1], PROCESSES[2]),
             "-"),
            ("one step: puma-cosim run [s]", med[PROCESSES[3]]["wall"], "-"),
            ("one step: libcosim's process [s]", med[PROCESSES[4]]["wall"], "-"),
            ("one step: run / libcosim", ratio(PROCESSES[3], PROCESSES[4]), "<= 1.1"),
            ("six figures, one process [s]", med[FIGURES[0]]["wall"], "-"),
            ("  importing matplotlib first [s]", med[FIGURES[0]]["loop"], "-"),
            ("six figures, forked as in a run [s]", med[FIGURES[1]]["wall"], "<= 0.4"),
            ("  CPU of the busier drawing process [s]", med[FIGURES[1]]["cpu"], "-"),
            ("  the same, no texts kept from earlier runs [s]", med[FIGURES[2]]["wall"],
             "-"),
            ("  its busier drawing process's CPU [s]", med[FIGURES[2]]["cpu"], "-"),
            ("run with figures, no texts kept [s]", med[PROCESSES[6]]["wall"], "-"),
            ("  the same / libcosim, whole process", ratio(PROCESSES[6], PROCESSES[2]), "-")]
    for case, h, stop in PROCESSES:
        if case.endswith("@against"):
            mine = (case.removesuffix("@against"), h, stop)
            rows.append((f"{case}: wall [s]", med[(case, h, stop)]["wall"], "-"))
            rows.append((f"  {mine[0]} / {case}", ratio(mine, (case, h, stop)), "-"))
    rows.append(("run --no-figures, --model-code python FMUs [s]", med[PROCESSES[5]]["wall"], "-"))
    rows.append(("run --no-figures: compiled / python model code", ratio(PROCESSES[1],
                                                                         PROCESSES[5]), "<= 0.4"))
    return rows


def model_code_bound(results) -> tuple:
    """The row of ``run --no-figures``'s compiled / python ratio as it would be if the
    compiled model code took no time: the compiled run less the in-process loop's
    stepping (the model code and the loop around it, so a lower bound), over the python
    run; the median over the repetitions."""
    nofig, python, inproc = PROCESSES[1], PROCESSES[5], ("inproc", 1e-4, 2.0)
    return ("  the same, model code at no cost (lower bound)", statistics.median(
        (a["wall"] - c["loop"]) / b["wall"]
        for a, b, c in zip(results[nofig], results[python], results[inproc])), "-")


def core_rows(args, med, ratio) -> list:
    """The rows of the in-process cases: (name, value, target)."""
    rows = []
    a4 = ("fmi", 1e-4, 2.0)
    rows.append(("paper-a h=1e-4 wall [s] (init + loop)", med[a4]["wall"], "<= 1.0"))
    rows.append(("paper-a h=1e-4 loop only [s]", med[a4]["loop"], "(<= 1.0)"))
    rows.append(("in-process step, h=1e-4 [us]", med[("inproc", 1e-4, 2.0)]["loop"] / 2e4 * 1e6,
                 "<= 8"))
    for h in (1e-4, 1e-3):
        rows.append((f"FMI / in-process, h={h:g} (loop)",
                     ratio(("fmi", h, 2.0), ("inproc", h, 2.0), "loop"), "<= 1.3"))
        rows.append((f"FMI / in-process, h={h:g} (wall)",
                     ratio(("fmi", h, 2.0), ("inproc", h, 2.0)), "<= 1.3"))
        rows.append((f"our master / libcosim, h={h:g} (wall)",
                     ratio(("fmi", h, 2.0), ("libcosim", h, 2.0)), "<= 1.0"))
        rows.append((f"our master / libcosim, h={h:g} (loop)",
                     ratio(("fmi", h, 2.0), ("libcosim", h, 2.0), "loop"), "<= 1.0"))
    rows.append(("peak RSS, FMI + recorder, 2 s [MB]", med[("fmi+rec", 1e-4, 2.0)]["rss_mb"],
                 "<= 300"))
    for h in (1e-4, 1e-3):
        rows.append((f"CLI observers / recorder only, h={h:g} (loop)",
                     ratio(("fmi+cli", h, 2.0), ("fmi+rec", h, 2.0), "loop"), "-"))
    for c, what in (("fmi-pyloop", "Python master loop"), ("fmi-pyfmu", "pythonfmu's binary")):
        rows.append((f"{what} / fmi, h=1e-4 (loop)", ratio((c, 1e-4, 2.0), a4, "loop"), "-"))
    floor = med[("floor", 1e-4, 2.0)]["loop"] / 20000 * 1e6
    rows.append(("floor: one empty FMU per step [us]", floor, "-"))
    rows.append(("3 x floor / FMI step at h=1e-4", 3 * floor / (med[a4]["loop"] / 2e4 * 1e6),
                 "-"))
    if not args.quick:
        for c in ("fmi", "fmi+rec", "inproc"):
            rows.append((f"{c}: wall(20 s) / wall(2 s)", ratio((c, 1e-4, 20.0), (c, 1e-4, 2.0)),
                         "~10 (linear)"))
        for c in ("fmi", "fmi+rec"):
            rows.append((f"{c}: RSS(20 s) / RSS(2 s)",
                         ratio((c, 1e-4, 20.0), (c, 1e-4, 2.0), "rss_mb"), "~1 (flat)"))
    return rows


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--record":
        record_run(sys.argv[2])
    elif len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(json.dumps(child(sys.argv[2], float(sys.argv[3]), float(sys.argv[4]),
                               sys.argv[5], sys.argv[6])))
    else:
        main()
