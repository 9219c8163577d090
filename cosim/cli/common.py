"""What every command shares: exit codes, one-line errors, argument types, ``--set``,
the progress line and the orderly stop on a signal."""
from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time

from cosim.errors import CosimError
from cosim.master import Observer

EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
EXIT_TERMINATED = 143  # SIGTERM, after the same orderly stop as Ctrl-C


class UsageError(CosimError):
    """Bad input from the user: reported in one line, exit code 2."""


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
    from cosim.study.scenarios import DEFAULT_VARIANT, VARIANTS

    return ("fuzzy parameter set of a built-in scenario: " + "; ".join(
        f"{v.label}{' (default)' if v.name == DEFAULT_VARIANT else ''}"
        for v in VARIANTS.values()) + " (docs/reproduction.md)")


class Progress(Observer):
    """Draws a progress bar on a terminal once a run exceeds 1 s."""

    interval = 256   # steps between calls

    def __init__(self, total_steps: int, stream=sys.stderr):
        self.total = max(total_steps, 1)
        self.stream = stream
        self.started = time.perf_counter()
        self.next_draw = self.started + 1.0
        self.shown = False

    def observe(self, sim, n: int, t: float) -> None:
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


class StopOnSignal(Observer):
    """SIGINT/SIGTERM stop the run at the next recorded communication point, not mid-call.

    The handler only notes the signal; as an observer (after the recorder, with its
    interval) this object then asks the simulation to stop
    (``Simulation.request_stop``), so the FMUs are terminated and freed normally and the
    last row is the last step. A second signal interrupts at once (KeyboardInterrupt).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, interval: int = 1):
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
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else "SIGINT"

    def observe(self, sim, n: int, t: float) -> None:
        if self.signum is not None:
            sim.request_stop(f"interrupted by {self.name}")
