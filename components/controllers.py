"""Task-space controllers in-process: the self-tuning TS fuzzy controller and a PD controller.

Both map the same inputs to joint voltages (docs/controller.md):

    X     = pos + pos_dist                      measured wrist centre [m]
    dX    = pos_ref - X,  dXdot = vel_ref - vel task-space errors [m], [m/s]
    dq    = J^-1(q) dX,   ddq = J^-1(q) dXdot   (components.task_space)
    fuzzy:  v_i = Ku f(A_i dq_i, A_i ddq_i)     (components.fuzzy, components.scaling)
    PD:     v_i = Kp_i dq_i + Kd_i ddq_i, clipped to +-v_max

Step semantics (the contract of the FMU wrappers in fmu_src/):

* ``initialize(inputs)`` (exitInitializationMode): outputs from the initial
  inputs with the initial scaling state; the state is not advanced.
* ``step(h, inputs)`` (doStep(t_n, h)): computes the outputs from the inputs
  currently held, with the scaling state valid at t_n; those become the
  outputs published after the step; then the scaling state is advanced to
  t_n + h with the error of t_n (components.scaling).
* ``output(inputs)`` is the same computation as a pure function (no state change).
* A NaN or infinite input is reported by name (``"pos[2]"``, 1-based) in
  ``ControllerOutput.bad_input``; the state is not advanced and the previous
  outputs are returned, so the outputs stay finite (the FMU logs and returns
  fmi2Discard).
* ``get_state()`` / ``set_state()`` exchange plain JSON-able data holding
  everything that determines later outputs: the scaling state and the
  last published outputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from . import controller_kernel
from .fuzzy import RuleBase, TSFuzzySystem, default_rules
from .params import DHParams, MotorParams, Vec3
from .scaling import PAPER_THRESHOLD, ScalingParams, bounds
from .task_space import SingularityParams

ZERO3: Vec3 = (0.0, 0.0, 0.0)
INPUT_NAMES = ("pos_ref", "vel_ref", "pos", "vel", "q", "pos_dist")
"""Controller inputs in call order (FMI names ``pos_ref[1]`` ... ``pos_dist[3]``)."""


class ControllerOutput(NamedTuple):
    """Outputs of one controller evaluation.

    Attributes
    ----------
    v : 3 floats
        Motor voltages [V].
    scale : 3 floats or None
        Input scaling factors A_i used [1/rad] (None for the PD controller).
    dq_err : 3 floats
        Joint-space position error dq [rad].
    damped : bool
        The inverse-Jacobian map used damped least squares (near a singularity).
    bad_input : str or None
        Name of the first non-finite input (``"pos[2]"``); the other fields are
        then the previous outputs.
    bad_value : float
        Its value (nan or +-inf); 0 when ``bad_input`` is None.
    """

    v: Vec3
    scale: Vec3 | None
    dq_err: Vec3
    damped: bool = False
    bad_input: str | None = None
    bad_value: float = 0.0


def find_bad_input(pos_ref: Vec3, vel_ref: Vec3, pos: Vec3, vel: Vec3, q: Vec3,
                   pos_dist: Vec3 = ZERO3) -> tuple[str, float] | None:
    """First non-finite input as (``"name[k]"``, value), k 1-based, or None."""
    for name, vec in zip(INPUT_NAMES, (pos_ref, vel_ref, pos, vel, q, pos_dist)):
        for k, x in enumerate(vec):
            if not math.isfinite(x):
                return (f"{name}[{k + 1}]", float(x))
    return None


@dataclass(frozen=True)
class FuzzyControllerParams:
    """Parameters of the self-tuning TS fuzzy controller (FMU ``FuzzyController``).

    Parameters
    ----------
    A0 : float
        Initial input scaling factor A1 = A2 [1/rad, s/rad]; paper 10.
    Ku : float
        Output scaling factor [V]; paper 5.
    threshold : 3 floats
        Joint error thresholds of the mechanism [rad]; paper section 5.
    rate : float
        Relative growth rate rho [1/s], dA/dt = rho A0 (components.scaling).
    scale_max : float or 3 floats
        Upper bound of A [1/rad], one for all joints or one per joint.
    mf_width : float
        Universe half-width w of both fuzzy inputs [-].
    dh : DHParams
        The controller's kinematic parameters (scenario B: 0.5 a2, 0.8 a3, 1.4 d3).
    adaptive : bool
        False: fixed scaling A = A0 (the "fuzzy-fixed" controller).
    rules : RuleBase
        Default ``components/rules/paper_table2.json``.
    singularity : SingularityParams
        Damping of the inverse Jacobian near singularities.
    """

    A0: float = 10.0
    Ku: float = 5.0
    threshold: Vec3 = PAPER_THRESHOLD
    rate: float = 5.0
    scale_max: float | Vec3 = 30.0
    mf_width: float = 1.0
    dh: DHParams = field(default_factory=DHParams)
    adaptive: bool = True
    rules: RuleBase = field(default_factory=default_rules)
    singularity: SingularityParams = field(default_factory=SingularityParams)
    A2_ratio: float = 1.0
    v_max: float = 60.0
    feedforward: bool = False
    motor: MotorParams = field(default_factory=MotorParams)
    integral: bool = False
    Ki: Vec3 = (0.0, 0.0, 0.0)

    def scaling(self) -> ScalingParams:
        """The scaling-mechanism part of these parameters."""
        top = self.scale_max
        return ScalingParams(self.A0, tuple(self.threshold), self.rate,
                             top if isinstance(top, (int, float)) else tuple(top),
                             self.adaptive)


@dataclass(frozen=True)
class PDControllerParams:
    """Parameters of the task-space PD controller (FMU ``PDController``).

    Defaults are the per-joint design of ``cosim.study.pd_design`` (``puma-cosim
    design-pd``, docs/reproduction.md): decoupled joint model at the circle's
    operating point, dominant closed-loop pole pair of damping 0.7 and the
    largest Kp that damping allows (the loop's pole sum is fixed at
    -(Ra/La + b/J) by the motor), rounded to 3 significant digits. Sampled
    margins at h = 1e-4 s with Jacobi's one-step delay: gain margin >= 33 dB,
    phase margin >= 55 deg; stable up to h = 2 ms under either algorithm.
    The fuzzy controller's small-signal gains at A = 10 (Kp = Ku A (9 + 9/w)
    = 900, Kd = Ku A (1 + 3/w) = 200) were the former defaults; their Kd is
    7-30 times larger, which is what makes them diverge under Jacobi at 1 ms.

    Parameters
    ----------
    Kp : 3 floats
        Proportional gains [V/rad].
    Kd : 3 floats
        Derivative gains [V s/rad].
    v_max : float
        Voltage limit [V]: v_i is clipped to [-v_max, v_max]. Default 60 V, the
        fuzzy controller's output range Ku * 12 at Ku = 5, so both drive the
        motors within the same limit (without it the designed gains command
        14 kV at the start, next to the shoulder singularity).
    dh : DHParams
        The controller's kinematic parameters.
    singularity : SingularityParams
    """

    Kp: Vec3 = (2390.0, 1960.0, 932.0)
    Kd: Vec3 = (29.9, 13.7, 5.85)
    v_max: float = 60.0
    dh: DHParams = field(default_factory=DHParams)
    singularity: SingularityParams = field(default_factory=SingularityParams)


def _lengths(dh: DHParams) -> tuple[float, float, float, float]:
    return (dh.a2, dh.a3, dh.d3, dh.d4)


def _damping(sing: SingularityParams) -> tuple[float, float]:
    return (sing.sigma_onset, sing.lambda_max)


def pd_voltage(p: PDControllerParams, dq: Vec3, ddq: Vec3) -> Vec3:
    """The PD law: v_i = Kp_i dq_i + Kd_i ddq_i [V], clipped to [-v_max, v_max]."""
    kp, kd, limit = p.Kp, p.Kd, p.v_max
    return tuple(min(limit, max(-limit, kp[i] * dq[i] + kd[i] * ddq[i])) for i in range(3))


class _Controller:
    """Shared stepping, bad-input and state handling over the kernel's
    :class:`components.controller_kernel.Stepper` (built from ``self.law``)."""

    kind = "controller"

    def __init__(self) -> None:
        self.stepper = controller_kernel.Stepper(self.law)

    # -- to implement ------------------------------------------------------
    def _state_extra(self) -> dict:
        return {}

    def _set_state_extra(self, state: dict) -> None:
        pass

    # -- public ----------------------------------------------------------
    @property
    def last_output(self) -> ControllerOutput:
        """The outputs published last."""
        return ControllerOutput(*self.stepper.last())

    @last_output.setter
    def last_output(self, out: ControllerOutput) -> None:
        self.stepper.hold(out.v, out.scale, out.dq_err, out.damped)

    def output(self, pos_ref: Vec3, vel_ref: Vec3, pos: Vec3, vel: Vec3, q: Vec3,
               pos_dist: Vec3 = ZERO3) -> ControllerOutput:
        """Outputs for the given inputs and the current state (no state change).

        Parameters
        ----------
        pos_ref, vel_ref : 3 floats
            Reference position [m] and velocity [m/s].
        pos, vel : 3 floats
            Measured wrist centre position [m] and velocity [m/s].
        q : 3 floats
            Measured joint angles [rad].
        pos_dist : 3 floats
            Additive measurement disturbance on ``pos`` [m].
        """
        r = controller_kernel.output(self.law, self.stepper.state(), pos_ref, vel_ref, pos,
                                     vel, q, pos_dist)
        if r is None:                   # an input, or a result, is not finite
            return self.refused(pos_ref, vel_ref, pos, vel, q, pos_dist)
        return ControllerOutput(*r)

    def refused(self, *inputs) -> ControllerOutput:
        """The previous outputs, naming the first non-finite input (else an overflow)."""
        bad = find_bad_input(*inputs)
        if bad is not None:
            return self.last_output._replace(bad_input=bad[0], bad_value=bad[1])
        return self.last_output._replace(bad_input="inputs (overflow)", bad_value=math.inf)

    def initialize(self, pos_ref: Vec3, vel_ref: Vec3, pos: Vec3, vel: Vec3, q: Vec3,
                   pos_dist: Vec3 = ZERO3) -> ControllerOutput:
        """Initial outputs from the initial inputs; the state is not advanced."""
        if self.stepper.initialize(pos_ref, vel_ref, pos, vel, q, pos_dist):
            return self.last_output
        return self.refused(pos_ref, vel_ref, pos, vel, q, pos_dist)

    def step(self, h: float, pos_ref: Vec3, vel_ref: Vec3, pos: Vec3, vel: Vec3, q: Vec3,
             pos_dist: Vec3 = ZERO3) -> ControllerOutput:
        """One communication step [t_n, t_n + h] (h [s]); see the module docstring.

        Returns the outputs published after the step. On a bad input the state
        is unchanged and the previous outputs come back with ``bad_input`` set.
        """
        if not (h >= 0.0 and math.isfinite(h)):
            raise ValueError(f"step size must be finite and >= 0, got {h}")
        if self.stepper.advance(h, pos_ref, vel_ref, pos, vel, q, pos_dist):
            return self.last_output
        return self.refused(pos_ref, vel_ref, pos, vel, q, pos_dist)

    def reset(self) -> None:
        """Back to the initial state."""
        self.__init__(self.params)

    def get_state(self) -> dict:
        """Complete internal state as plain JSON-able data."""
        o = self.last_output
        state = {"kind": self.kind,
                 "last": {"v": list(o.v), "dq_err": list(o.dq_err), "damped": o.damped,
                          "scale": None if o.scale is None else list(o.scale)}}
        state.update(self._state_extra())
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state returned by :meth:`get_state`."""
        if state.get("kind") != self.kind:
            raise ValueError(f"state of a {state.get('kind')!r}, expected {self.kind!r}")
        last = state["last"]
        vec = lambda x: tuple(float(v) for v in x)  # noqa: E731
        self._set_state_extra(state)
        self.last_output = ControllerOutput(
            vec(last["v"]), None if last["scale"] is None else vec(last["scale"]),
            vec(last["dq_err"]), bool(last["damped"]))


