"""Affine FMU: after doStep, ``y = k*u + c`` of the input ``u`` held during the step."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Affine(Fmi2Slave):
    """No direct feedthrough: the output changes only in doStep."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.k = 1.0
        self.c = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("c", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u + self.c
        return True
