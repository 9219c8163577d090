"""PumaPlant: three DC motors driving the first three joints of a PUMA 560.

A thin pythonfmu slave over ``components.plant``: each fmi2DoStep(t, h)
integrates the plant from t to t + h with classical RK4 in ``substeps``
equal substeps, inputs held constant over the step. Interface and
equations in docs/model.md. The links' masses and principal inertias
(``mass``, ``Ixx``, ``Iyy``, ``Izz`` ``[1..6]``, links 4-6 riding on link 3) are
parameters too: a changed set re-fits the closed-form dynamics from rne
(``components.dynamics.model``) once, when the parameters are next used.
"""

import math
from dataclasses import replace

from pythonfmu import Fmi2Slave

from components import plant, plant_kernel
from components.params import DHParams, LinkInertia, MotorParams, PlantParams
from slave_support import StepDiscipline, declare, declare_integer, load_lists, save_lists

INPUT_NAMES = [f"v[{k}]" for k in (1, 2, 3)] + [f"tau_ext[{k}]" for k in (1, 2, 3)]
STATE_NAMES = ([f"q[{k}]" for k in (1, 2, 3)] + [f"dq[{k}]" for k in (1, 2, 3)]
               + [f"i[{k}]" for k in (1, 2, 3)])
MOTOR_FIELDS = ("Ra", "La", "Jm", "Bm", "Km", "Kb", "gear")
LINK_FIELDS = {  # name -> (unit, description), per link 1..6
    "mass": ("kg", "mass of the link"),
    "Ixx": ("kg.m2", "principal inertia of the link about its centre of mass, along x of "
                     "its DH frame"),
    "Iyy": ("kg.m2", "principal inertia of the link about its centre of mass, along y of "
                     "its DH frame"),
    "Izz": ("kg.m2", "principal inertia of the link about its centre of mass, along z of "
                     "its DH frame"),
}
PARAMETER_LISTS = (("q_start", "dq_start", "i_start") + MOTOR_FIELDS + tuple(LINK_FIELDS)
                   + ("a2", "a3", "d3", "d4", "substeps"))


