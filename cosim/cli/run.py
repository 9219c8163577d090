"""``puma-cosim run``: one co-simulation of a built-in scenario or an SSP file."""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

from cosim.cli.common import (EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED, EXIT_TERMINATED,
                              Progress, StopOnSignal, UsageError, count, number, parse_set,
                              positive, variant_help)
from cosim.cli.locking import lock_out
from cosim.files import write_atomic

FIGURE_NAMES = ("path_3d.png", "task_error.png", "scaling_joint1.png", "scaling_joint2.png",
                "scaling_joint3.png", "voltages.png")  # cosim.study.plots.write_figures


def add_parser(sub) -> None:
    """The ``run`` sub-command."""
    from cosim.study.scenarios import CONTROLLERS, SCENARIOS, VARIANTS

    run = sub.add_parser(
        "run", help="run a scenario or an SSP file",
        description="Run a built-in scenario (" + ", ".join(SCENARIOS) + ") or any FMI 2.0 "
        "co-simulation system in an SSP 1.0 file, with a fixed communication step. "
        "Writes OUT/results.csv, OUT/summary.json and the figures.")
    run.add_argument("system", metavar="SCENARIO|FILE.ssp",
                     help="built-in scenario name or .ssp file")
    run.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"), default="jacobi",
                     help="exchange algorithm (default: jacobi)")
    run.add_argument("--order", help="Gauss-Seidel order: instance names, comma-separated "
                     "(default: derived from the connections, see docs/master.md)")
    run.add_argument("--step", type=positive, help="communication step h [s] "
                     "(default: the system's; 1e-4 for the scenarios)")
    run.add_argument("--stop", type=number, help="stop time [s] (default: the system's)")
    run.add_argument("--controller", choices=tuple(CONTROLLERS),
                     help="controller of a built-in scenario (default: fuzzy)")
    run.add_argument("--variant", choices=tuple(VARIANTS), help=variant_help())
    run.add_argument("--set", action="append", default=[], metavar="INST.VAR=VALUE",
                     help="start value or parameter, repeatable")
    run.add_argument("--out", type=Path, help="output folder (default: results/NAME)")
    run.add_argument("--output-interval", type=count, default=None, metavar="K",
                     help="record every K-th step (default: every 1 ms of simulated time)")
    run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    run.add_argument("--no-workspace-check", action="store_true",
                     help="run even if the reference leaves the plant's workspace")
    run.set_defaults(command=main)


def load_system(args: argparse.Namespace):
    """The system to run, its display name and the controller (None for a file)."""
    from cosim.building.builder import cached_fmus
    from cosim.master.ssp import SspError, read_ssp
    from cosim.study import scenarios

    if args.system in scenarios.SCENARIOS:
        controller = args.controller or "fuzzy"
        variant = scenarios.VARIANTS[args.variant or scenarios.DEFAULT_VARIANT]
        if variant.chatters and controller == "fuzzy":
            print(f"puma-cosim: warning: the parameter set '{variant.name}' drives the "
                  f"voltages into a limit cycle ({variant.chatters}); "
                  "see docs/reproduction.md", file=sys.stderr)
        spec = scenarios.scenario(args.system, controller, variant.name)
        return scenarios.system(spec, cached_fmus()), args.system, controller
    path = Path(args.system)
    if path.suffix.lower() not in (".ssp", ".ssd"):
        raise UsageError(f"unknown scenario '{args.system}' (built-in: "
                         f"{', '.join(scenarios.SCENARIOS)}) and not an .ssp file")
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    if args.controller or args.variant:
        raise UsageError("--controller and --variant apply to the built-in scenarios only")
    try:
        return read_ssp(path), path.stem, None
    except SspError as error:
        raise UsageError(str(error)) from error


def main(args: argparse.Namespace) -> int:
    """``puma-cosim run``: check, lock ``--out``, run, write results, summary and figures."""
    from cosim.errors import CosimError
    from cosim.master import Simulation
    from cosim.study import workspace

    system, name, controller = load_system(args)
    overrides = parse_set(args.set)
    suffix = "".join(f"-{word}" for word in (controller, args.variant)
                     if word not in (None, "fuzzy"))
    out = args.out or Path("results") / f"{name}{suffix}"
    order = [s.strip() for s in args.order.split(",")] if args.order else None
    try:
        sim = Simulation(system, step=args.step, stop=args.stop, algorithm=args.algorithm,
                         order=order, overrides=overrides)
    except CosimError as error:
        hint = {"no communication step": "; give one with --step H",
                "no stop time": "; give one with --stop T"}
        extra = next((h for start, h in hint.items() if str(error).startswith(start)), "")
        raise UsageError(f"{error}{extra}") from error
    if sim.n_steps == 0:
        raise UsageError(f"the run from {sim.start} s to {sim.stop} s is shorter than one "
                         f"step of {sim.step} s")
    if not args.no_workspace_check:
        violation = workspace.check_system(system, sim.model_descriptions, sim.overrides,
                                           sim.start, sim.stop, sim.step)
        if violation is not None:
            raise UsageError(f"{violation}; refused before the run "
                             "(--no-workspace-check runs it anyway)")
    with lock_out(out):
        clear_previous_results(out)
        return run_locked(args, sim, out, name, controller, overrides)


