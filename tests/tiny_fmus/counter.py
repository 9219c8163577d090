"""Source FMU: ``y = n**2`` after its n-th doStep, plus the time arguments it received."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Counter(Fmi2Slave):
    """Counts its doStep calls; outputs the square of the count and the last (t, h) seen."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.n = 0
        self.t_seen = -1.0
        self.h_seen = -1.0
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("n", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Real("t_seen", causality=Fmi2Causality.output))
        self.register_variable(Real("h_seen", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.n += 1
        self.y = float(self.n * self.n)
        self.t_seen = current_time
        self.h_seen = step_size
        return True
