"""FuzzyController: the self-tuning TS fuzzy controller in task space (one per joint).

A thin pythonfmu slave over ``components.controllers.FuzzyController``; the
control law, the scaling mechanism and the extensions beyond the paper
(feed-forward, integral action, both off by default) are in docs/controller.md.
"""

from pythonfmu import Fmi2Slave

from components import controllers, scaling
from components.params import MotorParams
from controller_support import ControllerPorts, controller_lifecycle
from slave_support import declare, declare_boolean

PARAMETERS = {  # name -> (unit, description, minimum)
    "A0": ("1/rad", "initial input scaling factor A1 (A2 = A2_ratio A1)", 0.0),
    "Ku": ("V", "output scaling factor", 0.0),
    "threshold": ("rad", "joint error below which the scaling factor grows", 0.0),
    "rate": ("1/s", "relative growth rate rho of the scaling factor, dA/dt = rho A0", 0.0),
    "scale_max": ("1/rad", "upper bound of the joint's scaling factor", 0.0),
    "mf_width": ("1", "half-width of the fuzzy input universe", 0.0),
    "A2_ratio": ("s", "A2/A1, the rate input's scaling factor over the error's "
                      "(paper: A1 = A2, 1 s)", 0.0),
    "v_max": ("V", "voltage limit: v is clipped to [-v_max, v_max]", 0.0),
    "Ki": ("V/(rad.s)", "integral gain on the joint error (used if integral)", 0.0),
}
FEED_FORWARD_MODEL = {  # the feed-forward's motor model: name -> (unit, description)
    "ff_Ra": ("ohm", "armature resistance"),
    "ff_Km": ("N.m/A", "torque constant"),
    "ff_Kb": ("V.s/rad", "back-EMF constant"),
    "ff_Bm": ("N.m.s/rad", "motor viscous friction"),
    "ff_gear": ("1", "gear ratio"),
}
SWITCHES = {  # beyond the paper, off by default
    "feedforward": "add the standing voltage (Kb r + Ra Bm r / Km) of the reference's "
                   "joint rate J^-1 vel_ref",
    "integral": "add the integral of the joint error, Ki sum(dq h), frozen at the limit",
}
VECTORS = ("threshold", "Ki", "scale_max")


class FuzzyController(Fmi2Slave):
    author = "puma-cosim"
    description = ("Self-tuning Takagi-Sugeno fuzzy controller with modifiable input "
                   "scaling factors, task space through the inverse Jacobian")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ports = ControllerPorts(self, with_scale=True)
        defaults = controllers.FuzzyControllerParams()
        for name, (unit, text, minimum) in PARAMETERS.items():
            value = (scaling.bounds(defaults.scaling()) if name == "scale_max"
                     else getattr(defaults, name))
            setattr(self, name, list(value) if name in VECTORS else [value])
            declare(self, name, getattr(self, name), "parameter", unit, text, minimum=minimum)
        for name, (unit, text) in FEED_FORWARD_MODEL.items():
            setattr(self, name, list(getattr(defaults.motor, name[3:])))
            declare(self, name, getattr(self, name), "parameter", unit,
                    f"feed-forward model: {text}", minimum=0.0)
        for name, text in SWITCHES.items():
            setattr(self, name, [getattr(defaults, name)])
            declare_boolean(self, name, getattr(self, name), text)

    def make_controller(self) -> controllers.FuzzyController:
        motor = MotorParams(**{name[3:]: tuple(getattr(self, name))
                               for name in FEED_FORWARD_MODEL})
        return controllers.FuzzyController(controllers.FuzzyControllerParams(
            A0=self.A0[0], Ku=self.Ku[0], threshold=tuple(self.threshold),
            rate=self.rate[0], scale_max=tuple(self.scale_max), mf_width=self.mf_width[0],
            A2_ratio=self.A2_ratio[0], v_max=self.v_max[0], Ki=tuple(self.Ki),
            feedforward=self.feedforward[0], integral=self.integral[0], motor=motor,
            dh=self.ports.kinematics()))

    # FMI lifecycle and complete state, shared by the controller slaves
    (setup_experiment, exit_initialization_mode, do_step, terminate,
     _get_fmu_state, _set_fmu_state) = controller_lifecycle(
        tuple(PARAMETERS) + tuple(FEED_FORWARD_MODEL) + tuple(SWITCHES))
