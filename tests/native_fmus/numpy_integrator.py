"""Integrator FMU whose outputs are computed with numpy (so numpy must be importable).

``x`` integrates ``u + sin(t)`` with a numpy trapezoid over each step, ``y = tanh(x)``
via numpy, ``n`` counts steps. ``host_marker`` reports ``sys._puma_native_marker`` of the
interpreter running the slave (0 when unset): an observable for "same interpreter as host".
"""
import sys

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class NumpyIntegrator(Fmi2Slave):
    """Integrator using numpy in every step."""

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
        ts = np.linspace(current_time, current_time + step_size, 5)
        f = self.u + np.sin(ts)
        self.x = float(self.x + np.sum((f[1:] + f[:-1]) * np.diff(ts)) / 2.0)
        self.y = float(np.tanh(self.x))
        self.n += 1
        self.host_marker = float(getattr(sys, "_puma_native_marker", 0.0))
        return True
