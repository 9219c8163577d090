"""Holder FMU: after doStep, ``j = i`` and ``y = u`` of the inputs held during the step
(an Integer and a Real path through the master's exchange)."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Holder(Fmi2Slave):
    """No direct feedthrough: the outputs change only in doStep."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.i, self.j, self.u, self.y = 0, 0, 0.0, 0.0
        self.register_variable(Integer("i", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("j", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.j, self.y = self.i, self.u
        return True
