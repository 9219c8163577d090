"""What every command shares: exit codes, one-line errors and warnings, argument types,
``--set``, output folders and the configuration they hold, the scenarios' FMUs, the
console log, the progress line, and signals: the orderly stop of a run, the one line of
an interrupt elsewhere."""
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
        raise folder_error(folder, error, option) from None
    return folder


def folder_error(folder, error: OSError, option: str = "--out") -> UsageError:
    """The one-line UsageError for an output folder that cannot be made or written."""
    from pathlib import Path

    why = ("is a file, not a folder" if Path(folder).is_file()
           else error.strerror or str(error))
    return UsageError(f"{option} {folder}: {why}")


def system_file(args):
    """``args.system`` as an SSP file (not a built-in scenario): its Path, checked; a
    one-line UsageError for an unknown name, a missing file or scenario-only options."""
    from pathlib import Path

    from puma_cosim.study.scenarios import SCENARIOS

    path = Path(args.system)
    if path.suffix.lower() == ".fmu":
        raise UsageError(f"{path} is a single FMU: {args.name} takes a system (a scenario or "
                         "an .ssp file); run an FMU alone in fmpy (fmpy.simulate_fmu, "
                         "docs/user-guide.md)")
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


def shown(value) -> str:
    """A configuration value for a message: ``none`` for None, else its repr."""
    return "none" if value is None else repr(value)


def refuse_other_configuration(out, config: dict, force: bool, file: str = "summary.json"
                               ) -> None:
    """UsageError if ``out/file`` records another configuration than ``config`` (unless
    ``force``); the fields an older file lacks are not compared."""
    import json
    from pathlib import Path

    try:
        previous = json.loads((Path(out) / file).read_text())
    except (OSError, ValueError):
        return
    if not isinstance(previous, dict) or force:
        return
    differ = [k for k in config if k in previous and previous[k] != config[k]]
    if differ:
        raise UsageError(f"--out {out} holds the results of another configuration ("
                         + ", ".join(f"{k}: {shown(previous[k])} instead of {shown(config[k])}"
                                     for k in differ)
                         + "); choose another --out, or --force to replace them")


BUILD_TIME = "about 30 s"   # the four FMUs (20-38 s measured on 2 shared cores)


def scenario_fmus():
    """The scenarios' FMUs (:func:`puma_cosim.building.builder.cached_fmus`), saying so on
    stderr first when they are to be built; a Ctrl-C while building says that too."""
    from puma_cosim.building.builder import cached_fmus, cached_fmus_folder, fmus_built

    folder = cached_fmus_folder()
    if not fmus_built(folder) and writable(folder.parent):
        print(f"puma-cosim: building the FMUs into {folder} (once for these sources, "
              f"{BUILD_TIME})", file=sys.stderr, flush=True)
    try:
        return cached_fmus()
    except KeyboardInterrupt as stop:
        raise interrupted(stop, "while building the FMUs; nothing was kept, the next run "
                          "builds them again") from None


def writable(folder) -> bool:
    """Whether ``folder`` exists (made if need be) and can be written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK)


def interrupted(stop: KeyboardInterrupt, doing: str) -> KeyboardInterrupt:
    """``stop`` (a Ctrl-C or a SIGTERM: :func:`signal_name`) again, saying what it
    interrupted (``doing``), for the line :func:`puma_cosim.cli.main.main` prints."""
    return KeyboardInterrupt(signal_name(stop), doing)


def signal_name(stop: KeyboardInterrupt) -> str:
    """The signal behind ``stop``: the name it carries (:func:`interrupt_on`), else
    ``SIGINT``."""
    return stop.args[0] if stop.args and str(stop.args[0]).startswith("SIG") else "SIGINT"


@contextlib.contextmanager
def interrupt_on(*signums: int):
    """Each of ``signums`` raises ``KeyboardInterrupt(<its name>)`` in the block, as a
    Ctrl-C normally does (and does again, with SIGINT among them, when this process
    started with it ignored); a run's :class:`StopOnSignal` stops orderly instead."""
    def handle(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, handle) for signum in signums}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def say_at_once(text: str) -> None:
    """``text`` as a line on stderr from a signal handler: straight to the file descriptor,
    so that it cannot collide with a write to ``sys.stderr`` that the signal interrupted
    (on a terminal, on a line of its own beside a progress bar)."""
    start = "\n" if sys.stderr.isatty() else ""
    try:
        os.write(sys.stderr.fileno(), f"{start}{text}\n".encode())
    except (OSError, ValueError):     # no usable stderr (a test's capture): say nothing
        pass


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
        if record.instance == "master" and record.category == "order":
            line = f"[INFO] {collapse_elements(record.getMessage())}"   # expected, not a fault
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


