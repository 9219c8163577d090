"""CircleTrajectory: the paper's reference circle and the scenario-B pulse.

A thin pythonfmu slave over ``components.trajectory``. After doStep(t, h) the
outputs hold the reference at t + h; at initialization, the reference at the
start time. ``pos_dist`` is the additive disturbance on the measured position.
"""

from pythonfmu import Fmi2Slave

from components import trajectory, trajectory_kernel
from slave_support import StepDiscipline, declare, load_lists, save_lists

PARAMETERS = {  # name -> (unit, description)
    "radius": ("m", "circle radius"),
    "centre": ("m", "circle centre"),
    "rate": ("rad/s", "angular rate"),
    "dist_amplitude": ("m", "amplitude of the pulse on the measured x (0: none)"),
    "dist_start": ("s", "start of the pulse"),
    "dist_duration": ("s", "duration of the pulse"),
}


class CircleTrajectory(Fmi2Slave):
    author = "puma-cosim"
    description = ("Circular wrist-centre reference x = R sin(w t), y = R cos(w t) about a "
                   "centre, and a rectangular disturbance pulse on the measured x")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.clock = StepDiscipline(self)
        self.clock.take_do_step(self.checked_step)
        self.pos_ref, self.vel_ref, self.pos_dist = [0.0] * 3, [0.0] * 3, [0.0] * 3
        declare(self, "pos_ref", self.pos_ref, "output", "m", "reference wrist centre position")
        declare(self, "vel_ref", self.vel_ref, "output", "m/s",
                "reference wrist centre velocity")
        declare(self, "pos_dist", self.pos_dist, "output", "m",
                "additive disturbance on the measured position")
        defaults = trajectory.CircleTrajectoryParams()
        for name, (unit, text) in PARAMETERS.items():
            value = getattr(defaults, name)
            setattr(self, name, list(value) if name == "centre" else [value])
            declare(self, name, getattr(self, name), "parameter", unit, text,
                    on_set=self.changed)
        self.changed()

    def changed(self) -> None:
        """A parameter was set: new parameter set, outputs at the current time."""
        self.params = trajectory.CircleTrajectoryParams(
            radius=self.radius[0], centre=tuple(self.centre), rate=self.rate[0],
            dist_amplitude=self.dist_amplitude[0], dist_start=self.dist_start[0],
            dist_duration=self.dist_duration[0])
        self.circle = trajectory.circle(self.params)
        self.clock.advance = trajectory_kernel.Connected(
            self.circle, self.pos_ref, self.vel_ref, self.pos_dist).advance
        self.publish(self.clock.time)

    def publish(self, t: float) -> None:
        self.circle.publish(t, self.pos_ref, self.vel_ref, self.pos_dist)

    def setup_experiment(self, start_time, *args):
        self.clock.start(start_time)
        self.publish(self.clock.time)

    def exit_initialization_mode(self):
        return self.clock.initialize(lambda: self.publish(self.clock.time))

    def do_step(self, current_time, step_size):
        """Hosts call ``self.clock.step`` (``take_do_step``), which is this."""
        return self.clock.step(current_time, step_size)

    def checked_step(self, current_time, step_size):
        """doStep that is not the usual one: refused, the reason logged."""
        self.clock.log_error(self.clock.refuse(current_time, step_size))
        return False

    def terminate(self):
        self.clock.terminated = True

    def _get_fmu_state(self):
        return {"parameters": save_lists(self, tuple(PARAMETERS)), "clock": self.clock.state()}

    def _set_fmu_state(self, state):
        load_lists(self, state["parameters"])
        self.clock.restore(state["clock"])
        self.changed()
