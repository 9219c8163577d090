"""The paper's scenarios A and B (section 5) as co-simulation systems.

Three instances: ``trajectory`` (CircleTrajectory), ``controller``
(FuzzyController or PDController) and ``plant`` (PumaPlant), each input
wired to the output of the same name (``pos_ref``, ``vel_ref``, ``pos_dist`` of the
trajectory, ``pos``, ``vel``, ``q`` of the plant into the controller, its ``v`` into
the plant). The plant starts at rest with the wrist centre at
[0.0097, 0.15, 0.42] m on the IK branch shoulder "left", elbow "up" (r < 0:
the branch on which the arm then tracks the circle with r = -0.137 m; see
docs/model.md for the singularity next to the start point).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from puma_cosim.components.kinematics import inverse_kinematics
from puma_cosim.components.params import DHParams
from puma_cosim.components.scaling import PAPER_THRESHOLD

from puma_cosim.master.ssp import Connection, DefaultExperiment, System

START_POSITION = (0.0097, 0.15, 0.42)      # m, paper section 5
START_BRANCH = ("left", "up")
STOP_TIME = 2.0                            # s, one turn of the circle
DEFAULT_STEP = 1e-4                        # s, communication step
CONTROLLERS = {"fuzzy": "FuzzyController", "fuzzy-fixed": "FuzzyController",
               "pd": "PDController"}

def _per_joint(name: str, values) -> dict[str, float]:
    return {f"{name}[{k + 1}]": float(v) for k, v in enumerate(values)}


@dataclass(frozen=True)
class ParameterSet:
    """A named parameter set of the fuzzy controller (``--variant``).

    ``values`` are FMU start values on top of the FMU's defaults (the paper's values,
    ``components.controllers.FuzzyControllerParams``); a set of a ``family`` (``calm``,
    ``extended``) takes them from the table of sets derived for the run's step and
    algorithm instead (``puma_cosim.study.set_table``, :meth:`for_run`). ``chatters``
    says where the set drives the voltages into a limit cycle (None: calm at h = 0.1 ms
    and 1 ms under both algorithms, in A and B; docs/reproduction.md measures every set).
    """

    name: str
    description: str
    values: dict[str, float | bool] = field(default_factory=dict)
    chatters: str | None = None
    family: str | None = None

    @property
    def label(self) -> str:
        """The name, marked when the set chatters."""
        return self.name + (f" (chattering {self.chatters})" if self.chatters else "")

    def for_run(self, step: float | None = None, algorithm: str = "jacobi"
                ) -> tuple[dict[str, float | bool], str | None]:
        """(the start values for a run at ``step`` [s] (None: :data:`DEFAULT_STEP`) under
        ``algorithm``, what they were derived for: None for a fixed set)."""
        if self.family is None:
            return dict(self.values), None
        from puma_cosim.study import set_table

        choice = set_table.lookup(DEFAULT_STEP if step is None else step, algorithm)
        return choice.sets.values(self.family), choice.describe()


# The derived values of puma_cosim.study.fuzzy_design (tests/study/test_fuzzy_design.py keeps
# them equal), the calm-1ms and extended-1ms sets (the default sets before the sets were
# derived per step and joint): A2/A1 = 33 ms (E12) maximises the scaling range that keeps
# 6 dB and 30 deg of margin at h = 1 ms under Jacobi; the bound is that range's end; Ki
# puts the integral corner at a quarter of each joint's crossover at A0; the calm set's
# thresholds are twice the joint errors that hold the circle's standing voltages at A0.
DESIGN_RATIO = 0.033             # s, A2/A1
DESIGN_SCALE_MAX = 29.2          # 1/rad
DESIGN_KI = (12000.0, 9600.0, 19300.0)         # V/(rad s)
DESIGN_THRESHOLD = (0.128, 0.00259, 0.00226)   # rad

VARIANTS: dict[str, ParameterSet] = {s.name: s for s in (
    ParameterSet(
        "calm", "the paper's control law with A2/A1, a bound per joint, the growth rate and "
        "the thresholds derived from the sampled loops' margins for the run's step and "
        "algorithm (puma_cosim.study.step_sets)", family="calm"),
    ParameterSet(
        "extended", "beyond the paper: the calm set's scaling with feed-forward of the "
        "standing voltage and integral action, the paper's thresholds; derived for the "
        "run's step and algorithm", family="extended"),
    ParameterSet(
        "calm-1ms", "the former default calm set: derived once for the worst case "
        "h = 1 ms under Jacobi, one bound for all joints, used at every step "
        "(puma_cosim.study.fuzzy_design)",
        {"A2_ratio": DESIGN_RATIO, **_per_joint("scale_max", (DESIGN_SCALE_MAX,) * 3),
         **_per_joint("threshold", DESIGN_THRESHOLD)}),
    ParameterSet(
        "extended-1ms", "the former extended set: calm-1ms's scaling with feed-forward and "
        "integral action, the paper's thresholds",
        {"A2_ratio": DESIGN_RATIO, **_per_joint("scale_max", (DESIGN_SCALE_MAX,) * 3),
         "feedforward": True, "integral": True, **_per_joint("Ki", DESIGN_KI)}),
    ParameterSet("paper-literal", "the FMU defaults: the paper's values (A1 = A2)",
                 chatters="at h = 1 ms under Jacobi"),
    ParameterSet(
        "tuned", "the former default: w = 0.2, thresholds 30 x the paper's, rate 10 1/s, "
        "bound 150 (A1 = A2)",
        {"mf_width": 0.2, "rate": 10.0, **_per_joint("scale_max", (150.0,) * 3),
         **_per_joint("threshold", (30 * t for t in PAPER_THRESHOLD))},
        chatters="at every step and algorithm"),
)}
DEFAULT_VARIANT = "calm"


@dataclass(frozen=True)
class Scenario:
    """A built-in system: instances, connections and start values."""

    name: str
    description: str
    components: dict[str, str]                       # instance -> model name
    connections: tuple[tuple[str, str, str, str], ...]  # (src inst, var, dst inst, var)
    parameters: dict[str, dict[str, float]] = field(default_factory=dict)
    stop_time: float = STOP_TIME
    step: float = DEFAULT_STEP
    variant_basis: str | None = None     # what a step-aware set was derived for


def _vector(name: str, values) -> dict[str, float]:
    return {f"{name}[{k + 1}]": float(v) for k, v in enumerate(values)}


def _wiring() -> tuple[tuple[str, str, str, str], ...]:
    wires = []
    for k in (1, 2, 3):
        wires += [("trajectory", f"pos_ref[{k}]", "controller", f"pos_ref[{k}]"),
                  ("trajectory", f"vel_ref[{k}]", "controller", f"vel_ref[{k}]"),
                  ("trajectory", f"pos_dist[{k}]", "controller", f"pos_dist[{k}]"),
                  ("plant", f"pos[{k}]", "controller", f"pos[{k}]"),
                  ("plant", f"vel[{k}]", "controller", f"vel[{k}]"),
                  ("plant", f"q[{k}]", "controller", f"q[{k}]"),
                  ("controller", f"v[{k}]", "plant", f"v[{k}]")]
    return tuple(wires)


def start_angles() -> tuple[float, float, float]:
    """q_start [rad]: the paper's start position on :data:`START_BRANCH`."""
    return inverse_kinematics(START_POSITION, DHParams(), *START_BRANCH)


