"""``puma-cosim run``: one co-simulation of a built-in scenario or an SSP file.

Outputs go to ``--out`` or to ``results/NAME[-...]`` (NAME: the scenario, or the SSP
file's name with its ``.ssp``), a folder named by what differs from the system's defaults
(controller, parameter set, algorithm, step, stop, and a short digest of ``--set``, a
Gauss-Seidel ``--order`` and the recording options), so two configurations never share a
default folder; a folder holding another configuration's results is refused unless
``--force`` (a rerun of the same configuration replaces its own results).
"""
from __future__ import annotations

import argparse
import gc
import hashlib
import json
import signal
import sys
import time
from pathlib import Path

from puma_cosim.cli import collector
from puma_cosim.cli.common import (EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED, EXIT_TERMINATED,
                                   ConsoleLog, Progress, StopOnSignal, UsageError, number,
                                   parse_set, positive, refuse_other_configuration,
                                   scenario_fmus, seconds, system_file, variant_help, warn)
from puma_cosim.cli.locking import lock_out
from puma_cosim.files import write_atomic

FIGURE_NAMES = ("path_3d.png", "task_error.png", "scaling_joint1.png", "scaling_joint2.png",
                "scaling_joint3.png", "voltages.png")  # puma_cosim.study.plots.write_figures


def add_parser(sub) -> None:
    """The ``run`` sub-command (``sub``: :class:`puma_cosim.cli.common.Commands`)."""
    run = sub.add("run", help="run a scenario or an SSP file")
    if run is None:
        return
    from puma_cosim.study.scenarios import CONTROLLERS, SCENARIOS, VARIANTS

    run.description = ("Run a built-in scenario (" + ", ".join(SCENARIOS) + ") or any "
                       "co-simulation system of FMI 2.0 and 3.0 FMUs in an SSP 1.0 or 2.0 "
                       "file, with a fixed "
                       "communication step. Writes OUT/results.csv, OUT/summary.json and the "
                       "figures.")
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
    run.add_argument("--out", type=Path, help="output folder (default: results/NAME, with "
                     "what differs from the defaults appended)")
    run.add_argument("--force", action="store_true",
                     help="replace the results of another configuration in --out")
    run.add_argument("--output-interval", type=positive, default=None, metavar="SECONDS",
                     help="record every SECONDS of simulated time, a whole multiple of the "
                     "step (default: 1 ms, or every step if the step is longer)")
    run.add_argument("--output-variables", nargs="+", metavar="INST.VAR",
                     help="outputs to record (default: every exchanged output)")
    run.add_argument("--output-file", default="results.csv", metavar="NAME",
                     help="name of the results file in OUT (default: results.csv)")
    run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    run.add_argument("--no-workspace-check", action="store_true",
                     help="run even if the reference leaves the plant's workspace")
    run.set_defaults(command=main)


def load_system(args: argparse.Namespace):
    """The system to run, its name (a scenario's, or the file's with its ``.ssp``), the
    controller (None for a file) and what the summary's ``system`` records (the name, or
    the file's absolute path)."""
    from puma_cosim.master.ssp import SspError, read_ssp
    from puma_cosim.study import scenarios

    if args.system in scenarios.SCENARIOS:
        controller = args.controller or "fuzzy"
        variant = scenarios.VARIANTS[args.variant or scenarios.DEFAULT_VARIANT]
        if variant.chatters and controller == "fuzzy":
            warn(f"the parameter set '{variant.name}' drives the voltages into a limit "
                 f"cycle ({variant.chatters}); see docs/reproduction.md")
        spec = scenarios.scenario(args.system, controller, variant.name, args.step,
                                  args.algorithm)
        fuzzy = controller != "pd"
        args.variant_basis = spec.variant_basis if fuzzy else None   # for the summary
        args.variant_values = variant.for_run(args.step, args.algorithm)[0] if fuzzy else None
        return scenarios.system(spec, scenario_fmus()), args.system, controller, args.system
    path = system_file(args)
    try:
        return read_ssp(path), path.name, None, str(path.resolve())
    except SspError as error:
        raise UsageError(str(error)) from error


