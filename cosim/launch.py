"""The ``puma-cosim`` script: a run that will draw figures forks the process that draws
them (:func:`puma_cosim.study.figure_process.fork_early`) once numpy is imported, which
both need, and before the command line imports the master and the FMUs: the child
imports matplotlib and takes its blanks on the other core meanwhile (docs/performance.md).
Then the command line runs (:func:`puma_cosim.cli.console`). ``python -m puma_cosim.cli``
runs it without the early fork; its run forks later and draws the same figures."""
import os
import sys


def console() -> None:
    """The command line of ``sys.argv`` as a process (does not return)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # as puma_cosim.cli: before numpy
    from puma_cosim.study import figure_process

    if draws_figures(sys.argv[1:]):
        import numpy  # noqa: F401  (imported once, for both processes)

        figure_process.fork_early()
    try:
        from puma_cosim.cli import console as command_line

        command_line()
    finally:                          # a command that did not take it (bad input): ended
        figure_process.end_early()


def draws_figures(words: list[str]) -> bool:
    """Whether the command line ``words`` may draw figures: its command (the first word
    that is not an option) is ``run``, without ``--no-figures`` and without help. A run
    that then draws none (one recorded row, or ``--no-fig`` abbreviated) ends the
    process it forked."""
    command = next((w for w in words if not w.startswith("-")), None)
    return command == "run" and not {"--no-figures", "-h", "--help"} & set(words)
