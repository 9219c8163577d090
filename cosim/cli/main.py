"""``puma-cosim``: build the FMUs, run and validate co-simulations, study the paper.

Exit codes: 0 success; 1 the run stopped early (an FMU refused a step, failed,
or produced NaN: the results so far are on disk); 2 bad input (arguments, a
missing or broken file, an invalid system, a reference outside the workspace, an
output folder in use by another run); 130 interrupted (Ctrl-C), 143 terminated
(SIGTERM), both after writing the results so far and a summary that says where the
run stopped.

One module per command group: ``run``, ``files`` (build, validate), ``study``
(design-pd, design-fuzzy, compare, fuzzy-figures, sweep); ``common`` holds what they
share.
"""
from __future__ import annotations

import argparse
import gc
import signal
import sys

from puma_cosim.errors import CosimError, one_line
from puma_cosim.cli import ending, files, run, study
from puma_cosim.cli.common import (EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE, Commands,
                                   Parser, console_log, interrupt_on, signal_name)

EPILOG = """\
examples:
  puma-cosim run paper-a                      scenario A, fuzzy controller, h = 1e-4 s
  puma-cosim run paper-b --controller pd      scenario B with the PD controller
  puma-cosim run paper-a --step 1e-3 --algorithm gauss-seidel --out results/a-gs
  puma-cosim run paper-a --set controller.rate=20 --set plant.substeps=2
  puma-cosim run paper-a --variant extended  beyond the paper: feed-forward, integral
  puma-cosim run paper-a --variant paper-literal   the paper's own parameter values
  puma-cosim build --out fmus                 the FMUs and paper-a.ssp, paper-b.ssp
  puma-cosim run fmus/paper-a.ssp             any system of FMI 2.0 and 3.0 FMUs (SSP 1.0, 2.0)
  puma-cosim validate fmus/paper-b.ssp        report every problem of a system file
  puma-cosim design-pd                        PD gains, margins, stable gain against h
  puma-cosim design-fuzzy                     the calm and extended sets, derived
  puma-cosim compare --docs                   scenarios A and B, all controllers, report
  puma-cosim sweep paper-b --grid controller.rate=5,10,20 --workers 2

exit codes: 0 ok, 1 run stopped early (results kept), 2 bad input, 130 interrupted,
  143 terminated (SIGTERM); troubleshooting: docs/troubleshooting.md
"""


class Version(argparse.Action):
    """``--version``: the installed version, looked up only when asked for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help=None):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        import puma_cosim

        print(f"{parser.prog} {puma_cosim.__version__}")
        parser.exit()


def make_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of every command, built in full for ``command`` only if given
    (the others have their name and help: :class:`puma_cosim.cli.common.Commands`)."""
    parser = Parser(
        prog="puma-cosim", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="FMI 2.0 and 3.0 co-simulation of task-space fuzzy control of a PUMA 560 "
                    "arm.",
        epilog=EPILOG)
    parser.add_argument("--version", action=Version, help="show the version and exit")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="name", required=True, metavar="COMMAND")
    commands = Commands(sub, command)
    files.add_parsers(commands)
    run.add_parser(commands)
    study.add_parsers(commands)
    for command in sub.choices.values():     # --debug before or after the command
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                             help="show tracebacks of errors")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv``); the exit code."""
    words = sys.argv[1:] if argv is None else argv
    args = make_parser(next((w for w in words if not w.startswith("-")), None)).parse_args(argv)
    try:
        with console_log(), interrupt_on(signal.SIGTERM):   # messages one line each;
            return args.command(args)                       # SIGTERM as Ctrl-C
    except (CosimError, OSError) as error:    # bad input, a file that cannot be read or written
        if args.debug:
            raise
        text = (f"{error.filename}: {error.strerror}" if isinstance(error, OSError)
                and error.filename and error.strerror else one_line(str(error)))
        print(f"puma-cosim: error: {text}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as stop:         # outside a run's orderly stop
        name = signal_name(stop)
        doing = f" {stop.args[1]}" if len(stop.args) > 1 else ""
        print(f"puma-cosim: interrupted by {name}{doing}", file=sys.stderr)
        return EXIT_TERMINATED if name == "SIGTERM" else EXIT_INTERRUPTED


def console() -> None:
    """The command line as a process (the ``puma-cosim`` script): :func:`main`, then exit
    with its code (:mod:`puma_cosim.cli.ending`: once Python's exit handlers have run,
    without the C ones of the FMU libraries still loaded). The interpreter's objects are
    frozen out of the garbage collector first: its collections in the exit handlers
    would traverse them all."""
    code = main()
    gc.freeze()
    ending.end(code)


if __name__ == "__main__":
    console()
