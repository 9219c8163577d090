"""``puma-cosim``: build the FMUs, run and validate co-simulations, draw figures.

Exit codes: 0 success; 1 the run stopped early (an FMU refused a step, failed,
or produced NaN: the results so far are on disk); 2 bad input (arguments, a
missing or broken file, an invalid system, a reference outside the workspace, an
output folder in use by another run); 130 interrupted (Ctrl-C), 143 terminated
(SIGTERM), both after writing the results so far and a summary that says where the
run stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_TERMINATED = 143  # SIGTERM, after the same orderly stop as Ctrl-C

EPILOG = """\
examples:
  puma-cosim run paper-a                      scenario A, fuzzy controller, h = 1e-4 s
  puma-cosim run paper-b --controller pd      scenario B with the PD controller
  puma-cosim run paper-a --step 1e-3 --algorithm gauss-seidel --out results/a-gs
  puma-cosim run paper-a --set controller.rate=20 --set plant.substeps=2
  puma-cosim run paper-a --variant extended  beyond the paper: feed-forward, integral
  puma-cosim run paper-a --variant paper-literal   the paper's own parameter values
  puma-cosim build --out fmus                 the FMUs and paper-a.ssp, paper-b.ssp
  puma-cosim run fmus/paper-a.ssp             any FMI 2.0 co-simulation system (SSP 1.0)
  puma-cosim validate fmus/paper-b.ssp        report every problem of a system file
  puma-cosim design-pd                        PD gains, margins, stable gain against h
  puma-cosim design-fuzzy                     the calm and extended sets, derived
  puma-cosim compare --docs                   scenarios A and B, all controllers, report
  puma-cosim sweep paper-b --grid controller.rate=5,10,20 --workers 2

exit codes: 0 ok, 1 run stopped early (results kept), 2 bad input, 130 interrupted,
  143 terminated (SIGTERM); troubleshooting: docs/troubleshooting.md
"""


class UsageError(Exception):
    """Bad input from the user: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block), exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


# --------------------------------------------------------------------------- parsing
def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return value


def _positive(text: str) -> float:
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be > 0")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"'{text}' must be >= 1")
    return value


def parse_set(items: list[str]) -> dict[str, float | int | bool | str]:
    """``inst.var=value`` strings to start values (bool, int, float, else string)."""
    values: dict[str, float | int | bool | str] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or "." not in name or not text.strip() or not name.split(".", 1)[1]:
            raise UsageError(f"--set '{item}': expected instance.variable=value")
        text = text.strip()
        if text.lower() in ("true", "false"):
            value: float | int | bool | str = text.lower() == "true"
        else:
            try:
                value = int(text)
            except ValueError:
                try:
                    value = float(text)
                except ValueError:
                    value = text
        if isinstance(value, float) and not math.isfinite(value):
            raise UsageError(f"--set '{item}': the value must be finite")
        values[name.strip()] = value
    return values