class FuzzyController(_Controller):
    """The self-tuning TS fuzzy controller, three joints.

    Parameters
    ----------
    params : FuzzyControllerParams
    """

    kind = "FuzzyController"

    def __init__(self, params: FuzzyControllerParams = None):
        self.params = p = params if params is not None else FuzzyControllerParams()
        self.scaling = sp = p.scaling()
        self.fuzzy = TSFuzzySystem(p.rules, p.mf_width)
        self._ff_gain = standing_voltage_gain(p.motor) if p.feedforward else None
        self.law = controller_kernel.Law(
            _lengths(p.dh), _damping(p.singularity), self.fuzzy.surface, p.Ku, p.A2_ratio,
            p.v_max, p.A0, tuple(p.threshold), p.adaptive, self._ff_gain, p.integral,
            ki=tuple(p.Ki), growth=sp.rate * sp.A0, top=bounds(sp))
        super().__init__()

    @property
    def scale_state(self) -> Vec3:
        """The scaling state s_i [1/rad] (components.scaling)."""
        return self.stepper.state()[:3]

    @scale_state.setter
    def scale_state(self, s: Vec3) -> None:
        self.stepper.load(tuple(s) + self.integral_state)

    @property
    def integral_state(self) -> Vec3:
        """The integral parts of the voltages [V] (:func:`integral_next`)."""
        return self.stepper.state()[3:]

    @integral_state.setter
    def integral_state(self, n: Vec3) -> None:
        self.stepper.load(self.scale_state + tuple(n))

    def _state_extra(self):
        return {"scale_state": list(self.scale_state),
                "integral_state": list(self.integral_state)}

    def _set_state_extra(self, state):
        for name in ("scale_state", "integral_state"):
            s = tuple(float(x) for x in state[name])
            if len(s) != 3 or not all(math.isfinite(x) for x in s):
                raise ValueError(f"bad {name} {state[name]!r}")
            setattr(self, name, s)


