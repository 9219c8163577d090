"""Integrator FMU of the stdlib only (it runs in the Python an FMU carries).

``x`` integrates ``u + sin(t)`` with a 5-point trapezoid over each step, ``y = tanh(x)``,
``n`` counts steps. ``host_marker`` reports ``sys._puma_native_marker`` of the interpreter
running the slave (0 when unset): an observable for "same interpreter as host".
"""
import math
import sys

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Integrator(Fmi2Slave):
    """Integrator of u + sin(t)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.5
        self.x = 0.0
        self.y = 0.0
        self.n = 0
        self.host_marker = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("n", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Real("host_marker", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        ts = [current_time + step_size * k / 4 for k in range(5)]
        f = [self.u + math.sin(t) for t in ts]
        self.x += sum((f[k + 1] + f[k]) * (ts[k + 1] - ts[k]) for k in range(4)) / 2.0
        self.y = math.tanh(self.x)
        self.n += 1
        self.host_marker = float(getattr(sys, "_puma_native_marker", 0.0))
        return True