def make_parser() -> argparse.ArgumentParser:
    from cosim.study.scenarios import CONTROLLERS, DEFAULT_VARIANT, SCENARIOS, VARIANTS

    parser = _Parser(
        prog="puma-cosim", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="FMI 2.0 co-simulation of task-space fuzzy control of a PUMA 560 arm.",
        epilog=EPILOG)
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    build = sub.add_parser("build", help="build the FMUs and the scenario SSP files")
    build.add_argument("--out", type=Path, default=Path("fmus"), help="folder (default: fmus)")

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
    run.add_argument("--step", type=_positive, help="communication step h [s] "
                     "(default: the system's; 1e-4 for the scenarios)")
    run.add_argument("--stop", type=_number, help="stop time [s] (default: the system's)")
    run.add_argument("--controller", choices=tuple(CONTROLLERS),
                     help="controller of a built-in scenario (default: fuzzy)")
    variant_help = ("fuzzy parameter set of a built-in scenario: " + "; ".join(
        f"{v.label}{' (default)' if v.name == DEFAULT_VARIANT else ''}"
        for v in VARIANTS.values()) + " (docs/reproduction.md)")
    run.add_argument("--variant", choices=tuple(VARIANTS), help=variant_help)
    run.add_argument("--set", action="append", default=[], metavar="INST.VAR=VALUE",
                     help="start value or parameter, repeatable")
    run.add_argument("--out", type=Path, help="output folder (default: results/NAME)")
    run.add_argument("--output-interval", type=_count, default=None, metavar="K",
                     help="record every K-th step (default: every 1 ms of simulated time)")
    run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    run.add_argument("--no-workspace-check", action="store_true",
                     help="run even if the reference leaves the plant's workspace")

    validate = sub.add_parser("validate", help="check an SSP file and report every problem")
    validate.add_argument("file", type=Path, metavar="FILE.ssp")

    design = sub.add_parser("design-pd", help="per-joint PD design: gains, margins, "
                            "largest stable gain against h, Bode and step figures")
    design.add_argument("--zeta", type=_positive, default=0.7,
                        help="damping of the dominant closed-loop pair (default 0.7)")
    design.add_argument("--step", type=_positive, default=1e-4,
                        help="communication step of the sampled-loop margins [s]")
    design.add_argument("--out", type=Path, default=Path("results/pd-design"))
    design.add_argument("--no-figures", action="store_true", help="skip the PNG figures")

    fuzzy = sub.add_parser("design-fuzzy", help="derive the calm and extended fuzzy sets "
                           "from the sampled joint loops' margins")
    fuzzy.add_argument("--out", type=Path, default=Path("results/fuzzy-design"))

    compare = sub.add_parser("compare", help="reproduce scenarios A and B: tables, figures, "
                             "convergence against the monolithic reference, study")
    compare.add_argument("--out", type=Path, default=Path("results/compare"))
    compare.add_argument("--quick", action="store_true",
                         help="short version: 0.2 s, fuzzy and pd only, no convergence/study")
    compare.add_argument("--stop", type=_positive, help="stop time [s]")
    compare.add_argument("--step", type=_positive, help="communication step [s] (default 1e-4)")
    compare.add_argument("--variants", help="comma-separated: fuzzy, fuzzy-extended, "
                         "fuzzy-paper, fuzzy-tuned, fuzzy-fixed, pd")
    compare.add_argument("--docs", action="store_true",
                         help="also rewrite docs/reproduction.md's tables and its figures")

    figures = sub.add_parser("fuzzy-figures",
                             help="membership functions and rule surface (paper Figs. 4, 5)")
    figures.add_argument("--out", type=Path, default=Path("results/fuzzy"))

    sweep = sub.add_parser(
        "sweep", help="grid or Monte Carlo sweep of a scenario on Dask",
        description="Run a scenario many times with parameters varied (docs/user-guide.md, "
        "'Sweeps'); one CSV row per run, a figure of the error distribution.")
    sweep.add_argument("system", metavar="SCENARIO", help="built-in scenario name")
    sweep.add_argument("--controller", choices=tuple(CONTROLLERS), default="fuzzy")
    sweep.add_argument("--variant", choices=tuple(VARIANTS), help=variant_help)
    sweep.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"), default="jacobi")
    sweep.add_argument("--step", type=_positive, help="communication step h [s]")
    sweep.add_argument("--stop", type=_positive, help="stop time [s]")
    sweep.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                       help="values of inst.var (or step, stop); grids multiply; repeatable")
    sweep.add_argument("--monte-carlo", type=_count, default=0, metavar="N",
                       help="N random draws of the --uniform/--normal parameters")
    sweep.add_argument("--uniform", action="append", default=[], metavar="NAME=LO,HI")
    sweep.add_argument("--normal", action="append", default=[], metavar="NAME=MEAN,SD")
    sweep.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    sweep.add_argument("--set", action="append", default=[], metavar="INST.VAR=VALUE",
                       help="start value for every run, repeatable")
    sweep.add_argument("--workers", type=_count, default=min(4, os.cpu_count() or 1),
                       help="worker processes of the local Dask cluster")
    sweep.add_argument("--scheduler", metavar="ADDRESS",
                       help="use this Dask scheduler (e.g. tcp://host:8786), no local cluster")
    sweep.add_argument("--out", type=Path, help="output folder (default: results/sweep-NAME)")
    return parser


