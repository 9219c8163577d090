"""Outputs ``value`` = ``helper.CONSTANT`` of the helper module shipped with it.

Built by tests/fmus/test_isolation.py twice, with two different ``helper.py``.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

from helper import CONSTANT


class Reader(Fmi2Slave):
    description = "Outputs the constant of its own shipped helper module"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.value = CONSTANT
        self.register_variable(Real("value", causality=Fmi2Causality.output,
                                    description="helper.CONSTANT"))

    def do_step(self, current_time, step_size):
        return True
