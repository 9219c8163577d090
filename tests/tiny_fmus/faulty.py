"""Pass-through FMU (``y = u`` after doStep) that fails on request, logging every call."""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String
from pythonfmu.enums import Fmi2Status


class Faulty(Fmi2Slave):
    """Discards, raises or emits NaN from the first step starting at or after a set time.

    ``call_log`` names a file to which every FMI call reaching the slave is appended.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.discard_at = 1e300
        self.error_at = 1e300
        self.nan_at = 1e300
        self.call_log = ""
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        for name in ("discard_at", "error_at", "nan_at"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(String("call_log", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed))

    def _note(self, text):
        if self.call_log:
            with open(self.call_log, "a") as f:
                f.write(text + "\n")

    def do_step(self, current_time, step_size):
        self._note(f"do_step {current_time!r}")
        if current_time >= self.discard_at:
            self.log(f"cannot step from t={current_time!r}", Fmi2Status.discard)
            return False
        if current_time >= self.error_at:
            raise RuntimeError(f"exploded at t={current_time!r}")
        self.y = math.nan if current_time >= self.nan_at else self.u
        return True

    def get_real(self, vrs):
        self._note("get_real")
        return super().get_real(vrs)

    def set_real(self, vrs, values):
        self._note("set_real")
        super().set_real(vrs, values)

    def terminate(self):
        self._note("terminate")
