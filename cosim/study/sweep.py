"""Parameter sweeps of a scenario or an SSP file on Dask: a grid, a Monte Carlo sample,
or both.

A sweep is a list of runs; each run is the system with some start values changed
(``instance.variable``, as ``--set`` takes them) and optionally its own communication
step or stop time (the pseudo-parameters ``step`` and ``stop``). The spec:

* ``--grid NAME=v1,v2,...`` (repeatable): the Cartesian product of all grids;
* ``--monte-carlo N`` with ``--uniform NAME=lo,hi`` and/or ``--normal NAME=mean,sd``
  (repeatable) and ``--seed S``: N independent draws, crossed with the grid;
* ``--set NAME=value``: fixed for every run.

Runs are executed on a Dask cluster: by default a local cluster of ``--workers``
worker processes (one thread each); ``--scheduler ADDRESS`` uses an existing cluster.
Every worker process extracts each FMU once (:class:`puma_cosim.master.FmuFiles` kept) and
re-instantiates it per run, so the FMUs' Python modules are imported once per worker.
Every run's start values are checked against the FMUs' model descriptions before the
cluster starts (names, types, declared ranges: :func:`check_runs`); a run that then
fails (an FMU error or refusal, a non-finite value) is recorded with its status and
message, and the sweep goes on.

Outputs in ``--out``: ``sweep.csv`` (one row per run: index, parameters, status,
message, wall time and the tracking metrics of :mod:`puma_cosim.study.metrics`),
``sweep.json`` (the spec and a summary) and ``error_distribution.png``. A Ctrl-C or a
SIGTERM cancels the runs not finished, which are recorded with the status
``interrupted``, and the outputs are written with the runs that did finish. A folder
whose ``sweep.json`` records another spec is refused unless ``--force``.
"""
from __future__ import annotations

import contextlib
import csv
import itertools
import logging
import math
import os
import random
import signal
import statistics
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

from puma_cosim.errors import CosimError
from puma_cosim.files import replacing, write_atomic
from puma_cosim.study.scenarios import DEFAULT_VARIANT

PSEUDO = ("step", "stop")           # run settings that --grid/--uniform may vary
LABELS = ("case", "scenario", "spread", "draw")   # a spec's group columns (sweep_spec)
METRICS = ("rms_error_m", "max_error_m", "steady_state_max_error_m",
           "steady_state_rms_error_m", "final_error_m", "peak_voltage_V", "electric_energy_J",
           "voltage_step_rms_V[1]", "voltage_step_rms_V[2]", "voltage_step_rms_V[3]",
           "voltage_verdict")


class SweepError(CosimError, ValueError):
    """The sweep spec is unusable (reported before any run starts)."""


@dataclass(frozen=True)
class Run:
    """One run of a sweep: the scenario and its settings."""

    index: int
    scenario: str                  # a built-in scenario's name, or the path of an SSP file
    controller: str
    variant: str
    algorithm: str
    step: float | None
    stop: float | None
    overrides: dict = field(default_factory=dict)
    varied: dict = field(default_factory=dict)      # the swept values (for the CSV)
    labels: dict = field(default_factory=dict)      # columns naming the run's group (a spec's)


# --------------------------------------------------------------------------- spec
def _name(text: str, option: str) -> str:
    if text in PSEUDO:
        return text
    inst, dot, var = text.partition(".")
    if not dot or not inst or not var:
        raise SweepError(f"{option} '{text}': expected instance.variable (or step, stop)")
    return text


