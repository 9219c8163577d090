"""FuzzyController: the self-tuning TS fuzzy controller in task space (one per joint).

A thin pythonfmu slave over ``components.controllers.FuzzyController``; the
control law and the scaling mechanism are in docs/controller.md.
"""

from pythonfmu import Fmi2Slave

from components import controllers
from controller_support import ControllerPorts, controller_lifecycle
from slave_support import declare, fast_get_real, fast_set_real

PARAMETERS = {  # name -> (unit, description, minimum)
    "A0": ("1/rad", "initial input scaling factor A1 = A2", 0.0),
    "Ku": ("V", "output scaling factor", 0.0),
    "threshold": ("rad", "joint error below which the scaling factor grows", 0.0),
    "rate": ("1/s", "relative growth rate rho of the scaling factor, dA/dt = rho A0", 0.0),
    "scale_max": ("1/rad", "upper bound of the scaling factor", 0.0),
    "mf_width": ("1", "half-width of the fuzzy input universe", 0.0),
}


class FuzzyController(Fmi2Slave):
    author = "puma-cosim"
    get_real, set_real = fast_get_real, fast_set_real   # batched Real access
    description = ("Self-tuning Takagi-Sugeno fuzzy controller with modifiable input "
                   "scaling factors, task space through the inverse Jacobian")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ports = ControllerPorts(self, with_scale=True)
        defaults = controllers.FuzzyControllerParams()
        for name, (unit, text, minimum) in PARAMETERS.items():
            value = getattr(defaults, name)
            setattr(self, name, list(value) if name == "threshold" else [value])
            declare(self, name, getattr(self, name), "parameter", unit, text, minimum=minimum)

    def make_controller(self) -> controllers.FuzzyController:
        return controllers.FuzzyController(controllers.FuzzyControllerParams(
            A0=self.A0[0], Ku=self.Ku[0], threshold=tuple(self.threshold),
            rate=self.rate[0], scale_max=self.scale_max[0], mf_width=self.mf_width[0],
            dh=self.ports.kinematics()))

    # FMI lifecycle and complete state, shared by the controller slaves
    (setup_experiment, exit_initialization_mode, do_step, terminate,
     _get_fmu_state, _set_fmu_state) = controller_lifecycle(tuple(PARAMETERS))