def scenario(name: str, controller: str = "fuzzy", variant: str = DEFAULT_VARIANT,
             step: float | None = None, algorithm: str = "jacobi") -> Scenario:
    """The built-in scenario ``paper-a`` or ``paper-b`` with ``controller``
    (``fuzzy``, ``fuzzy-fixed`` or ``pd``); a fuzzy controller gets the parameter set
    ``variant`` (:data:`VARIANTS`; fuzzy-fixed keeps its rate at 0), a step-aware one
    as derived for the run's ``step`` [s] (None: the scenario's, :data:`DEFAULT_STEP`)
    and ``algorithm``."""
    if variant not in VARIANTS:
        raise KeyError(f"unknown variant {variant!r}; one of {', '.join(VARIANTS)}")
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r}; built-in: {', '.join(SCENARIOS)}")
    if controller not in CONTROLLERS:
        raise KeyError(f"unknown controller {controller!r}; one of {', '.join(CONTROLLERS)}")
    parameters = {"plant": {**_vector("q_start", start_angles()),
                            **_vector("tau_ext", (0.0, 0.0, 0.0))}, "controller": {},
                  "trajectory": {}}
    basis = None
    if controller in ("fuzzy", "fuzzy-fixed"):
        values, basis = VARIANTS[variant].for_run(step, algorithm)
        parameters["controller"].update(values)
    if controller == "fuzzy-fixed":
        parameters["controller"]["rate"] = 0.0
    description = SCENARIOS[name]
    if name == "paper-b":
        dh = DHParams()
        parameters["controller"].update(a2=0.5 * dh.a2, a3=0.8 * dh.a3, d3=1.4 * dh.d3)
        parameters["trajectory"].update(dist_amplitude=0.005, dist_start=1.2,
                                        dist_duration=0.1)
    return Scenario(
        name=name, description=f"{description}; controller {controller}",
        components={"trajectory": "CircleTrajectory", "plant": "PumaPlant",
                    "controller": CONTROLLERS[controller]},
        connections=_wiring(), parameters=parameters, variant_basis=basis)


SCENARIOS = {
    "paper-a": "paper scenario A: exact kinematics in the controller, no disturbance",
    "paper-b": ("paper scenario B: controller kinematics 0.5 a2, 0.8 a3, 1.4 d3; "
                "+5 mm pulse on the measured x during [1.2, 1.3) s"),
}


def system(spec: Scenario, fmu_dir: Path) -> System:
    """``spec`` as an SSP system over the FMUs ``fmu_dir/<model>.fmu``."""
    fmu_dir = Path(fmu_dir)
    return System(
        components={name: fmu_dir / f"{model}.fmu" for name, model in spec.components.items()},
        connections=tuple(Connection(*wire) for wire in spec.connections),
        parameters={k: v for k, v in spec.parameters.items() if v},
        default_experiment=DefaultExperiment(0.0, spec.stop_time, spec.step),
        name=spec.name)