def clear_previous_results(out: Path) -> None:
    """Remove what an earlier run wrote into ``out``, so no stale file mixes with this run."""
    names = ["results.csv", "results.units.json", "summary.json", *FIGURE_NAMES]
    try:
        names += [str(f) for f in json.loads((out / "summary.json").read_text())
                  .get("figures", [])]
    except (OSError, ValueError, AttributeError, TypeError):
        pass
    for item in names:
        if "/" in item or item.startswith("."):
            continue
        for path in (out / item, out / (item + ".part")):
            path.unlink(missing_ok=True)


def run_locked(args, sim, out: Path, name: str, controller, overrides) -> int:
    """Run ``sim`` into ``out`` (locked): results, summary, figures, the closing line."""
    from cosim.master import RunStatus
    from cosim.master.recorders import (Recorder, RecordingError, StepEnvelope, interval_for,
                                        read_results)
    from cosim.study import metrics, plots
    from cosim.study.scenarios import DEFAULT_VARIANT, VARIANTS

    interval = args.output_interval or interval_for(sim.step)
    stop_on_signal = StopOnSignal(interval)
    tracking = metrics.TrackingMetrics()
    envelope = StepEnvelope([f"controller.v[{k}]" for k in (1, 2, 3)], interval)
    sim.observers += (Recorder(out / "results.csv", interval=interval), tracking, envelope,
                      Progress(sim.n_steps), stop_on_signal)
    variant = ((args.variant or DEFAULT_VARIANT) if controller in ("fuzzy", "fuzzy-fixed")
               else None)
    started = time.perf_counter()
    recording = None                  # a RecordingError: the disk is full, say
    with stop_on_signal:
        try:
            result = sim.run()
        except KeyboardInterrupt:     # a second signal: at once
            result = None
        except RecordingError as error:
            result, recording = None, error
        finally:
            try:
                sim.close()
            except RecordingError as error:
                recording = recording or error
        interrupted = recording is None and (result is None or result.status is RunStatus.STOPPED
                                             or stop_on_signal.signum is not None)
        wall = time.perf_counter() - started
        where = f"t = {sim.time!r} s after {sim.n} of {sim.n_steps} steps"
        summary = {
            "system": name, "controller": controller, "variant": variant,
            "variant_chatters": VARIANTS[variant].chatters if variant else None,
            "algorithm": sim.algorithm,
            "order": sim.order if sim.algorithm == "gauss-seidel" else None,
            "step_s": sim.step, "start_s": sim.start, "stop_s": sim.stop,
            "steps": sim.n, "time_reached_s": sim.time, "wall_time_s": wall,
            "real_time_factor": (sim.time - sim.start) / wall if wall > 0 else None,
            "status": ("recording failed" if recording else "interrupted" if interrupted
                       else str(result.status)),
            "message": (f"{recording}; the run stopped at {where}" if recording
                        else f"interrupted by {stop_on_signal.name} at {where}" if interrupted
                        else result.message),
            "ended_by": None if interrupted or recording else result.ended_by,
            "overrides": overrides, "results": "results.csv", "output_interval": interval,
            "metrics_from": "every communication step",
        }
        summary.update(tracking.result())
        path = out / "results.csv"
        data = read_results(path) if path.is_file() else None
        if data is None:
            summary["results"] = None
        elif len(data) > 1 and not args.no_figures and not recording:
            summary["figures"] = [p.name for p in plots.write_figures(data, out, name,
                                                                     envelope=envelope)]
        try:
            write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
        except OSError as error:
            if not recording:
                raise
            summary_lost = f"; no summary.json ({error.strerror or error})"
        else:
            summary_lost = ""

    if recording:
        print(f"puma-cosim: error: {recording}; the run stopped at {where}{summary_lost}",
              file=sys.stderr)
        return EXIT_RUN_FAILED

    if interrupted:
        print(f"interrupted by {stop_on_signal.name} at {where}; results so far in {out}",
              file=sys.stderr)
        return (EXIT_TERMINATED if stop_on_signal.signum == signal.SIGTERM
                else EXIT_INTERRUPTED)
    if not result.ok:
        print(f"run stopped at t = {result.time} s ({result.status}): {result.message}; "
              f"results so far in {out}", file=sys.stderr)
        return EXIT_RUN_FAILED
    line = f"{name}: {sim.n} steps of {sim.step} s in {wall:.2f} s wall"
    if result.status is RunStatus.ENDED:
        line += f"; {result.message}"
    if "rms_error_m" in summary:
        line += (f"; task-space error rms {summary['rms_error_m'] * 1e3:.3f} mm, "
                 f"steady state max {summary['steady_state_max_error_m'] * 1e3:.3f} mm")
    if summary.get("voltage_step_rms_V"):
        steps = ", ".join(f"{x:.3g}" for x in summary["voltage_step_rms_V"])
        line += f"\nvoltages: {summary['voltage_verdict']} (RMS change per step {steps} V)"
    print(f"{line}\nresults: {out / 'results.csv'}, {out / 'summary.json'}")
    return EXIT_OK