def main(args: argparse.Namespace) -> int:
    """``puma-cosim run``: check, lock ``--out``, run, write results, summary and figures."""
    from puma_cosim.study import figure_process

    overrides = parse_set(args.set)
    if args.out:                      # usable (and not in use) before the FMUs are built
        lock_out(args.out).release()
    with figure_process.started(fork=not args.no_figures) as figures:  # imports matplotlib
        return run_system(args, overrides, figures)                    # meanwhile


def run_system(args, overrides: dict, figures) -> int:
    """:func:`main` after the arguments: the system, its checks, the run."""
    from puma_cosim.errors import CosimError
    from puma_cosim.master import Simulation
    from puma_cosim.study import workspace

    system, name, controller, origin = load_system(args)
    if args.order and args.algorithm != "gauss-seidel":
        warn("--order applies to --algorithm gauss-seidel; it is ignored under jacobi")
    if args.variant and controller == "pd":
        warn("--variant sets the fuzzy controllers' parameters; it is ignored with "
             "--controller pd")
    order = ([s.strip() for s in args.order.split(",")]
             if args.order and args.algorithm == "gauss-seidel" else None)
    console = ConsoleLog.current()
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
    recording = recording_options(args, sim)
    config = configuration(args, origin, controller, sim, overrides, recording)
    out = args.out or default_out(name, controller, args, sim, config)
    title = figure_title(name, controller, config)
    prepare_figures(figures, args, sim, recording, title)
    with lock_out(out):
        refuse_other_configuration(out, config, args.force)
        return run_locked(args, sim, out, name, controller, console, recording, config,
                          figures, title)


def prepare_figures(figures, args, sim, recording, title: str) -> None:
    """Tell the figure process (:mod:`puma_cosim.study.figure_process`, forked when the
    command began) the run's span and title, or end it if the run draws no figures (it
    records fewer than two rows, or none are asked for)."""
    if not args.no_figures and sim.n_steps >= recording["interval"]:
        figures.prepare((sim.start, sim.stop), title)
    else:
        figures.close()


def figure_title(name: str, controller, config: dict) -> str:
    """The figures' title: the system's name, the controller and the parameter set."""
    variant = config["variant"]
    return ", ".join(str(w) for w in (name, controller) if w) + (
        f" ({variant})" if variant else "")


def recording_options(args, sim) -> dict:
    """The recorder's interval [steps], variables and file, checked (UsageError)."""
    from puma_cosim.master import SimulationError, steps_between
    from puma_cosim.master.recorders import interval_for
    from puma_cosim.master.validate import EXCHANGE_TYPES

    if args.output_interval is None:
        interval = interval_for(sim.step)
        period = interval * sim.step
    else:
        try:
            interval = steps_between(0.0, args.output_interval, sim.step)
        except SimulationError:
            interval = 0
        if interval < 1:
            below = max(1, int(args.output_interval / sim.step))
            near = " or ".join(f"{k * sim.step:.12g}" for k in (below, below + 1))
            raise UsageError(f"--output-interval {args.output_interval!r} s is not a whole "
                             f"multiple of the step {sim.step!r} s (e.g. {near})")
        period = args.output_interval
    variables = args.output_variables
    if variables:
        outputs = {f"{name}.{v.name}" for name, md in sim.model_descriptions.items()
                   for v in md.modelVariables
                   if v.causality == "output" and v.type in EXCHANGE_TYPES}
        unknown = [v for v in variables if v not in outputs]
        if unknown:
            raise UsageError(f"--output-variables: {', '.join(unknown)} "
                             f"{'is not an' if len(unknown) == 1 else 'are not'} exchanged "
                             f"output{'' if len(unknown) == 1 else 's'} of the system")
    file = args.output_file
    if not file or "/" in file or file.startswith(".") or not file.endswith(".csv"):
        raise UsageError(f"--output-file '{file}': a file name ending in .csv, in --out")
    return {"interval": interval, "period": period, "variables": variables, "file": file}


