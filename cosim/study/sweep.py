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
``sweep.json`` (the spec and a summary) and ``error_distribution.png``.
"""
from __future__ import annotations

import csv
import itertools
import math
import os
import random
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

from puma_cosim.errors import CosimError
from puma_cosim.study.scenarios import DEFAULT_VARIANT

PSEUDO = ("step", "stop")           # run settings that --grid/--uniform may vary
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


# --------------------------------------------------------------------------- spec
def _name(text: str, option: str) -> str:
    if text in PSEUDO:
        return text
    inst, dot, var = text.partition(".")
    if not dot or not inst or not var:
        raise SweepError(f"{option} '{text}': expected instance.variable (or step, stop)")
    return text


def _numbers(text: str, option: str, item: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SweepError(f"{option} '{item}': values must be numbers") from None
    if not values or not all(math.isfinite(v) for v in values):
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
    """The system of ``run``: its built-in scenario, or its SSP file (read once per
    process)."""
    from puma_cosim.master.ssp import read_ssp
    from puma_cosim.study import scenarios

    if run.scenario in scenarios.SCENARIOS:
        return scenarios.system(scenarios.scenario(run.scenario, run.controller, run.variant),
                                Path(fmu_dir))
    systems = _WORKER.setdefault("systems", {})
    if run.scenario not in systems:
        systems[run.scenario] = read_ssp(run.scenario)
    return systems[run.scenario]


def check_runs(runs: Sequence[Run], fmu_dir: str) -> None:
    """SweepError naming the first run whose start values its system refuses (an unknown
    name, a wrong type, a value outside the FMU's declared range), before any run."""
    from puma_cosim.master.validate import ERROR, read_model_descriptions, validate

    seen: dict = {}
    for run in runs:
        system = run_system(run, fmu_dir)
        key = (run.scenario, run.controller, run.variant)
        if key not in seen:
            seen[key] = read_model_descriptions(system, _backend())
        errors = [p for p in validate(system, seen[key], run.overrides) if p.severity == ERROR]
        if errors:
            varied = ", ".join(f"{k}={v!r}" for k, v in run.varied.items())
            raise SweepError(f"run {run.index}{f' ({varied})' if varied else ''}: "
                             f"{errors[0].message}")


def run_one(run: Run, fmu_dir: str) -> dict:
    """Execute one run; a row for the CSV. Never raises for a failed run."""
    from puma_cosim import master
    from puma_cosim.study import metrics

    row = {"index": run.index, **{f"param:{k}": v for k, v in run.varied.items()},
           "status": "", "message": "", "steps": 0, "wall_time_s": math.nan,
           "worker_pid": os.getpid()}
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
    from dask.distributed import Client, LocalCluster, as_completed

    if scheduler:
        client, cluster = Client(scheduler), None
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    try:
        futures = client.map(run_one, list(runs), fmu_dir=str(fmu_dir), pure=False)
        rows = []
        for future in as_completed(futures):
            try:
                row = future.result()
            except Exception as error:   # the worker died: record, go on
                run = runs[futures.index(future)]
                row = {"index": run.index, **{f"param:{k}": v for k, v in run.varied.items()},
                       "status": "exception", "message": f"{type(error).__name__}: {error}"}
            rows.append(row)
            if progress is not None:
                progress.update(row["status"] == "ok")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return sorted(rows, key=lambda r: r["index"])


def write_csv(rows: Iterable[dict], path: Path) -> Path:
    """One row per run; columns: index, param:*, status, message, steps, wall, metrics."""
    rows = list(rows)
    params = sorted({k for r in rows for k in r if k.startswith("param:")})
    columns = ["index", *params, "status", "message", "steps", "wall_time_s", *METRICS,
               "worker_pid"]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v)
                             for k, v in r.items()})
    return path


def error_figure(rows: Sequence[dict], path: Path, metric: str = "steady_state_max_error_m"
                 ) -> Path | None:
    """Histogram of ``metric`` [mm] over the successful runs (None if there is none)."""
    values = [r[metric] * 1e3 for r in rows
              if r.get("status") == "ok" and isinstance(r.get(metric), float)
              and math.isfinite(r[metric])]
    if not values:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(values, bins=min(30, max(5, len(values) // 3)), color="tab:blue", alpha=0.8)
    ax.set_xlabel(f"{metric.removesuffix('_m').replace('_', ' ')} [mm]")
    ax.set_ylabel("runs")
    failed = sum(r.get("status") != "ok" for r in rows)
    ax.set_title(f"{len(values)} runs ok, {failed} failed")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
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


def run_sweep(args, runs: list[Run], fmu_dir: Path, fixed: dict, name: str) -> int:
    """``puma-cosim sweep``: run ``runs`` (:func:`plan_sweep`, checked by
    :func:`check_runs`) of the system ``name``, write the outputs."""
    import json

    out = args.out or Path("results") / f"sweep-{name}"
    out.mkdir(parents=True, exist_ok=True)
    where = args.scheduler or f"a local cluster of {args.workers} worker processes"
    print(f"{len(runs)} runs of {name} on {where}", file=sys.stderr)
    started = time.perf_counter()
    rows = execute(runs, fmu_dir, workers=args.workers, scheduler=args.scheduler,
                   progress=ProgressBar(len(runs)))
    wall = time.perf_counter() - started
    csv_path = write_csv(rows, out / "sweep.csv")
    figure = error_figure(rows, out / "error_distribution.png")
    ok = [r for r in rows if r.get("status") == "ok"]
    errors = [r["steady_state_max_error_m"] for r in ok if "steady_state_max_error_m" in r]
    summary = {"scenario": name, "system": args.system, "controller": args.controller,
               "variant": args.variant or DEFAULT_VARIANT,
               "algorithm": args.algorithm, "step_s": args.step, "stop_s": args.stop,
               "grid": args.grid, "monte_carlo": args.monte_carlo, "uniform": args.uniform,
               "normal": args.normal, "seed": args.seed, "set": fixed, "runs": len(rows),
               "ok": len(ok), "failed": len(rows) - len(ok), "wall_time_s": wall,
               "workers": None if args.scheduler else args.workers,
               "scheduler": args.scheduler,
               "steady_state_max_error_m": ({"min": min(errors), "max": max(errors),
                                             "median": sorted(errors)[len(errors) // 2]}
                                            if errors else None)}
    (out / "sweep.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"{len(ok)}/{len(rows)} runs ok in {wall:.1f} s; {csv_path}"
          + (f", {figure}" if figure else ""))
    return 0 if len(ok) == len(rows) else 1
