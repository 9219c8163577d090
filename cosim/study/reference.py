"""In-process closed loops: the sampled co-simulation loop and the monolithic reference ODE.

Two ways to run the paper's closed loop (plant, controller, trajectory) without FMUs,
straight from ``components``:

* :func:`simulate` reproduces the master's fixed-step exchange exactly (docs/master.md):
  under ``jacobi`` the voltage applied over [t_n, t_n+1] was computed from the plant
  outputs of t_n-1 (one step of delay plus zero-order hold; the first two steps use the
  initial outputs); under ``gauss-seidel`` in the default order (trajectory, plant,
  controller) it was computed from the outputs of t_n (zero-order hold only). The
  plant is integrated by the same RK4 as the ``PumaPlant`` FMU, the controller is the
  same ``components.controllers`` object as in the controller FMUs, so the samples equal
  an FMU run's to rounding (tested). It is the cheap path for parameter studies.
* :func:`monolithic` is the *reference*: the whole loop as one ODE, the controller
  evaluated continuously, v(t) = C(x(t), ref(t)), solved by scipy's stiff ``Radau`` at
  tight tolerance (default rtol 1e-10, atol 1e-12). Against it the co-simulation error
  has the order of the exchange (about 1 in h, from the hold and the delay).

  Scaling state of the adaptive fuzzy controller: a hybrid state. Per joint, A_i is an
  ODE state with dA_i/dt = rho A0 while the joint is *armed* (|dq_i| < threshold_i) and
  A_i < scale_max, else 0; A_i is clipped at scale_max. The crossings |dq_i| = threshold_i
  are located by solve_ivp events; at an upward crossing A_i is reset to A0 and the joint
  disarms, at a downward crossing it arms. Between events the right-hand side is smooth
  except for the kinks of the piecewise-bilinear fuzzy surface. This is the continuous-time
  limit of the discrete mechanism of ``components.scaling`` (reset at once, linear growth,
  clip). A run that would need more than ``max_events`` crossings (an error chattering
  about its threshold) raises :class:`ReferenceSolutionError` instead of crawling; the fixed
  controllers (PD, fuzzy-fixed) need no events. The feed-forward of the extended
  controller is a function of the state; its integral action is not modelled (its
  freeze at the voltage limit is a discontinuity of the right-hand side that keeps the
  stiff solver from stepping at these tolerances): :func:`monolithic` refuses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Sequence

import numpy as np

from puma_cosim.errors import CosimError

from puma_cosim.components import controllers, kinematics, plant, scaling, trajectory
from puma_cosim.components.params import DHParams, MotorParams, PlantParams
from puma_cosim.components.kinematics import jacobian
from puma_cosim.components.task_space import apply, inverse_map

from puma_cosim.study import scenarios
from puma_cosim.master.recorders import interval_for, structured

ALGORITHMS = ("jacobi", "gauss-seidel")
CONTROLLER_FIELDS = ("A0", "Ku", "rate", "mf_width", "v_max", "A2_ratio")
CONTROLLER_SWITCHES = ("feedforward", "integral")
CONTROLLER_VECTORS = ("threshold", "Kp", "Kd", "Ki", "scale_max")
LINK_FIELDS = ("mass", "Ixx", "Iyy", "Izz")      # the plant's, per link 1..6
MOTOR_FIELDS = tuple(f.name for f in fields(MotorParams) if f.name not in ("Tc", "Tc_width"))
TRAJECTORY_FIELDS = ("radius", "rate", "dist_amplitude", "dist_start", "dist_duration")


class ReferenceSolutionError(CosimError):
    """The monolithic reference could not be computed (solver failure, event flood)."""


@dataclass(frozen=True)
class Loop:
    """Everything an in-process closed-loop run needs.

    Parameters
    ----------
    plant : PlantParams
    controller : FuzzyControllerParams or PDControllerParams
    trajectory : CircleTrajectoryParams
    q_start : 3 floats
        Initial joint angles [rad]; the plant starts at rest with zero currents.
    stop : float
        Stop time [s].
    step : float
        Default communication step [s].
    name : str
    """

    plant: PlantParams = field(default_factory=PlantParams)
    controller: object = field(default_factory=controllers.FuzzyControllerParams)
    trajectory: trajectory.CircleTrajectoryParams = field(
        default_factory=trajectory.CircleTrajectoryParams)
    q_start: tuple = field(default_factory=scenarios.start_angles)
    stop: float = scenarios.STOP_TIME
    step: float = scenarios.DEFAULT_STEP
    name: str = ""

    def make_controller(self):
        """A fresh controller object of the loop's parameters."""
        if isinstance(self.controller, controllers.PDControllerParams):
            return controllers.PDController(self.controller)
        return controllers.FuzzyController(self.controller)