def configuration(args, origin, controller, sim, overrides, recording) -> dict:
    """What the results depend on, as the summary records it: the fields that say which
    configuration a results folder holds."""
    from puma_cosim.study.scenarios import DEFAULT_VARIANT

    fuzzy = controller in ("fuzzy", "fuzzy-fixed")
    return {"system": origin, "controller": controller,
            "variant": (args.variant or DEFAULT_VARIANT) if fuzzy else None,
            "algorithm": sim.algorithm,
            "order": sim.order if sim.algorithm == "gauss-seidel" else None,
            "step_s": sim.step, "stop_s": sim.stop, "overrides": overrides,
            "output_interval_s": recording["period"],
            "output_variables": recording["variables"], "results": recording["file"]}


def default_out(name, controller, args, sim, config) -> Path:
    """``results/NAME`` plus what differs from the system's defaults (module docstring)."""
    de = sim.system.default_experiment
    variant = args.variant if config["variant"] else None     # ignored with pd
    words = [w for w in (controller, variant) if w not in (None, "fuzzy")]
    if sim.algorithm == "gauss-seidel":
        words.append("gs")
    if args.step is not None and sim.step != de.step:
        words.append(f"h{sim.step:g}")
    if args.stop is not None and sim.stop != de.stop:
        words.append(f"t{sim.stop:g}")
    rest = {k: config[k] for k in ("overrides", "order", "output_interval_s",
                                    "output_variables", "results")}
    order_given = args.order and sim.algorithm == "gauss-seidel"   # else ignored
    if args.set or order_given or args.output_interval or args.output_variables \
            or args.output_file != "results.csv":
        digest = hashlib.sha256(json.dumps(rest, sort_keys=True, default=str).encode())
        words.append(digest.hexdigest()[:6])
    return Path("results") / "-".join([name, *words])


def set_line(summary: dict) -> str:
    """The step-aware set's bounds and rate, for the closing line."""
    values = summary.get("variant_values") or {}
    bounds = [values.get(f"scale_max[{k}]") for k in (1, 2, 3)]
    text = "scale_max " + ", ".join(f"{b:g}" for b in bounds if b is not None)
    return text + (f"; rate {values['rate']:g} 1/s" if "rate" in values else "")


def clear_previous_results(out: Path) -> None:
    """Remove what an earlier run wrote into ``out``, so no stale file mixes with this run."""
    names = ["results.csv", "results.units.json", "summary.json", *FIGURE_NAMES]
    try:
        previous = json.loads((out / "summary.json").read_text())
        names += [str(f) for f in previous.get("figures", [])]
        if isinstance(previous.get("results"), str):
            names += [previous["results"], Path(previous["results"]).stem + ".units.json"]
    except (OSError, ValueError, AttributeError, TypeError):
        pass
    for item in names:
        if "/" in item or item.startswith("."):
            continue
        for path in (out / item, out / (item + ".part")):
            path.unlink(missing_ok=True)


