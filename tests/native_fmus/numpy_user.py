"""An FMU whose slave imports numpy: outside the stdlib the FMU carries."""
import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class NumpyUser(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = float(np.pi)
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