def collapse_elements(text: str) -> str:
    """Runs of connections of consecutive vector elements in ``text`` as one:
    ``c.v[1] -> p.v[1]; c.v[2] -> p.v[2]`` as ``c.v[1..2] -> p.v[1..2]``."""
    import re

    link = re.compile(r"(\S+)\[(\d+)\] -> (\S+)\[(\d+)\]")

    def collapse(run: re.Match) -> str:
        links = [link.fullmatch(part).groups() for part in run.group(0).split("; ")]
        first, last = links[0], links[-1]
        same = all((a, c) == (first[0], first[2]) and int(b) == int(d) == int(first[1]) + i
                   for i, (a, b, c, d) in enumerate(links))
        if not same:
            return run.group(0)
        return f"{first[0]}[{first[1]}..{last[1]}] -> {first[2]}[{first[3]}..{last[3]}]"

    return re.sub(r"\S+\[\d+\] -> \S+\[\d+\](?:; \S+\[\d+\] -> \S+\[\d+\])+", collapse,
                  text)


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


class Commands:
    """The parser's sub-commands, built in full for the command being run only
    (``wanted``; None: every one): the others get their name and help, which is all the
    top-level help lists, and neither their arguments nor what those import are made."""

    def __init__(self, sub, wanted: str | None = None):
        self.sub, self.wanted = sub, wanted

    def add(self, name: str, help: str, **kwargs) -> argparse.ArgumentParser | None:
        """The parser of the command ``name`` to fill in, or None if it is not wanted."""
        if self.wanted in (None, name):
            return self.sub.add_parser(name, help=help, **kwargs)
        self.sub.add_parser(name, help=help)
        return None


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
    0.1 s at most), a line every 5 s elsewhere (a log file, a batch job)."""

    interval = 2048
    """Steps between calls: the step observers' block (an observer's call hands them
    their rows first, about 0.3 ms each for the command's three; at 256 steps that was
    16 % of paper-a's stepping)."""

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


class StopOnSignal:
    """SIGINT/SIGTERM stop the run at the next recorded communication point, not mid-call.

    The handler asks the simulation to stop at the next multiple of the recorder's
    ``interval`` (``Simulation.request_stop``): the master stops there, between its
    calls of the compiled loop, so the FMUs are terminated and freed normally and the
    last row is the last step. A second signal asks it to stop at once: at the end of
    the current block of steps, never inside an FMU's call (an exception raised in the
    handler could land in the Python of an FMU's slave, which runs in this interpreter,
    and become fmi2Fatal); the signals then get their default action back, so a third
    ends the process at once (an FMU that hangs).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, sim, interval: int = 1):
        self.sim = sim
        self.interval = interval   # the recorder's rows: where the first signal stops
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
            say_at_once(f"{self.name}: stopping at the next recorded row and writing the "
                        "results so far (again: stop at once)")
            self.sim.request_stop(f"interrupted by {self.name}", every=self.interval)
            return
        say_at_once(f"{signal.Signals(signum).name} again: stopping at once (a third ends "
                    "the process)")
        self.sim.request_stop(f"interrupted by {self.name}")
        for each in self._previous:
            signal.signal(each, signal.SIG_DFL)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else "SIGINT"