def run_locked(args, sim, out: Path, name: str, controller, console: ConsoleLog,
               recording: dict, config: dict, figures, title: str) -> int:
    """Run ``sim`` into ``out`` (locked): initialize (a refusal of the start values is bad
    input, and nothing in ``out`` is touched), then results, summary, figures, the
    closing line; ``figures``: a :class:`puma_cosim.study.figure_process.FigureProcess`."""
    from puma_cosim.master import RunStatus
    from puma_cosim.master.recorders import Recorder, RecordingError, StepEnvelope, read_results
    from puma_cosim.study import metrics
    from puma_cosim.study.metrics import significant
    from puma_cosim.study.scenarios import VARIANTS

    interval = recording["interval"]
    stop_on_signal = StopOnSignal(sim, interval)
    tracking = metrics.TrackingMetrics()
    envelope = StepEnvelope([f"controller.v[{k}]" for k in (1, 2, 3)], interval)
    path = out / recording["file"]
    sim.observers += (Recorder(path, recording["variables"], interval=interval), tracking,
                      envelope, Progress(sim.n_steps, name, sim.stop))
    variant = config["variant"]
    started = time.perf_counter()
    failure = None                    # a RecordingError: the disk is full, say
    result = None
    with stop_on_signal:
        try:
            console.holding = True
            with collector.paused():  # the FMUs' imports; the loop's collections skip them
                first = sim.initialize()
            if not first.ok:          # nothing recorded, nothing in out touched: bad input
                raise UsageError(first.message)
            console.stop_holding()
            clear_previous_results(out)
            result = sim.step_to(sim.stop)
        except KeyboardInterrupt:     # Ctrl-C where StopOnSignal could not take the signals
            result = None
        except RecordingError as error:
            failure = error
        finally:
            gc.unfreeze()             # collectable again (an in-process caller's objects)
            console.stop_holding(show=result is not None or failure is not None)
            try:
                sim.close()
            except RecordingError as error:
                failure = failure or error
        interrupted = failure is None and (result is None or result.status is RunStatus.STOPPED
                                           or stop_on_signal.signum is not None)
        wall = time.perf_counter() - started
        where = f"t = {seconds(sim.time)} s after {sim.n} of {sim.n_steps} steps"
        summary = {
            **config,
            "variant_chatters": VARIANTS[variant].chatters if variant else None,
            "variant_basis": getattr(args, "variant_basis", None),
            "variant_values": getattr(args, "variant_values", None),
            "start_s": sim.start, "steps": sim.n, "time_reached_s": sim.time,
            "wall_time_s": wall,
            "real_time_factor": (sim.time - sim.start) / wall if wall > 0 else None,
            "status": ("recording failed" if failure else "interrupted" if interrupted
                       else str(result.status)),
            "message": (f"{failure}; the run stopped at {where}" if failure
                        else f"interrupted by {stop_on_signal.name} at {where}" if interrupted
                        else result.message),
            "ended_by": None if interrupted or failure else result.ended_by,
            "output_interval_steps": interval, "metrics_from": "every communication step",
        }
        summary.update(tracking.result())
        data = (read_results(path) if path.is_file() and not (args.no_figures or failure)
                else None)                    # read back for the figures only
        if not path.is_file():
            summary["results"] = None
        elif data is not None and len(data) > 1:
            summary["figures"] = [p.name for p in figures.draw(
                data, out, title, envelope.table())]
        try:
            write_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
        except OSError as error:
            if not failure:
                raise
            summary_lost = f"; no summary.json ({error.strerror or error})"
        else:
            summary_lost = ""

    if failure:
        print(f"puma-cosim: error: {failure}; the run stopped at {where}{summary_lost}",
              file=sys.stderr)
        return EXIT_RUN_FAILED
    if interrupted:
        print(f"interrupted by {stop_on_signal.name} at {where}; results so far in {out}",
              file=sys.stderr)
        return (EXIT_TERMINATED if stop_on_signal.signum == signal.SIGTERM
                else EXIT_INTERRUPTED)
    if not result.ok:
        print(f"run stopped at t = {seconds(result.time)} s ({result.status}): "
              f"{result.message}; results so far in {out}", file=sys.stderr)
        return EXIT_RUN_FAILED
    line = f"{name}: {sim.n} steps of {sim.step} s in {wall:.2f} s wall"
    if result.status is RunStatus.ENDED:
        line += f"; {result.message}"
    if "rms_error_m" in summary:
        line += (f"; task-space error rms {significant(summary['rms_error_m'] * 1e3)} mm, "
                 f"steady state max {significant(summary['steady_state_max_error_m'] * 1e3)}"
                 " mm")
    if summary.get("voltage_step_rms_V"):
        steps = ", ".join(f"{x:.3g}" for x in summary["voltage_step_rms_V"])
        line += f"\nvoltages: {summary['voltage_verdict']} (RMS change per step {steps} V)"
    if summary.get("variant_basis"):
        line += f"\nfuzzy set: {variant}, {summary['variant_basis']} ({set_line(summary)})"
    line += f"\nresults: {path}, {out / 'summary.json'}"
    if summary.get("figures"):
        line += "\nfigures: " + ", ".join(str(out / f) for f in summary["figures"])
    print(line)
    return EXIT_OK