# --------------------------------------------------------------------------- commands
def _load_system(args):
    """The system to run, its display name and the controller (None for a file)."""
    from cosim.building import builder as build
    from cosim.study import scenarios
    from cosim.master import ssp

    if args.system in scenarios.SCENARIOS:
        controller = args.controller or "fuzzy"
        variant = scenarios.VARIANTS[args.variant or scenarios.DEFAULT_VARIANT]
        if variant.chatters and controller == "fuzzy":
            print(f"puma-cosim: warning: the parameter set '{variant.name}' drives the "
                  f"voltages into a limit cycle ({variant.chatters}); "
                  "see docs/reproduction.md", file=sys.stderr)
        spec = scenarios.scenario(args.system, controller, variant.name)
        return scenarios.system(spec, build.cached_fmus()), args.system, controller
    path = Path(args.system)
    if path.suffix.lower() not in (".ssp", ".ssd"):
        raise UsageError(f"unknown scenario '{args.system}' (built-in: "
                         f"{', '.join(scenarios.SCENARIOS)}) and not an .ssp file")
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    if args.controller or args.variant:
        raise UsageError("--controller and --variant apply to the built-in scenarios only")
    try:
        return ssp.read_ssp(path), path.stem, None
    except ssp.SspError as error:
        raise UsageError(str(error)) from error


class Progress:
    """An observer that draws a progress bar on a terminal once a run exceeds 1 s."""

    interval = 256   # steps between calls (cosim.master: hooks with an interval)

    def __init__(self, total_steps: int, stream=sys.stderr):
        self.total = max(total_steps, 1)
        self.stream = stream
        self.started = time.perf_counter()
        self.next_draw = self.started + 1.0
        self.shown = False

    def __call__(self, sim, n: int, t: float) -> None:
        if not self.stream.isatty():
            return
        now = time.perf_counter()
        if now >= self.next_draw:
            self.next_draw = now + 0.1
            self.shown = True
            done = n / self.total
            bar = "#" * int(30 * done)
            self.stream.write(f"\r[{bar:<30}] {100 * done:5.1f}%  t = {t:.4f} s  "
                              f"{now - self.started:.1f} s wall")
            self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")


