"""What every command shares: exit codes, one-line errors and warnings, argument types,
``--set``, the console log, the progress line and the orderly stop on a signal."""
from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import signal
import sys
import threading
import time

from puma_cosim.errors import CosimError
from puma_cosim.master import Observer

EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_TERMINATED = 143  # SIGTERM, after the same orderly stop as Ctrl-C


class UsageError(CosimError):
    """Bad input from the user: reported in one line, exit code 2."""


logger = logging.getLogger(__name__)


def warn(message: str) -> None:
    """A warning to the logger ``puma_cosim.cli.common`` (one line on stderr:
    :class:`ConsoleLog`)."""
    logger.warning("%s", message)


def writable_folder(folder, option: str = "--out"):
    """``folder``, created if need be and checked writable (a probe file), before a
    command computes anything for it; a one-line UsageError if it is not."""
    from pathlib import Path

    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".puma-cosim-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as error:
        raise UsageError(f"{option} {folder}: {error.strerror or error}") from None
    return folder


def system_file(args):
    """``args.system`` as an SSP file (not a built-in scenario): its Path, checked; a
    one-line UsageError for an unknown name, a missing file or scenario-only options."""
    from pathlib import Path

    from puma_cosim.study.scenarios import SCENARIOS

    path = Path(args.system)
    if path.suffix.lower() not in (".ssp", ".ssd"):
        raise UsageError(f"unknown scenario '{args.system}' (built-in: "
                         f"{', '.join(SCENARIOS)}) and not an .ssp file")
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    if args.controller or args.variant:
        raise UsageError("--controller and --variant apply to the built-in scenarios only")
    return path


def seconds(t: float) -> str:
    """A time [s] for a message: 12 significant digits (29.272, not 29.272000000000002)."""
    return f"{t:.12g}"


class ConsoleLog(logging.Handler):
    """The command line's handler of the ``puma_cosim`` logger: each message one line on
    stderr.

    The FMUs' and the master's messages (:func:`puma_cosim.master.fmi.log_message`) as
    ``[STATUS] instance: message``, of status INFO and worse, but the master's own report
    of a failed run (the CLI's closing line says it); any other message of level WARNING
    and worse as ``puma-cosim: warning: message``. While ``holding`` (initialization) the
    FMUs' and the master's lines are kept back: a refusal of the start values then becomes
    one line.
    """

    def __init__(self, stream=None):
        super().__init__(logging.INFO)
        self.stream = stream
        self.holding = False
        self.held: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        status = getattr(record, "status", None)
        if status is None:
            if record.levelno >= logging.WARNING:
                self._print(f"puma-cosim: {record.levelname.lower()}: {record.getMessage()}")
            return
        if status == "OK" or (record.instance == "master" and record.category == "master"):
            return
        line = f"[{status}] {record.getMessage()}"
        if self.holding:
            self.held.append(line)
        else:
            self._print(line)

    def stop_holding(self, show: bool = True) -> None:
        """Print the held lines (or drop them), and hold no more."""
        for line in self.held if show else ():
            self._print(line)
        self.held, self.holding = [], False

    def _print(self, line: str) -> None:
        print(line, file=self.stream or sys.stderr)

    @classmethod
    def current(cls) -> "ConsoleLog":
        """The handler :func:`console_log` installed (a new one, installed nowhere,
        outside it)."""
        return next((h for h in LIBRARY_LOG.handlers if isinstance(h, cls)), None) or cls()


LIBRARY_LOG = logging.getLogger("puma_cosim")


@contextlib.contextmanager
def console_log():
    """:class:`ConsoleLog` on the ``puma_cosim`` logger (its level INFO) while in the
    block; the logger as it was after it."""
    handler, level = ConsoleLog(), LIBRARY_LOG.level
    LIBRARY_LOG.addHandler(handler)
    LIBRARY_LOG.setLevel(logging.INFO)
    try:
        yield handler
    finally:
        LIBRARY_LOG.removeHandler(handler)
        LIBRARY_LOG.setLevel(level)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block), exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def number(text: str) -> float:
    """An argument type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return value


def positive(text: str) -> float:
    """An argument type: a finite number > 0."""
    value = number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be > 0")
    return value


def count(text: str) -> int:
    """An argument type: a whole number >= 1."""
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


def variant_help() -> str:
    """The ``--variant`` help: every parameter set, the chattering ones labelled."""
    from puma_cosim.study.scenarios import DEFAULT_VARIANT, VARIANTS

    return ("fuzzy parameter set of a built-in scenario: " + "; ".join(
        f"{v.label}{' (default)' if v.name == DEFAULT_VARIANT else ''}"
        for v in VARIANTS.values()) + " (docs/reproduction.md)")


class Progress(Observer):
    """Progress of a run that takes more than a second: a bar on a terminal (every
    0.1 s), a line every 5 s elsewhere (a log file, a batch job)."""

    interval = 256   # steps between calls

    def __init__(self, total_steps: int, label: str = "", stop: float | None = None,
                 stream=sys.stderr):
        self.total = max(total_steps, 1)
        self.label = f"{label}: " if label else ""
        self.stop = stop
        self.stream = stream
        self.tty = stream.isatty()
        self.started = time.perf_counter()
        self.next_draw = self.started + (1.0 if self.tty else 5.0)
        self.shown = False

    def observe(self, sim, n: int, t: float) -> None:
        now = time.perf_counter()
        if now < self.next_draw:
            return
        done, wall = n / self.total, now - self.started
        if self.tty:
            self.next_draw = now + 0.1
            self.shown = True
            bar = "#" * int(30 * done)
            self.stream.write(f"\r[{bar:<30}] {100 * done:5.1f}%  t = {t:.4f} s  "
                              f"{wall:.1f} s wall")
        else:
            self.next_draw = now + 5.0
            where = f"t = {seconds(t)} s" + (f" of {seconds(self.stop)} s"
                                             if self.stop is not None else "")
            self.stream.write(f"{self.label}{where} ({100 * done:.1f} %), {wall:.0f} s wall\n")
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")


class StopOnSignal(Observer):
    """SIGINT/SIGTERM stop the run at the next recorded communication point, not mid-call.

    The handler only notes the signal; as an observer (after the recorder, with its
    interval) this object then asks the simulation to stop
    (``Simulation.request_stop``), so the FMUs are terminated and freed normally and the
    last row is the last step. A second signal asks the simulation to stop at once: at
    the end of the current block of steps, where the master is back from the compiled
    loop, never inside an FMU's call (an exception raised in the handler could land in
    the Python of an FMU's slave, which runs in this interpreter, and become fmi2Fatal);
    the signals then get their default action back, so a third ends the process at once
    (an FMU that hangs).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, sim, interval: int = 1):
        self.sim = sim
        self.interval = interval   # called (and so stopping) with the recorder's rows
        self.signum: int | None = None
        self._previous: dict = {}

    def __enter__(self) -> "StopOnSignal":
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        if self.signum is None:
            self.signum = signum
            return
        self.sim.request_stop(f"interrupted by {self.name}")
        for each in self._previous:
            signal.signal(each, signal.SIG_DFL)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else "SIGINT"

    def observe(self, sim, n: int, t: float) -> None:
        if self.signum is not None:
            sim.request_stop(f"interrupted by {self.name}")
