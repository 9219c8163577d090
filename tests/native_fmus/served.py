"""A slave on slave_support for the native layer's fast path (tests/fmus/test_served_calls.py).

``x`` integrates ``u[1] + u[2]``; ``y[1] = gain * x`` is derived lazily after ``gain``
is set (like the plant's parameters), ``y[2] = x + u[2]``. ``python_gets`` counts the
``get_real`` calls that reached Python: the observable that tells the served path
(which reads the lists itself) from pythonfmu's. ``raise_at`` makes doStep raise, a NaN
in ``u`` makes it discard, ``chatty`` makes it log every step.
"""
import math

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from slave_support import StepDiscipline, declare


class Served(Fmi2Slave):
    author = "puma-cosim tests"
    description = "integrator with a lazily derived output"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.clock = StepDiscipline(self)
        self.refusal_status = 2    # fmi2Discard, as pythonfmu's binary answers: the twins compare
        self.u, self.x, self.y = [0.0, 0.0], [0.0], [0.0, 0.0]
        self.python_gets = [0.0]
        self.gain, self.raise_at, self.chatty = [2.0], [1e300], [0.0]
        self.stale = True
        declare(self, "u", self.u, "input", "1", "integrated input")
        declare(self, "x", self.x, "output", "1", "integral of u[1] + u[2]")
        declare(self, "y", self.y, "output", "1", "gain * x and x + u[2]")
        declare(self, "python_gets", self.python_gets, "output", "1",
                "get_real calls that reached Python")
        declare(self, "gain", self.gain, "parameter", "1", "gain of y[1]", on_set=self.mark)
        declare(self, "raise_at", self.raise_at, "parameter", "s", "doStep raises from here")
        declare(self, "chatty", self.chatty, "parameter", "1", "log every step if not 0")

    def mark(self):
        self.stale = True

    def derive(self):
        self.y[0] = self.gain[0] * self.x[0]
        self.stale = False

    def get_real(self, vrs):
        self.python_gets[0] += 1.0
        if self.stale:
            self.derive()
        return super().get_real(vrs)

    def setup_experiment(self, start_time, *args):
        self.clock.start(start_time)

    def exit_initialization_mode(self):
        self.derive()
        self.clock.initialized = True

    def terminate(self):
        self.clock.terminated = True

    def do_step(self, current_time, step_size):
        reason = self.clock.refuse(current_time, step_size)
        if reason is None and not math.isfinite(self.u[0] + self.u[1]):
            reason = f"input u is {self.u!r} at t = {current_time!r} s"
        if reason is not None:
            self.clock.log_error(reason)
            return False
        if current_time >= self.raise_at[0]:
            raise RuntimeError(f"asked to raise at t = {current_time!r}")
        self.x[0] += step_size * (self.u[0] + self.u[1])
        self.derive()
        self.y[1] = self.x[0] + self.u[1]
        if self.chatty[0]:
            self.log(f"stepped to {current_time + step_size!r}", Fmi2Status.ok)
        self.clock.time = current_time + step_size
        return True

    def _get_fmu_state(self):
        return {"x": list(self.x), "u": list(self.u), "gain": list(self.gain),
                "clock": self.clock.state()}

    def _set_fmu_state(self, state):
        self.x[:], self.u[:], self.gain[:] = state["x"], state["u"], state["gain"]
        self.clock.restore(state["clock"])
        self.derive()