def _write_json(path: Path, data: dict) -> None:
    """Write ``data`` atomically: a crash never leaves a half-written file.

    The text goes to ``NAME.part`` and replaces ``NAME`` in one rename; if writing
    fails, the ``.part`` file is removed and the previous ``NAME`` is left untouched.
    """
    tmp = path.with_name(path.name + ".part")
    try:
        tmp.write_text(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def cmd_run(args) -> int:
    from cosim import master
    from cosim.master import ssp
    from cosim.study import workspace
    from cosim.cli.locking import LockError, OutLock

    system, name, controller = _load_system(args)
    overrides = parse_set(args.set)
    suffix = "".join(f"-{word}" for word in (controller, args.variant)
                     if word not in (None, "fuzzy"))
    out = args.out or Path("results") / f"{name}{suffix}"
    order = [s.strip() for s in args.order.split(",")] if args.order else None
    try:
        sim = master.Simulation(system, step=args.step, stop=args.stop,
                                algorithm=args.algorithm, order=order, overrides=overrides)
    except (master.SimulationError, ssp.SspError) as error:
        raise UsageError(str(error)) from error
    if sim.n_steps == 0:
        raise UsageError(f"the run from {sim.start} s to {sim.stop} s is shorter than one "
                         f"step of {sim.step} s")
    if not getattr(args, "no_workspace_check", False):
        violation = workspace.check_system(system, sim.model_descriptions, sim.overrides,
                                           sim.start, sim.stop, sim.step)
        if violation is not None:
            raise UsageError(f"{violation}; refused before the run "
                             "(--no-workspace-check runs it anyway)")
    try:
        lock = OutLock(out).acquire()
    except LockError as error:
        raise UsageError(str(error)) from None
    except OSError as error:
        raise UsageError(f"--out {out}: {error.strerror or error}") from None
    with lock:
        _clear_previous_results(out)
        return _run_locked(args, sim, out, name, controller, overrides)


_FIGURE_NAMES = ("path_3d.png", "task_error.png", "scaling_joint1.png", "scaling_joint2.png",
                 "scaling_joint3.png", "voltages.png")  # cosim.study.plots.write_figures


def _clear_previous_results(out: Path) -> None:
    """Remove what an earlier run wrote into ``out``, so no stale file mixes with this run."""
    previous = out / "summary.json"
    names = ["results.csv", "results.units.json", "summary.json", *_FIGURE_NAMES]
    try:
        names += [str(f) for f in json.loads(previous.read_text()).get("figures", [])]
    except (OSError, ValueError, AttributeError, TypeError):
        pass
    for item in names:
        if "/" in item or item.startswith("."):
            continue
        for path in (out / item, out / (item + ".part")):
            try:
                path.unlink()
            except FileNotFoundError:
                pass


class _StopRequest:
    """SIGINT/SIGTERM stop the run at the next recorded communication point, not mid-call.

    The handler only notes the signal; as an observer (after the recorder, with its
    interval) this object then raises KeyboardInterrupt from the master's own code, so
    the FMUs are terminated and freed normally and the last row is the last step. A
    second signal interrupts at once.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, interval: int = 1):
        self.interval = interval   # called (and so stopping) with the recorder's rows
        self.signum: int | None = None
        self._previous: dict = {}

    def __enter__(self) -> "_StopRequest":
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else "SIGINT"

    def __call__(self, sim, n: int, t: float) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt


def _run_locked(args, sim, out: Path, name: str, controller, overrides) -> int:
    from cosim.study import metrics, plots
    from cosim.master import recorders as recorder
    from cosim.study.scenarios import DEFAULT_VARIANT, VARIANTS

    interval = args.output_interval or max(1, round(1e-3 / sim.step))
    stop_request = _StopRequest(interval)
    tracking = metrics.TrackingMetrics()
    envelope = recorder.StepEnvelope([f"controller.v[{k}]" for k in (1, 2, 3)], interval)
    sim.observers += (recorder.Recorder(out / "results.csv", interval=interval),
                      tracking, envelope, Progress(sim.n_steps), stop_request)
    variant = ((args.variant or DEFAULT_VARIANT) if controller in ("fuzzy", "fuzzy-fixed")
               else None)
    started = time.perf_counter()
    interrupted = False
    with stop_request:
        try:
            result = sim.run()
        except KeyboardInterrupt:
            interrupted = True
            result = None
        finally:
            sim.close()
        interrupted = interrupted or stop_request.signum is not None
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
            "status": "interrupted" if interrupted else str(result.status),
            "message": (f"interrupted by {stop_request.name} at {where}" if interrupted
                        else result.message),
            "overrides": overrides, "results": "results.csv", "output_interval": interval,
            "metrics_from": "every communication step",
        }
        summary.update(tracking.result())
        path = out / "results.csv"
        data = recorder.read_results(path) if path.is_file() else None
        if data is None:
            summary["results"] = None
        elif len(data) > 1 and not args.no_figures:
            summary["figures"] = [p.name for p in plots.write_figures(data, out, name,
                                                                     envelope=envelope)]
        _write_json(out / "summary.json", summary)

    if interrupted:
        print(f"interrupted by {stop_request.name} at {where}; results so far in {out}",
              file=sys.stderr)
        return EXIT_INTERRUPTED if stop_request.signum != signal.SIGTERM else EXIT_TERMINATED
    if not result.ok:
        print(f"run stopped at t = {result.time} s ({result.status}): {result.message}; "
              f"results so far in {out}", file=sys.stderr)
        return EXIT_RUN_FAILED
    line = f"{name}: {sim.n} steps of {sim.step} s in {wall:.2f} s wall"
    if "rms_error_m" in summary:
        line += (f"; task-space error rms {summary['rms_error_m'] * 1e3:.3f} mm, "
                 f"steady state max {summary['steady_state_max_error_m'] * 1e3:.3f} mm")
    if summary.get("voltage_step_rms_V"):
        steps = ", ".join(f"{x:.3g}" for x in summary["voltage_step_rms_V"])
        line += f"\nvoltages: {summary['voltage_verdict']} (RMS change per step {steps} V)"
    print(f"{line}\nresults: {out / 'results.csv'}, {out / 'summary.json'}")
    return EXIT_OK


def cmd_build(args) -> int:
    from cosim.building import builder as build
    from cosim.study import scenarios
    from cosim.master import ssp

    fmus = build.build_all(args.out)
    for path in fmus.values():
        print(path)
    for name in scenarios.SCENARIOS:
        system = scenarios.system(scenarios.scenario(name), args.out)
        print(ssp.write_ssp(system, args.out / f"{name}.ssp"))
    return EXIT_OK


def cmd_validate(args) -> int:
    from cosim.master import ssp, validate

    if not args.file.is_file():
        raise UsageError(f"{args.file}: no such file")
    try:
        system = ssp.read_ssp(args.file)
    except ssp.SspError as error:
        raise UsageError(str(error)) from error
    try:
        problems = validate.validate(system)
    except ssp.SspError as error:
        raise UsageError(str(error)) from error
    for problem in problems:
        print(problem)
    errors = sum(p.severity == validate.ERROR for p in problems)
    print(f"{args.file}: {errors} error(s), {len(problems) - errors} warning(s)")
    return EXIT_USAGE if errors else EXIT_OK


def cmd_sweep(args) -> int:
    from cosim.building import builder as build
    from cosim.study import scenarios
    from cosim.study.sweep import SweepError, run_sweep

    if args.system not in scenarios.SCENARIOS:
        raise UsageError(f"unknown scenario '{args.system}' (built-in: "
                         f"{', '.join(scenarios.SCENARIOS)})")
    from cosim.cli.locking import LockError, OutLock

    out = args.out or Path("results") / f"sweep-{args.system}"  # as run_sweep's default
    try:
        lock = OutLock(out).acquire()  # one sweep per folder, like run
    except LockError as error:
        raise UsageError(str(error)) from None
    except OSError as error:
        raise UsageError(f"--out {out}: {error.strerror or error}") from None
    try:
        with lock:
            return run_sweep(args, build.cached_fmus(), parse_set(args.set))
    except SweepError as error:
        raise UsageError(str(error)) from error


def cmd_fuzzy_figures(args) -> int:
    from cosim.study.fuzzy_figures import write_fuzzy_figures

    for path in write_fuzzy_figures(args.out):
        print(path)
    return EXIT_OK


def cmd_design_pd(args) -> int:
    from cosim.study import pd_design

    text, _ = pd_design.run(args.out, zeta=args.zeta, h=args.step,
                            figures=not args.no_figures)
    print(text)
    print(f"written: {args.out}")
    return EXIT_OK


def cmd_design_fuzzy(args) -> int:
    from cosim.study import fuzzy_design

    design = fuzzy_design.design()
    text = fuzzy_design.report(design)
    print(text)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "report.md").write_text(text + "\n")
        (args.out / "design.json").write_text(json.dumps(
            {**design.rounded(), "exact": {"A2_ratio": design.ratio,
                                           "scale_max": design.scale_max, "Ki": design.Ki,
                                           "threshold": design.thresholds}}, indent=2) + "\n")
    except OSError as error:
        raise UsageError(f"--out {args.out}: {error.strerror or error}") from None
    print(f"written: {args.out}")
    return EXIT_OK


def cmd_compare(args) -> int:
    from cosim.study import compare

    variants = tuple(v.strip() for v in args.variants.split(",")) if args.variants else None
    if args.docs and args.quick:
        raise UsageError("--docs needs the full comparison, not --quick")
    try:
        result = compare.compare(args.out, quick=args.quick, stop=args.stop, step=args.step,
                                 variants=variants, docs=args.docs,
                                 log=lambda m: print(m, file=sys.stderr))
    except KeyError as error:
        raise UsageError(str(error.args[0])) from error
    for key in ("scenario-a", "scenario-b"):
        print(f"Scenario {key[-1].upper()}\n\n{result['tables'][key]}\n")
    print(f"written: {args.out}/tables.md, {args.out}/compare.json")
    return EXIT_OK


COMMANDS = {"run": cmd_run, "build": cmd_build, "validate": cmd_validate,
            "fuzzy-figures": cmd_fuzzy_figures, "design-pd": cmd_design_pd,
            "design-fuzzy": cmd_design_fuzzy,
            "compare": cmd_compare, "sweep": cmd_sweep}


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except UsageError as error:
        if args.debug:
            raise
        print(f"puma-cosim: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
