"""The ports and the step shared by the task-space controller slaves.

Shipped inside the FuzzyController and PDController FMUs. A slave builds its
component controller (``components.controllers``) from its parameters when it
leaves the initialization mode; :class:`ControllerPorts` then copies inputs
in, calls the component and copies outputs out:

* exitInitializationMode: outputs from the initial inputs, state not advanced;
* doStep(t_n, h): outputs from the inputs held now, published after the step;
  the controller's state advances to t_n + h.
"""

from __future__ import annotations

from components import controller_kernel
from components.controllers import INPUT_NAMES
from components.params import DHParams
from slave_support import StepDiscipline, declare, load_lists, save_lists

INPUTS = {  # name -> (unit, description)
    "pos_ref": ("m", "reference wrist centre position"),
    "vel_ref": ("m/s", "reference wrist centre velocity"),
    "pos": ("m", "measured wrist centre position"),
    "vel": ("m/s", "measured wrist centre velocity"),
    "q": ("rad", "measured joint angle"),
    "pos_dist": ("m", "additive disturbance on the measured position"),
}


class ControllerPorts:
    """Inputs, outputs, kinematic parameters and call discipline of a controller slave."""

    def __init__(self, slave, with_scale: bool):
        self.slave = slave
        self.clock = StepDiscipline(slave)
        self.clock.take_do_step(self.checked_step)
        self.inputs = {name: [0.0] * 3 for name in INPUT_NAMES}
        for name in INPUT_NAMES:
            unit, text = INPUTS[name]
            declare(slave, name, self.inputs[name], "input", unit, text)
        self.v, self.dq_err = [0.0] * 3, [0.0] * 3
        declare(slave, "v", self.v, "output", "V", "motor voltage command")
        declare(slave, "dq_err", self.dq_err, "output", "rad",
                "joint-space error J^-1 (pos_ref - measured pos)")
        self.scale = [0.0] * 3 if with_scale else None
        if with_scale:
            declare(slave, "scale", self.scale, "output", "1/rad",
                    "input scaling factor A1 = A2 in use")
        dh = DHParams()
        self.dh = {name: [getattr(dh, name)] for name in ("a2", "a3", "d3", "d4")}
        for name, holder in self.dh.items():
            declare(slave, name, holder, "parameter", "m",
                    f"DH length {name} the controller's Jacobian uses")
        self.values = [self.inputs[name] for name in INPUT_NAMES]   # the stepper's order
        self.controller = self.stepper = None

    def kinematics(self) -> DHParams:
        return DHParams(**{name: holder[0] for name, holder in self.dh.items()})

    def _publish(self) -> None:
        self.stepper.publish(self.v, self.dq_err, self.scale)

    def _take(self, controller) -> None:
        """Step ``controller`` from now on, connected to the slave's lists."""
        self.controller = controller
        self.stepper = controller.stepper
        self.clock.advance = controller_kernel.Connected(
            self.stepper, self.values, self.v, self.dq_err, self.scale).advance

    def start(self, controller) -> None:
        """exitInitializationMode: take ``controller``, publish the initial outputs."""
        self._take(controller)
        out = controller.initialize(*self.values)
        if out.bad_input is None:
            self._publish()
        else:
            self.clock.log_error(f"initial input {out.bad_input} is {out.bad_value!r}")
        self.clock.initialized = True

    def checked_step(self, t: float, h: float) -> bool:
        """doStep(t, h) that is not the usual one, or where the stepper declined: False
        (refused: fmi2Error) with a logged reason."""
        reason = self.clock.refuse(t, h)
        if reason is None:                   # the stepper declined: a bad input
            out = self.controller.refused(*self.values)
            reason = f"input {out.bad_input} is {out.bad_value!r} at t = {t!r} s"
        self.clock.log_error(reason)
        return False

    def state(self) -> dict:
        return {"inputs": {k: list(v) for k, v in self.inputs.items()},
                "outputs": [list(self.v), list(self.dq_err),
                            None if self.scale is None else list(self.scale)],
                "dh": {k: list(v) for k, v in self.dh.items()},
                "clock": self.clock.state(),
                "controller": None if self.controller is None else self.controller.get_state()}

    def restore(self, state: dict, make_controller) -> None:
        for name, values in state["inputs"].items():
            self.inputs[name][:] = values
        for name, values in state["dh"].items():
            self.dh[name][:] = values
        v, dq_err, scale = state["outputs"]
        self.v[:], self.dq_err[:] = v, dq_err
        if self.scale is not None:
            self.scale[:] = scale
        self.clock.restore(state["clock"])
        if state["controller"] is None:
            self.controller = self.stepper = self.clock.advance = None
        else:
            self._take(make_controller())
            self.controller.set_state(state["controller"])


def controller_lifecycle(parameters: tuple[str, ...]):
    """The FMI lifecycle methods of a controller slave, for its class body.

    The slave has ``self.ports`` (a :class:`ControllerPorts`), list attributes named in
    ``parameters`` and ``make_controller()``. pythonfmu finds a slave class only when it
    derives from ``Fmi2Slave`` directly, so the shared methods come from here instead of
    a base class. Returns setup_experiment, exit_initialization_mode, do_step,
    terminate, _get_fmu_state and _set_fmu_state.
    """
    def setup_experiment(self, start_time, *args):
        self.ports.clock.start(start_time)

    def exit_initialization_mode(self):
        return self.ports.clock.initialize(lambda: self.ports.start(self.make_controller()))

    def do_step(self, current_time, step_size):
        """Hosts call ``self.ports.clock.step`` (``take_do_step``), which is this."""
        return self.ports.clock.step(current_time, step_size)

    def terminate(self):
        self.ports.clock.terminated = True

    def get_fmu_state(self):
        return {"ports": self.ports.state(), "parameters": save_lists(self, parameters)}

    def set_fmu_state(self, state):
        load_lists(self, state["parameters"])
        self.ports.restore(state["ports"], self.make_controller)

    return (setup_experiment, exit_initialization_mode, do_step, terminate,
            get_fmu_state, set_fmu_state)