def _split(name: str) -> tuple[str, str, int | None]:
    inst, _, var = name.partition(".")
    if "[" in var:
        base, _, rest = var.partition("[")
        return inst, base, int(rest.rstrip("]")) - 1
    return inst, var, None


def _set_vec(vec: Sequence[float] | float, k: int | None, value: float) -> tuple:
    """``vec`` (a scalar stands for three equal values) with element ``k`` set to
    ``value``, or every element if ``k`` is None (the shorthand of
    ``puma_cosim.master.variables.vector_shorthand``)."""
    out = [float(vec)] * 3 if isinstance(vec, (int, float)) else list(vec)
    for i in range(len(out)) if k is None else (k,):
        out[i] = float(value)
    return tuple(out)


def _set_link(links: tuple, var: str, k: int, value: float) -> tuple:
    """``links`` (``LinkInertia`` 1..6) with ``var`` (``mass``, ``Ixx``, ``Iyy``, ``Izz``) of
    link ``k`` (0-based) set to ``value``."""
    link = links[k]
    if var == "mass":
        link = replace(link, mass=float(value))
    else:
        link = replace(link, inertia=_set_vec(link.inertia, "xyz".index(var[1]), value))
    return links[:k] + (link,) + links[k + 1:]


def loop(name: str = "paper-a", controller: str = "fuzzy",
         overrides: dict[str, float] | None = None,
         variant: str = scenarios.DEFAULT_VARIANT, step: float | None = None,
         algorithm: str = "jacobi") -> Loop:
    """The built-in scenario ``name`` with ``controller`` as an in-process :class:`Loop`.

    ``overrides`` uses the FMI names of a co-simulation run (``--set``), e.g.
    ``{"controller.rate": 20, "controller.threshold[1]": 0.01, "plant.Kb[2]": 0.1}``
    (applied after the scenario's parameter ``variant``, puma_cosim.study.scenarios.VARIANTS,
    a step-aware one as derived for ``step`` [s] and ``algorithm``, the loop's step):
    controller ``A0 Ku rate mf_width a2 a3 d3 d4``, ``threshold[k] Kp[k] Kd[k] Ki[k]
    scale_max[k]`` (or without ``[k]`` for all three), plant ``q_start[k]``, the motor
    values ``Ra La Jm Bm Km Kb gear [k]`` and the links' ``mass Ixx Iyy Izz [k]``
    (k = 1..6), trajectory ``radius rate dist_amplitude dist_start dist_duration``.
    """
    spec = scenarios.scenario(name, controller, variant, step, algorithm)
    values = [(f"{inst}.{var}", v) for inst, d in spec.parameters.items() for var, v in d.items()]
    # the overrides after the scenario's values, a whole vector before its elements (an
    # element named as well keeps its own value, as in the master)
    values += sorted((overrides or {}).items(), key=lambda item: "[" in item[0])
    cparams = (controllers.PDControllerParams() if controller == "pd"
               else controllers.FuzzyControllerParams())
    dh, motors, traj = DHParams(), MotorParams(), trajectory.CircleTrajectoryParams()
    links = PlantParams().arm.links
    q_start = list(scenarios.start_angles())
    for key, value in values:
        inst, var, k = _split(key)
        if inst == "controller":
            if var in ("a2", "a3", "d3", "d4"):
                dh = replace(dh, **{var: float(value)})
            elif var in CONTROLLER_VECTORS and hasattr(cparams, var):
                cparams = replace(cparams, **{var: _set_vec(getattr(cparams, var), k, value)})
            elif var in CONTROLLER_SWITCHES and hasattr(cparams, var):
                cparams = replace(cparams, **{var: bool(value)})
            elif var.startswith("ff_") and var[3:] in MOTOR_FIELDS and k is not None:
                ff = cparams.motor
                cparams = replace(cparams, motor=replace(
                    ff, **{var[3:]: _set_vec(getattr(ff, var[3:]), k, value)}))
            elif var in CONTROLLER_FIELDS and hasattr(cparams, var):
                cparams = replace(cparams, **{var: float(value)})
            else:
                raise KeyError(f"unknown controller parameter {key!r}")
        elif inst == "plant":
            if var == "q_start" and k is not None:
                q_start[k] = float(value)
            elif var == "tau_ext" and float(value) == 0.0:
                pass
            elif var in MOTOR_FIELDS and k is not None:
                motors = replace(motors, **{var: _set_vec(getattr(motors, var), k, value)})
            elif var in LINK_FIELDS and k is not None and k < len(links):
                links = _set_link(links, var, k, value)
            else:
                raise KeyError(f"unknown plant parameter {key!r}")
        elif inst == "trajectory" and var in TRAJECTORY_FIELDS:
            traj = replace(traj, **{var: float(value)})
        else:
            raise KeyError(f"unknown parameter {key!r}")
    cparams = replace(cparams, dh=dh)
    arm = replace(PlantParams().arm, links=links)
    return Loop(plant=PlantParams(arm=arm, motors=motors), controller=cparams, trajectory=traj,
                q_start=tuple(q_start), stop=spec.stop_time,
                step=spec.step if step is None else step,
                name=f"{name}-{controller}-{variant}")


