"""PDController: a linear PD controller per joint in task space, for comparison.

A thin pythonfmu slave over ``components.controllers.PDController``: the same
inputs and inverse-Jacobian error mapping as the FuzzyController, then
v_i = Kp_i dq_i + Kd_i ddq_i, clipped to [-v_max, v_max].
"""

from pythonfmu import Fmi2Slave

from components import controllers
from controller_support import ControllerPorts, controller_lifecycle
from slave_support import declare

PARAMETERS = {  # name -> (unit, description)
    "Kp": ("V/rad", "proportional gain on the joint error"),
    "Kd": ("V.s/rad", "derivative gain on the joint rate error"),
    "v_max": ("V", "voltage limit of every motor command"),
}


class PDController(Fmi2Slave):
    author = "puma-cosim"
    description = "Per-joint PD controller in task space through the inverse Jacobian"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ports = ControllerPorts(self, with_scale=False)
        defaults = controllers.PDControllerParams()
        for name, (unit, text) in PARAMETERS.items():
            value = getattr(defaults, name)
            setattr(self, name, list(value) if name != "v_max" else [value])
            declare(self, name, getattr(self, name), "parameter", unit, text, minimum=0.0)

    def make_controller(self) -> controllers.PDController:
        return controllers.PDController(controllers.PDControllerParams(
            Kp=tuple(self.Kp), Kd=tuple(self.Kd), v_max=self.v_max[0],
            dh=self.ports.kinematics()))

    # FMI lifecycle and complete state, shared by the controller slaves
    (setup_experiment, exit_initialization_mode, do_step, terminate,
     _get_fmu_state, _set_fmu_state) = controller_lifecycle(tuple(PARAMETERS))