class PumaPlant(Fmi2Slave):
    author = "puma-cosim"
    description = ("PUMA 560 arm (joints 1-3, wrist rigid) driven by three DC motors; "
                   "RK4 with a fixed number of substeps per communication step")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        motors, dh = MotorParams(), DHParams()
        self.v, self.tau_ext = [0.0] * 3, [0.0] * 3
        self.q, self.dq, self.i = [0.0] * 3, [0.0] * 3, [0.0] * 3
        self.pos, self.vel = [0.0] * 3, [0.0] * 3
        self.q_start, self.dq_start, self.i_start = [0.0] * 3, [0.0] * 3, [0.0] * 3
        for name in MOTOR_FIELDS:
            setattr(self, name, list(getattr(motors, name)))
        self.a2, self.a3, self.d3, self.d4 = [dh.a2], [dh.a3], [dh.d3], [dh.d4]
        links = PlantParams().arm.links
        self.mass = [link.mass for link in links]
        self.Ixx, self.Iyy, self.Izz = ([link.inertia[k] for link in links] for k in range(3))
        self.substeps = [1]
        self.clock = StepDiscipline(self)
        self.clock.take_do_step(self.checked_step)
        self.clock.stale = True    # parameters changed since x and params were derived

        def changed():
            self.clock.stale = True

        declare(self, "v", self.v, "input", "V", "motor armature voltage")
        declare(self, "tau_ext", self.tau_ext, "input", "N.m", "external joint torque")
        declare(self, "q", self.q, "output", "rad", "joint angle")
        declare(self, "dq", self.dq, "output", "rad/s", "joint rate")
        declare(self, "i", self.i, "output", "A", "armature current")
        declare(self, "pos", self.pos, "output", "m", "wrist centre position, base frame")
        declare(self, "vel", self.vel, "output", "m/s", "wrist centre velocity, base frame")
        declare(self, "q_start", self.q_start, "parameter", "rad", "initial joint angle",
                on_set=changed)
        declare(self, "dq_start", self.dq_start, "parameter", "rad/s", "initial joint rate",
                on_set=changed)
        declare(self, "i_start", self.i_start, "parameter", "A", "initial armature current",
                on_set=changed)
        motor_units = {"Ra": ("ohm", "armature resistance"), "La": ("H", "armature inductance"),
                       "Jm": ("kg.m2", "rotor and gear inertia"),
                       "Bm": ("N.m.s/rad", "motor viscous friction"),
                       "Km": ("N.m/A", "motor torque constant"),
                       "Kb": ("V.s/rad", "back-EMF constant"),
                       "gear": ("1", "gear ratio, motor turns per joint turn")}
        for name, (unit, text) in motor_units.items():
            declare(self, name, getattr(self, name), "parameter", unit, text,
                    minimum=0.0, on_set=changed)
        for name in ("a2", "a3", "d3", "d4"):
            declare(self, name, getattr(self, name), "parameter", "m",
                    f"DH length {name} of the plant", on_set=changed)
        for name, (unit, text) in LINK_FIELDS.items():
            declare(self, name, getattr(self, name), "parameter", unit, text,
                    minimum=0.0, on_set=changed)
        declare_integer(self, "substeps", self.substeps,
                        "RK4 substeps per communication step", on_set=changed)
        self.derive()

    # --- derived data --------------------------------------------------------
    def derive(self, x: list | None = None) -> None:
        """Rebuild the parameter set and the stepper, with the state ``x`` (9 floats), else
        the start values before the first step and the stepper's state after it
        (ValueError for a parameter against its rules)."""
        if self.substeps[0] < 1:
            raise ValueError(f"substeps = {self.substeps[0]} must be at least 1")
        dh = DHParams(self.a2[0], self.a3[0], self.d3[0], self.d4[0])
        base = PlantParams()
        links = tuple(LinkInertia(self.mass[k], link.com,
                                  (self.Ixx[k], self.Iyy[k], self.Izz[k]))
                      for k, link in enumerate(base.arm.links))
        self.params = PlantParams(
            arm=replace(base.arm, dh=dh, links=links),
            motors=MotorParams(**{name: tuple(getattr(self, name)) for name in MOTOR_FIELDS}))
        if x is None:
            x = (self.stepper.state() if self.clock.initialized
                 else self.q_start + self.dq_start + self.i_start)
        self.stepper = plant.stepper(x, self.params)   # the closed form is fitted now
        self.wrist = plant.wrist(self.params)
        self.clock.advance = plant_kernel.Connected(
            self.stepper, self.wrist, self.substeps[0], self.v, self.tau_ext, self.q, self.dq,
            self.i, self.pos, self.vel).advance
        self.publish()
        self.clock.stale = False

    def publish(self) -> None:
        """Copy the state and the wrist position and velocity to the outputs."""
        self.stepper.publish(self.q, self.dq, self.i)
        self.wrist.publish(self.q, self.dq, self.pos, self.vel)

    def get_real(self, vrs):
        if self.clock.stale:
            try:
                self.derive()
            except ValueError:       # the next doStep refuses, naming the parameter
                pass
        return super().get_real(vrs)

    # --- FMI lifecycle ---------------------------------------------------------
    def setup_experiment(self, start_time, *args):
        self.clock.start(start_time)

    def exit_initialization_mode(self):
        return self.clock.initialize(self.derive)

    def terminate(self):
        self.clock.terminated = True

    def do_step(self, current_time, step_size):
        """Hosts call ``self.clock.step`` (``take_do_step``), which is this."""
        return self.clock.step(current_time, step_size)

    def checked_step(self, current_time, step_size):
        """doStep that is not the usual one, or where the stepper declined: every check,
        each refusal logged by name."""
        reason = self.clock.refuse(current_time, step_size)
        if reason is None and (self.clock.stale or self.substeps[0] < 1):   # a parameter was set
            try:
                self.derive()
            except ValueError as error:
                reason = str(error)
        u = self.v + self.tau_ext
        bad = None if math.isfinite(sum(u)) else plant.check_finite(INPUT_NAMES, u)
        if reason is None and bad is not None:
            reason = f"input {bad} is {u[INPUT_NAMES.index(bad)]!r} at t = {current_time!r} s"
        if reason is not None:
            self.clock.log_error(reason)
            return False
        try:
            x_new = plant.step(current_time, self.stepper.state(), step_size, u, self.params,
                               self.substeps[0])
            bad = None if math.isfinite(sum(x_new)) else plant.check_finite(STATE_NAMES, x_new)
        except plant.NonFiniteError as error:
            bad = str(error)
        if bad is not None:
            self.clock.log_error(f"the plant state turned non-finite ({bad}) in the step "
                                 f"from t = {current_time!r} s (h = {step_size!r} s); "
                                 "state kept at the step's start; a smaller communication step "
                                 f"or more substeps (now {self.substeps[0]}) keep RK4 stable")
            return False
        self.stepper.load(x_new)
        self.clock.time = current_time + step_size
        self.publish()
        return True

    # --- complete state for fmi2Get/SetFMUstate ----------------------------------
    def _get_fmu_state(self):
        return {"lists": save_lists(self, ("v", "tau_ext") + PARAMETER_LISTS),
                "x": self.stepper.state(), "clock": self.clock.state()}

    def _set_fmu_state(self, state):
        load_lists(self, state["lists"])
        self.clock.restore(state["clock"])
        self.derive(list(state["x"]) if self.clock.initialized else None)