def _numbers(text: str, option: str, item: str) -> list[float]:
    if any(not v.strip() for v in text.split(",")):
        raise SweepError(f"{option} '{item}': an empty value (two commas, or one at an end)")
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise SweepError(f"{option} '{item}': values must be numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise SweepError(f"{option} '{item}': expected finite numbers")
    return values


def parse_pairs(items: Sequence[str], option: str, count: int | None = None
                ) -> dict[str, list[float]]:
    """``NAME=a,b,...`` strings to ``{NAME: [a, b, ...]}`` (``count`` values each if given)."""
    out: dict[str, list[float]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep:
            raise SweepError(f"{option} '{item}': expected NAME=values")
        name = _name(name.strip(), option)
        values = _numbers(text, option, item)
        if count is not None and len(values) != count:
            raise SweepError(f"{option} '{item}': expected {count} values")
        if name in out:
            raise SweepError(f"{option}: '{name}' given twice")
        out[name] = values
    return out


def _typed(name: str, value: float):
    """Integers stay integers (e.g. ``plant.substeps``), other values are floats."""
    return int(value) if name.endswith("substeps") and value == int(value) else value


def make_runs(scenario: str, controller: str = "fuzzy", variant: str | None = None,
              algorithm: str = "jacobi",
              step: float | None = None, stop: float | None = None,
              grid: dict[str, list[float]] | None = None,
              uniform: dict[str, list[float]] | None = None,
              normal: dict[str, list[float]] | None = None, samples: int = 0,
              seed: int = 0, fixed: dict | None = None) -> list[Run]:
    """The runs of a sweep: the grid's product, crossed with ``samples`` random draws.

    Parameters
    ----------
    grid : ``{name: values}``; uniform : ``{name: [lo, hi]}``; normal : ``{name: [mean, sd]}``
    samples : Monte Carlo draws (0: none; then ``uniform``/``normal`` must be empty)
    seed : seed of the draws (the same seed gives the same runs)
    fixed : start values for every run
    """
    grid, uniform, normal = dict(grid or {}), dict(uniform or {}), dict(normal or {})
    random_names = [*uniform, *normal]
    if (uniform or normal) and samples < 1:
        raise SweepError("--uniform/--normal need --monte-carlo N")
    if samples and not random_names:
        raise SweepError("--monte-carlo N needs at least one --uniform or --normal")
    clash = set(grid) & set(random_names) | set(uniform) & set(normal)
    if clash:
        raise SweepError(f"parameters both gridded and drawn: {sorted(clash)}")
    for name, (lo, hi) in uniform.items():
        if not lo <= hi:
            raise SweepError(f"--uniform {name}: lower bound {lo} above upper bound {hi}")
    for name, (_, sd) in normal.items():
        if sd < 0:
            raise SweepError(f"--normal {name}: negative standard deviation {sd}")
    rng = random.Random(seed)
    draws = [{**{n: rng.uniform(lo, hi) for n, (lo, hi) in uniform.items()},
              **{n: rng.gauss(mu, sd) for n, (mu, sd) in normal.items()}}
             for _ in range(samples)] or [{}]
    points = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]
    runs = []
    for point in points:
        for draw in draws:
            varied = {**point, **draw}
            overrides = {**(fixed or {}),
                         **{n: _typed(n, v) for n, v in varied.items() if n not in PSEUDO}}
            runs.append(Run(len(runs), scenario, controller, variant or DEFAULT_VARIANT,
                            algorithm, varied.get("step", step), varied.get("stop", stop),
                            overrides, varied))
    return runs


# --------------------------------------------------------------------------- one run
_WORKER: dict = {}      # per worker process: the extracted FMUs, built once


def _backend():
    """This worker's FMU files, extracted once and kept for its later runs."""
    from puma_cosim.master import FmuFiles

    files = _WORKER.get("files")
    if files is None:
        files = _WORKER["files"] = FmuFiles(keep=True)
    return files


def run_system(run: Run, fmu_dir: str):
    """The system of ``run``: its built-in scenario (a step-aware set as derived for the
    run's step and algorithm), or its SSP file (read once per process)."""
    from puma_cosim.master.ssp import read_ssp
    from puma_cosim.study import scenarios

    if run.scenario in scenarios.SCENARIOS:
        return scenarios.system(scenarios.scenario(run.scenario, run.controller, run.variant,
                                                   run.step, run.algorithm), Path(fmu_dir))
    systems = _WORKER.setdefault("systems", {})
    if run.scenario not in systems:
        systems[run.scenario] = read_ssp(run.scenario)
    return systems[run.scenario]


def check_runs(runs: Sequence[Run], fmu_dir: str) -> None:
    """SweepError naming the first run whose start values its system refuses (an unknown
    name, a wrong type, a value outside the FMU's declared range), before any run."""
    from puma_cosim.master.validate import ERROR, read_model_descriptions, validate
    from puma_cosim.master.variables import vector_shorthand

    seen: dict = {}
    for run in runs:
        system = run_system(run, fmu_dir)
        key = (run.scenario, run.controller, run.variant)   # same FMUs whatever the step
        if key not in seen:
            seen[key] = read_model_descriptions(system, _backend())
        overrides = vector_shorthand(run.overrides, seen[key])   # as Simulation takes them
        errors = [p for p in validate(system, seen[key], overrides) if p.severity == ERROR]
        if errors:
            varied = ", ".join(f"{k}={v!r}" for k, v in run.varied.items())
            raise SweepError(f"run {run.index}{f' ({varied})' if varied else ''}: "
                             f"{errors[0].message}")


def run_one(run: Run, fmu_dir: str) -> dict:
    """Execute one run; a row for the CSV. Never raises for a failed run."""
    from puma_cosim import master
    from puma_cosim.study import metrics

    row = {**_first_columns(run), "status": "", "message": "", "steps": 0,
           "wall_time_s": math.nan, "worker_pid": os.getpid()}
    started = time.perf_counter()
    try:
        system = run_system(run, fmu_dir)
        tracking = metrics.TrackingMetrics()
        sim = master.Simulation(system, step=run.step, stop=run.stop, algorithm=run.algorithm,
                                overrides=run.overrides, observers=[tracking],
                                log=lambda *args: None, backend=_backend())
        result = sim.run()
        row.update(status=str(result.status), message=result.message, steps=result.steps)
        row.update(metrics.flat(tracking.result()))
    except Exception as error:        # a failed run is recorded, never fatal to the sweep
        row.update(status="exception", message=f"{type(error).__name__}: {error}")
    row["wall_time_s"] = time.perf_counter() - started
    return row


# --------------------------------------------------------------------------- the sweep
class ProgressBar:
    """``[#####     ] 12/64 runs, 2 failed, 31.2 s`` on stderr (redrawn in place on a tty)."""

    def __init__(self, total: int, stream=sys.stderr):
        self.total, self.stream, self.started = total, stream, time.perf_counter()
        self.done = self.failed = 0

    def update(self, ok: bool) -> None:
        """One more run done (``ok``: it reached its stop time)."""
        self.done += 1
        self.failed += not ok
        bar = "#" * int(30 * self.done / max(self.total, 1))
        text = (f"[{bar:<30}] {self.done}/{self.total} runs, {self.failed} failed, "
                f"{time.perf_counter() - self.started:.1f} s")
        if self.stream.isatty():
            self.stream.write("\r" + text + ("\n" if self.done == self.total else ""))
        elif self.done == self.total or self.done % max(1, self.total // 10) == 0:
            self.stream.write(text + "\n")
        self.stream.flush()


def execute(runs: Sequence[Run], fmu_dir: Path, workers: int = 2, scheduler: str | None = None,
            progress: ProgressBar | None = None) -> list[dict]:
    """Run every run on Dask; rows in run order. ``scheduler``: address of a cluster."""
    with dask_client(workers, scheduler) as client:
        rows, stopped_by = gather(client, runs, fmu_dir, progress)
    if stopped_by:
        raise KeyboardInterrupt(stopped_by)
    return rows


@contextlib.contextmanager
def dask_client(workers: int = 2, scheduler: str | None = None):
    """A Dask client of the cluster at ``scheduler``, or of a local cluster of ``workers``
    processes (one thread each), closed after the block. The local workers ignore
    SIGINT (:func:`dask_setup`): a Ctrl-C on the terminal, which reaches every process,
    stops the sweep here (:func:`gather`), not the workers under it. The local
    cluster's processes print only distributed's critical messages: its errors are its
    own (a worker's heartbeat to a scheduler that has just closed, when a sweep is
    stopped, logs a traceback), and every run's outcome is the sweep's to report."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        client, cluster = Client(scheduler), None
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.CRITICAL,
                               preload=[__name__])
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def dask_setup(worker) -> None:
    """Dask's preload hook, run in each worker process of :func:`dask_client`'s local
    cluster as it starts: SIGINT ignored there."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def gather(client, runs: Sequence[Run], fmu_dir: Path | None,
           progress: ProgressBar | None = None) -> tuple[list[dict], str | None]:
    """Run every run on ``client``: (the rows in run order, None), or after a
    KeyboardInterrupt (Ctrl-C; ``KeyboardInterrupt("SIGTERM")`` for a SIGTERM) the rows of
    the finished runs and the others' with status ``interrupted``, and the signal's name."""
    from dask.distributed import as_completed

    futures = client.map(run_one, list(runs), fmu_dir=str(fmu_dir), pure=False)
    rows: list[dict] = []
    stopped_by = None
    try:
        # The results are fetched on Dask's loop, so an interrupt finds this thread waiting
        # on a condition, never inside Client.sync (whose cancel callback, in distributed
        # 2026.11, fails with a NameError and a traceback when it lands before its future).
        for future, result in as_completed(futures, with_results=True, raise_errors=False):
            if future.status == "finished":
                row = result
            else:                        # the worker died: record, go on
                error = result[1] if isinstance(result, tuple) else result
                row = {**_first_columns(runs[futures.index(future)]), "status": "exception",
                       "message": f"{type(error).__name__}: {error}"}
            rows.append(row)
            if progress is not None:
                progress.update(row["status"] == "ok")
    except KeyboardInterrupt as stop:
        stopped_by = stop.args[0] if stop.args else "SIGINT"
        client.cancel(futures)
        done = {r["index"] for r in rows}
        rows += [{**_first_columns(run), "status": "interrupted",
                  "message": f"interrupted by {stopped_by} before it finished"}
                 for run in runs if run.index not in done]
    return sorted(rows, key=lambda r: r["index"]), stopped_by


def _first_columns(run: Run) -> dict:
    return {"index": run.index, **run.labels,
            **{f"param:{k}": v for k, v in run.varied.items()}}


def write_csv(rows: Iterable[dict], path: Path) -> Path:
    """One row per run; columns: index, param:*, status, message, steps, wall, metrics."""
    rows = list(rows)
    params = sorted({k for r in rows for k in r if k.startswith("param:")})
    labels = list(dict.fromkeys(k for r in rows for k in r if k in LABELS))
    columns = ["index", *labels, *params, "status", "message", "steps", "wall_time_s",
               *METRICS, "worker_pid"]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v)
                             for k, v in r.items()})
    return path