def _columns(with_scale: bool) -> list[str]:
    cols = ["time"]
    for base, n in (("trajectory.pos_ref", 3), ("trajectory.vel_ref", 3),
                    ("trajectory.pos_dist", 3), ("plant.q", 3), ("plant.dq", 3),
                    ("plant.i", 3), ("plant.pos", 3), ("plant.vel", 3),
                    ("controller.v", 3), ("controller.dq_err", 3)):
        cols += [f"{base}[{k}]" for k in range(1, n + 1)]
    if with_scale:
        cols += [f"controller.scale[{k}]" for k in (1, 2, 3)]
    return cols


def simulate(lp: Loop, step: float | None = None, algorithm: str = "jacobi",
             stop: float | None = None, interval: int | None = None,
             time_grid: str = "computed") -> np.ndarray:
    """Run the sampled closed loop in process with the master's exchange semantics.

    Parameters
    ----------
    lp : Loop
    step : float
        Communication step h [s] (default ``lp.step``).
    algorithm : {"jacobi", "gauss-seidel"}
        Gauss-Seidel uses the scenarios' default order trajectory, plant, controller.
    stop : float
        Stop time [s] (default ``lp.stop``).
    interval : int
        Record every ``interval``-th step (default: every 1 ms of simulated time).
    time_grid : {"computed", "accumulated"}
        Communication points t_n = n h (this project's master, docs/master.md) or
        t_n+1 = t_n + h summed in floating point (as some masters do): the points
        differ in the last bits, which a sensitive loop amplifies.

    Returns
    -------
    numpy structured array
        Columns named as a co-simulation's results.csv (``time``, ``plant.pos[1]``, ...),
        so ``puma_cosim.study.metrics`` and ``puma_cosim.study.plots`` take it unchanged. A run whose state
        turns non-finite ends at the last finite sample.
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    if time_grid not in ("computed", "accumulated"):
        raise ValueError(f"time_grid must be 'computed' or 'accumulated', got {time_grid!r}")
    accumulate = time_grid == "accumulated"
    h = float(step if step is not None else lp.step)
    t_stop = float(stop if stop is not None else lp.stop)
    n_steps = int(round(t_stop / h))
    interval = interval or interval_for(h)
    pp, tp = lp.plant, lp.trajectory
    ctrl = lp.make_controller().stepper            # the controller FMUs' stepper
    with_scale = isinstance(lp.controller, controllers.FuzzyControllerParams)
    body = plant.stepper(list(lp.q_start) + [0.0] * 6, pp)   # the plant FMU's stepper
    wrist = plant.wrist(pp)
    q, dq, cur, pos, vel = ([0.0] * 3 for _ in range(5))     # the exchanged outputs
    v, dq_err, scale = [0.0] * 3, [0.0] * 3, [0.0] * 3 if with_scale else None
    tau = [0.0] * 3

    def plant_out():
        body.publish(q, dq, cur)
        wrist.publish(q, dq, pos, vel)

    rows: list[list[float]] = []

    def record(t):
        row = [t, *pos_ref, *vel_ref, *dist, *q, *dq, *cur, *pos, *vel, *v, *dq_err]
        if with_scale:
            row += scale
        rows.append(row)

    circle = trajectory.circle(tp)                  # the trajectory FMU's kernel
    pos_ref, vel_ref, dist = [0.0] * 3, [0.0] * 3, [0.0] * 3
    circle.publish(0.0, pos_ref, vel_ref, dist)
    plant_out()
    ctrl.initialize(pos_ref, vel_ref, pos, vel, q, dist)
    ctrl.publish(v, dq_err, scale)   # the controller's published output, held by the plant
    record(0.0)
    jacobi = algorithm == "jacobi"
    t = 0.0
    for n in range(n_steps):
        t = t if accumulate else n * h
        if jacobi:                   # the controller from the outputs of t_n
            ctrl.advance(h, pos_ref, vel_ref, pos, vel, q, dist)
        if not body.advance(v, tau, h, 1):           # NonFiniteError, or the last
            x = plant.step(t, body.state(), h, [*v, *tau], pp)   # finite sample
            if not all(math.isfinite(value) for value in x):
                break
            body.load(x)
        circle.publish(t + h, pos_ref, vel_ref, dist)   # at the trajectory FMU's own
        #                                                 time t_n + h
        plant_out()
        if not jacobi:               # the controller from the outputs of t_n + h
            ctrl.advance(h, pos_ref, vel_ref, pos, vel, q, dist)
        ctrl.publish(v, dq_err, scale)
        if accumulate:
            t += h
        if (n + 1) % interval == 0 or n + 1 == n_steps:
            record(t if accumulate else (n + 1) * h)
    return structured(_columns(with_scale), rows)


# --------------------------------------------------------------------------- monolithic
@dataclass
class ReferenceSolution:
    """The monolithic reference: a dense solution over [0, stop].

    Attributes
    ----------
    pieces : list of scipy OdeSolution
        One per interval between scaling events (one piece for the fixed controllers).
    breaks : list of float
        Start time of each piece, then the stop time.
    nfev : int
        Right-hand-side evaluations.
    events : int
        Scaling events handled (adaptive fuzzy only).
    """

    pieces: list
    breaks: list
    nfev: int = 0
    events: int = 0
    lp: Loop | None = None

    def state(self, t: np.ndarray) -> np.ndarray:
        """Plant state (9 x len(t)) at the times ``t`` (and the scaling states after)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        idx = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, len(self.pieces) - 1)
        n_state = self.pieces[0](self.breaks[0]).shape[0]
        out = np.empty((n_state, len(t)))
        for k, piece in enumerate(self.pieces):
            sel = idx == k
            if np.any(sel):
                out[:, sel] = piece(t[sel])
        return out

    def positions(self, t: np.ndarray) -> np.ndarray:
        """Wrist centre (len(t) x 3) [m] at ``t``."""
        xs = self.state(t)
        dh = self.lp.plant.arm.dh
        return np.array([kinematics.wrist_position(tuple(xs[0:3, k]), dh)
                         for k in range(xs.shape[1])])