def fuzzy_voltage(p: FuzzyControllerParams, f, a: Vec3, dq: Vec3, ddq: Vec3,
                  ff_gain: Vec3 | None = None, rate_ref: Vec3 | None = None,
                  integral: Vec3 | None = None) -> Vec3:
    """The fuzzy controller's law [V], per joint i:

        v_i = clip(Ku f(A_i dq_i, A2_ratio A_i ddq_i) + g_i rate_ref_i + s_i, +-v_max)

    with ``f`` the rule surface, ``a`` the scaling factors in use [1/rad], the
    feed-forward gains ``ff_gain`` g (:func:`standing_voltage_gain`, None: off) of the
    reference joint rates ``rate_ref`` = J^-1 vel_ref [rad/s], and the integral parts
    ``integral`` s [V] (None: off).
    """
    ku, r, top = p.Ku, p.A2_ratio, p.v_max
    v = [ku * f(a[0] * dq[0], r * a[0] * ddq[0]), ku * f(a[1] * dq[1], r * a[1] * ddq[1]),
         ku * f(a[2] * dq[2], r * a[2] * ddq[2])]
    if ff_gain is not None:
        v = [v[k] + ff_gain[k] * rate_ref[k] for k in range(3)]
    if integral is not None:
        v = [v[k] + integral[k] for k in range(3)]
    return (min(top, max(-top, v[0])), min(top, max(-top, v[1])), min(top, max(-top, v[2])))