def error_figure(rows: Sequence[dict], path: Path, name: str = "",
                 metric: str = "steady_state_max_error_m") -> Path | None:
    """Histogram of ``metric`` [mm] over the successful runs of the system ``name`` (None if
    there is none), titled with the system and the varied parameters."""
    values = [r[metric] * 1e3 for r in rows
              if r.get("status") == "ok" and isinstance(r.get(metric), float)
              and math.isfinite(r[metric])]
    if not values:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    varied = sorted({k.removeprefix("param:") for r in rows for k in r if k.startswith("param:")})
    others = Counter(r.get("status") for r in rows if r.get("status") != "ok")
    fig, ax = plt.subplots(figsize=(7, 4.2), layout="constrained")
    ax.hist(values, bins=min(30, max(5, len(values) // 3)), color="tab:blue", alpha=0.8)
    ax.set_xlabel(f"{metric.removesuffix('_m').replace('_', ' ')} [mm]")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"{name + ': ' if name else ''}{len(rows)} runs varying "
                 f"{', '.join(varied) or 'nothing'}\n{len(values)} ok"
                 + "".join(f", {n} {status}" for status, n in sorted(others.items())),
                 fontsize=10)
    try:
        with replacing(path) as part:
            fig.savefig(part, dpi=120, format="png")
    finally:
        plt.close(fig)
    return path


def plan_sweep(args, fixed: dict) -> list[Run]:
    """The runs of the sweep ``args`` asks for (SweepError if its spec is unusable)."""
    return make_runs(args.system, args.controller, args.variant, args.algorithm, args.step,
                     args.stop,
                     grid=parse_pairs(args.grid, "--grid"),
                     uniform=parse_pairs(args.uniform, "--uniform", 2),
                     normal=parse_pairs(args.normal, "--normal", 2),
                     samples=args.monte_carlo, seed=args.seed, fixed=fixed)


def configuration(args, name: str, fixed: dict) -> dict:
    """What a sweep's rows depend on, as sweep.json records it (not where it ran)."""
    return {"scenario": name, "system": args.system, "controller": args.controller,
            "variant": args.variant or DEFAULT_VARIANT, "algorithm": args.algorithm,
            "step_s": args.step, "stop_s": args.stop, "grid": args.grid,
            "monte_carlo": args.monte_carlo, "uniform": args.uniform, "normal": args.normal,
            "seed": args.seed, "set": fixed}


def run_sweep(args, runs: list[Run], fmu_dir: Path | None, fixed: dict, name: str,
              out: Path) -> int:
    """``puma-cosim sweep``: run ``runs`` (:func:`plan_sweep`, checked by
    :func:`check_runs`) of the system ``name``, write the outputs into ``out`` (locked);
    the exit code (130 or 143 when interrupted: the finished runs are written)."""
    out.mkdir(parents=True, exist_ok=True)
    where = args.scheduler or f"a local cluster of {args.workers} worker processes"
    print(f"{len(runs)} runs of {name} on {where}", file=sys.stderr)
    started = time.perf_counter()
    with dask_client(args.workers, args.scheduler) as client:   # written before it closes
        rows, stopped_by = gather(client, runs, fmu_dir, ProgressBar(len(runs)))
        summary = {**configuration(args, name, fixed), **tally(rows, stopped_by),
                   "wall_time_s": time.perf_counter() - started,
                   "workers": None if args.scheduler else args.workers,
                   "scheduler": args.scheduler}
        if stopped_by:
            below_bar = "\n" if sys.stderr.isatty() else ""
            print(f"{below_bar}{stopped_by}: stopping the sweep after "
                  f"{summary['runs'] - summary['interrupted']} of {summary['runs']} runs; "
                  "writing them", file=sys.stderr, flush=True)
        figure = write_outputs(rows, summary, out)
    return closing_line(summary, out, figure)


def tally(rows: Sequence[dict], stopped_by: str | None) -> dict:
    """sweep.json's counts of ``rows`` and the spread of their steady-state errors."""
    ok = [r for r in rows if r.get("status") == "ok"]
    errors = [r["steady_state_max_error_m"] for r in ok
              if isinstance(r.get("steady_state_max_error_m"), float)]
    return {"runs": len(rows), "ok": len(ok),
            "failed": sum(r["status"] not in ("ok", "interrupted") for r in rows),
            "interrupted": sum(r["status"] == "interrupted" for r in rows),
            "stopped_by": stopped_by,
            "steady_state_max_error_m": ({"min": min(errors), "max": max(errors),
                                          "median": statistics.median(errors)}
                                         if errors else None)}


def write_outputs(rows: Sequence[dict], summary: dict, out: Path) -> Path | None:
    """sweep.csv, error_distribution.png (removed if there is nothing to draw: no earlier
    sweep's stays) and sweep.json, each written whole; the figure's path."""
    import json

    with replacing(out / "sweep.csv") as part:
        write_csv(rows, part)
    figure = error_figure(rows, out / "error_distribution.png", summary["scenario"])
    if figure is None:
        (out / "error_distribution.png").unlink(missing_ok=True)
    write_atomic(out / "sweep.json", json.dumps(summary, indent=2) + "\n")
    return figure


def closing_line(summary: dict, out: Path, figure: Path | None) -> int:
    """Say how the sweep ended; its exit code."""
    runs, ok, stopped_by = summary["runs"], summary["ok"], summary["stopped_by"]
    if stopped_by:
        print(f"interrupted by {stopped_by} after {runs - summary['interrupted']} of {runs} "
              f"runs ({ok} ok), the other {summary['interrupted']} marked interrupted; "
              f"results so far in {out / 'sweep.csv'}, {out / 'sweep.json'}", file=sys.stderr)
        return 143 if stopped_by == "SIGTERM" else 130
    print(f"{ok}/{runs} runs ok in {summary['wall_time_s']:.1f} s; {out / 'sweep.csv'}"
          + (f", {figure}" if figure else ""))
    return 0 if ok == runs else 1
