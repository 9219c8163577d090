"""``puma-cosim``: build the FMUs, run and validate co-simulations, draw figures.

Exit codes: 0 success; 1 the run stopped early (an FMU refused a step, failed,
or produced NaN: the results so far are on disk); 2 bad input (arguments, a
missing or broken file, an invalid system); 130 interrupted (Ctrl-C), after
writing the results so far and a summary that says where the run stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

EPILOG = """\
examples:
  puma-cosim run paper-a                      scenario A, fuzzy controller, h = 1e-4 s
  puma-cosim run paper-b --controller pd      scenario B with the PD controller
  puma-cosim run paper-a --step 1e-3 --algorithm gauss-seidel --out results/a-gs
  puma-cosim run paper-a --set controller.rate=20 --set plant.substeps=2
  puma-cosim build --out fmus                 the FMUs and paper-a.ssp, paper-b.ssp
  puma-cosim run fmus/paper-a.ssp             any FMI 2.0 co-simulation system (SSP 1.0)
  puma-cosim validate fmus/paper-b.ssp        report every problem of a system file

exit codes: 0 ok, 1 run stopped early (results kept), 2 bad input, 130 interrupted
"""


class UsageError(Exception):
    """Bad input from the user: reported in one line, exit code 2."""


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
    from .scenarios import CONTROLLERS, SCENARIOS

    parser = argparse.ArgumentParser(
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
    run.add_argument("--set", action="append", default=[], metavar="INST.VAR=VALUE",
                     help="start value or parameter, repeatable")
    run.add_argument("--out", type=Path, help="output folder (default: results/NAME)")
    run.add_argument("--output-interval", type=_count, default=None, metavar="K",
                     help="record every K-th step (default: every 1 ms of simulated time)")
    run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")

    validate = sub.add_parser("validate", help="check an SSP file and report every problem")
    validate.add_argument("file", type=Path, metavar="FILE.ssp")

    figures = sub.add_parser("fuzzy-figures",
                             help="membership functions and rule surface (paper Figs. 4, 5)")
    figures.add_argument("--out", type=Path, default=Path("results/fuzzy"))
    return parser


# --------------------------------------------------------------------------- commands
def _load_system(args):
    """The system to run, its display name and the controller (None for a file)."""
    from . import build, scenarios, ssp

    if args.system in scenarios.SCENARIOS:
        controller = args.controller or "fuzzy"
        spec = scenarios.scenario(args.system, controller)
        return scenarios.system(spec, build.cached_fmus()), args.system, controller
    path = Path(args.system)
    if path.suffix.lower() not in (".ssp", ".ssd"):
        raise UsageError(f"unknown scenario '{args.system}' (built-in: "
                         f"{', '.join(scenarios.SCENARIOS)}) and not an .ssp file")
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    if args.controller:
        raise UsageError("--controller applies to the built-in scenarios only")
    try:
        return ssp.read_ssp(path), path.stem, None
    except ssp.SspError as error:
        raise UsageError(str(error)) from error


class Progress:
    """An observer that draws a progress bar on a terminal once a run exceeds 1 s."""

    def __init__(self, total_steps: int, stream=sys.stderr):
        self.total = max(total_steps, 1)
        self.stream = stream
        self.started = time.perf_counter()
        self.next_draw = self.started + 1.0
        self.shown = False

    def __call__(self, sim, n: int, t: float) -> None:
        if n % 256 or not self.stream.isatty():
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
    """Write ``data`` atomically: a crash never leaves a half-written file."""
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def cmd_run(args) -> int:
    from . import master, metrics, plots, recorder

    system, name, controller = _load_system(args)
    overrides = parse_set(args.set)
    out = args.out or Path("results") / (name if controller in (None, "fuzzy")
                                         else f"{name}-{controller}")
    out.mkdir(parents=True, exist_ok=True)
    order = [s.strip() for s in args.order.split(",")] if args.order else None
    try:
        sim = master.Simulation(system, step=args.step, stop=args.stop,
                                algorithm=args.algorithm, order=order, overrides=overrides)
    except master.SimulationError as error:
        raise UsageError(str(error)) from error
    if sim.n_steps == 0:
        raise UsageError(f"the run from {sim.start} s to {sim.stop} s is shorter than one "
                         f"step of {sim.step} s")
    interval = args.output_interval or max(1, round(1e-3 / sim.step))
    sim.observers += (recorder.Recorder(out / "results.csv", interval=interval),
                      Progress(sim.n_steps))
    started = time.perf_counter()
    interrupted = False
    try:
        result = sim.run()
    except KeyboardInterrupt:
        interrupted = True
        result = None
    finally:
        sim.close()
    wall = time.perf_counter() - started

    summary = {
        "system": name, "controller": controller, "algorithm": sim.algorithm,
        "order": sim.order if sim.algorithm == "gauss-seidel" else None,
        "step_s": sim.step, "start_s": sim.start, "stop_s": sim.stop,
        "steps": sim.n, "time_reached_s": sim.time, "wall_time_s": wall,
        "real_time_factor": (sim.time - sim.start) / wall if wall > 0 else None,
        "status": "interrupted" if interrupted else str(result.status),
        "message": (f"interrupted at t = {sim.time} s" if interrupted else result.message),
        "overrides": overrides, "results": "results.csv",
    }
    data = recorder.read_results(out / "results.csv")
    if len(data) > 1:
        summary.update(metrics.tracking_metrics(data))
        if not args.no_figures:
            summary["figures"] = [p.name for p in plots.write_figures(data, out, name)]
    _write_json(out / "summary.json", summary)

    if interrupted:
        print(f"interrupted at t = {sim.time} s; results so far in {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not result.ok:
        print(f"run stopped at t = {result.time} s ({result.status}): {result.message}; "
              f"results so far in {out}", file=sys.stderr)
        return EXIT_RUN_FAILED
    line = f"{name}: {sim.n} steps of {sim.step} s in {wall:.2f} s wall"
    if "rms_error_m" in summary:
        line += (f"; task-space error rms {summary['rms_error_m'] * 1e3:.3f} mm, "
                 f"steady state max {summary['steady_state_max_error_m'] * 1e3:.3f} mm")
    print(f"{line}\nresults: {out / 'results.csv'}, {out / 'summary.json'}")
    return EXIT_OK


def cmd_build(args) -> int:
    from . import build, scenarios, ssp

    fmus = build.build_all(args.out)
    for path in fmus.values():
        print(path)
    for name in scenarios.SCENARIOS:
        system = scenarios.system(scenarios.scenario(name), args.out)
        print(ssp.write_ssp(system, args.out / f"{name}.ssp"))
    return EXIT_OK


def cmd_validate(args) -> int:
    from . import ssp, validate

    if not args.file.is_file():
        raise UsageError(f"{args.file}: no such file")
    try:
        system = ssp.read_ssp(args.file)
    except ssp.SspError as error:
        raise UsageError(str(error)) from error
    problems = validate.validate(system)
    for problem in problems:
        print(problem)
    errors = sum(p.severity == validate.ERROR for p in problems)
    print(f"{args.file}: {errors} error(s), {len(problems) - errors} warning(s)")
    return EXIT_USAGE if errors else EXIT_OK


def cmd_fuzzy_figures(args) -> int:
    from .fuzzy_figures import write_fuzzy_figures

    for path in write_fuzzy_figures(args.out):
        print(path)
    return EXIT_OK


COMMANDS = {"run": cmd_run, "build": cmd_build, "validate": cmd_validate,
            "fuzzy-figures": cmd_fuzzy_figures}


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