def standing_voltage_gain(motor: MotorParams) -> Vec3:
    """Voltage per joint rate that holds a joint at constant speed [V s/rad]:
    back-EMF plus the armature drop of the viscous friction current,
    Kb r + Ra Bm r / Km per joint."""
    return tuple(motor.Kb[k] * motor.gear[k] + motor.Ra[k] * motor.Bm[k] * motor.gear[k]
                 / motor.Km[k] for k in range(3))


def integral_next(state: Vec3, out: ControllerOutput, h: float,
                  p: FuzzyControllerParams) -> Vec3:
    """Integral parts of the voltage after a step of ``h`` [s] from t_n [V].

    Per joint: s + Ki h dq(t_n), except while the command is held at the voltage limit
    in the direction the error pushes it (conditional integration: no wind-up at the
    limit), then s (evaluated by :func:`components.controller_kernel.integral_next`, which
    the controllers' stepper uses).
    """
    (v1, v2, v3), (e1, e2, e3), (k1, k2, k3) = out.v, out.dq_err, p.Ki
    return controller_kernel.integral_next(*state, v1, v2, v3, e1, e2, e3, k1, k2, k3, h,
                                           p.v_max)


class PDController(_Controller):
    """Task-space PD controller through the inverse Jacobian, three joints.

    Parameters
    ----------
    params : PDControllerParams
    """

    kind = "PDController"

    def __init__(self, params: PDControllerParams = None):
        self.params = p = params if params is not None else PDControllerParams()
        self.law = controller_kernel.Law(_lengths(p.dh), _damping(p.singularity),
                                         v_max=p.v_max, kp=tuple(p.Kp), kd=tuple(p.Kd))
        super().__init__()