def monolithic(lp: Loop, stop: float | None = None, rtol: float = 1e-10,
               atol: float = 1e-12, method: str = "Radau",
               max_events: int = 2000) -> ReferenceSolution:
    """Solve the closed loop as one ODE (continuous controller) with scipy.

    Parameters
    ----------
    lp : Loop
    stop : float
        Stop time [s] (default ``lp.stop``).
    rtol, atol : float
        Solver tolerances (atol on every state: rad, rad/s, A, and the scale).
    method : str
        A ``scipy.integrate.solve_ivp`` method; stiff ``Radau`` by default.
    max_events : int
        Bound on scaling events of the adaptive controller.

    The measurement pulse of scenario B is a discontinuity in time: the integration is
    split at its edges so that the solver never steps across one.
    """
    from scipy.integrate import solve_ivp

    t_stop = float(stop if stop is not None else lp.stop)
    pp, tp = lp.plant, lp.trajectory
    cp = lp.controller
    fuzzy_mode = isinstance(cp, controllers.FuzzyControllerParams)
    adaptive = fuzzy_mode and cp.adaptive and cp.rate > 0.0
    if fuzzy_mode and cp.integral:
        raise ReferenceSolutionError("the monolithic reference does not model integral action "
                             "(controller.integral)")
    ctrl = lp.make_controller()
    fz = ctrl.fuzzy.evaluate if fuzzy_mode else None
    ff_gain = (controllers.standing_voltage_gain(cp.motor)
               if fuzzy_mode and cp.feedforward else None)
    sing, cdh = cp.singularity, cp.dh

    def errors(t, x):
        pos_ref, vel_ref = trajectory.reference(t, tp)
        dist = trajectory.disturbance(t, tp)
        q = tuple(x[0:3])
        pos, vel = plant.outputs(x, pp)
        dx = tuple(pos_ref[k] - (pos[k] + dist[k]) for k in range(3))
        dxdot = tuple(vel_ref[k] - vel[k] for k in range(3))
        m, _, _ = inverse_map(jacobian(q, cdh), sing)
        return apply(m, dx), apply(m, dxdot), (apply(m, vel_ref) if ff_gain else None)

    armed = [False, False, False]
    bounds = scaling.bounds(cp.scaling()) if fuzzy_mode else None

    def rhs(t, y):
        x = y[0:9].tolist()          # the compiled plant takes lists
        e, de, rate = errors(t, x)
        if fuzzy_mode:
            scale = (tuple(min(a, top) for a, top in zip(y[9:12], bounds)) if adaptive
                     else (cp.A0,) * 3)
            v = controllers.fuzzy_voltage(cp, fz, scale, e, de, ff_gain, rate)
        else:
            v = controllers.pd_voltage(cp, e, de)
        dx = list(plant.derivatives(t, x, [*v, 0.0, 0.0, 0.0], pp))
        if adaptive:
            grow = cp.rate * cp.A0
            dx += [grow if armed[i] and y[9 + i] < bounds[i] else 0.0 for i in range(3)]
        return dx

    def make_event(i):
        def ev(t, y):
            e, _, _ = errors(t, y[0:9])
            return abs(e[i]) - cp.threshold[i]
        ev.terminal = True
        return ev

    events = [make_event(i) for i in range(3)] if adaptive else None
    y = list(lp.q_start) + [0.0] * 6
    if adaptive:
        e0, _, _ = errors(0.0, y)
        armed[:] = [abs(e0[i]) < cp.threshold[i] for i in range(3)]
        y += [cp.A0] * 3
    # split at the pulse edges (discontinuities in time)
    edges = [0.0, t_stop]
    if tp.dist_amplitude != 0.0:
        for te in (tp.dist_start, tp.dist_start + tp.dist_duration):
            if 0.0 < te < t_stop:
                edges.append(te)
    edges = sorted(set(edges))
    pieces, breaks, nfev, n_events = [], [], 0, 0
    t0 = 0.0
    seg = 1
    while t0 < t_stop - 1e-15:
        while edges[seg] <= t0 + 1e-15:
            seg += 1
        t1 = edges[seg]
        # evaluate just inside the piece so the pulse edge is on the right side
        if adaptive:
            # an armed joint waits for |e| to rise through its threshold, a disarmed
            # one for |e| to fall through it; the direction that just fired is not
            # watched again, so a restart on the crossing does not re-trigger
            for i, ev in enumerate(events):
                ev.direction = 1.0 if armed[i] else -1.0
        sol = solve_ivp(rhs, (t0, t1), y, method=method, rtol=rtol, atol=atol,
                        dense_output=True, events=events)
        nfev += sol.nfev
        if sol.status < 0:
            raise ReferenceSolutionError(f"solve_ivp failed at t = {sol.t[-1]}: {sol.message}")
        pieces.append(sol.sol)
        breaks.append(t0)
        y = list(sol.y[:, -1])
        if sol.status == 1:                           # a scaling event
            n_events += 1
            if n_events > max_events:
                raise ReferenceSolutionError(f"more than {max_events} scaling events by "
                                     f"t = {sol.t[-1]:.6f} s")
            for i in range(3):
                if sol.t_events[i].size:
                    if armed[i]:                      # rose through: reset, disarm
                        y[9 + i] = cp.A0
                    armed[i] = not armed[i]
            t0 = float(sol.t[-1])
        else:
            t0 = t1
    breaks.append(t_stop)
    return ReferenceSolution(pieces, breaks, nfev, n_events, lp)


def cosim_error(samples: np.ndarray, ref: ReferenceSolution, plant_name: str = "plant"
                ) -> dict[str, float]:
    """Largest and RMS distance [m] of the co-simulation's wrist centre from the reference's,
    over the recorded samples."""
    t = samples["time"]
    pos = np.column_stack([samples[f"{plant_name}.pos[{k}]"] for k in (1, 2, 3)])
    diff = np.linalg.norm(pos - ref.positions(t), axis=1)
    return {"max_m": float(np.max(diff)), "rms_m": float(np.sqrt(np.mean(diff ** 2)))}


def observed_orders(steps: Sequence[float], errors: Sequence[float]) -> tuple[list[float], float]:
    """Local orders log(e_k / e_k+1) / log(h_k / h_k+1) and the least-squares slope of
    log e over log h."""
    h = np.log(np.asarray(steps, float))
    e = np.log(np.asarray(errors, float))
    local = [float((e[k] - e[k + 1]) / (h[k] - h[k + 1])) for k in range(len(h) - 1)]
    slope = float(np.polyfit(h, e, 1)[0]) if len(h) > 1 else float("nan")
    return local, slope
