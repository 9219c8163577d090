"""The paper's scenarios A and B (section 5) as co-simulation systems.

Three instances: ``trajectory`` (CircleTrajectory), ``controller``
(FuzzyController or PDController) and ``plant`` (PumaPlant), wired per
shared/DESIGN.md. The plant starts at rest with the wrist centre at
[0.0097, 0.15, 0.42] m on the IK branch shoulder "left", elbow "up" (r < 0:
the branch on which the arm then tracks the circle with r = -0.137 m; see
docs/model.md for the singularity next to the start point).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from components.kinematics import inverse_kinematics
from components.params import DHParams
from components.scaling import PAPER_THRESHOLD

from .ssp import Connection, DefaultExperiment, System

START_POSITION = (0.0097, 0.15, 0.42)      # m, paper section 5
START_BRANCH = ("left", "up")
STOP_TIME = 2.0                            # s, one turn of the circle
DEFAULT_STEP = 1e-4                        # s, communication step
CONTROLLERS = {"fuzzy": "FuzzyController", "fuzzy-fixed": "FuzzyController",
               "pd": "PDController"}

# Named parameter sets of the fuzzy controllers (docs/reproduction.md). The FMU's own
# defaults (components.controllers.FuzzyControllerParams) are the paper's values
# (``paper-literal``: universe w = 1, the paper's thresholds, rate 5 1/s, bound 30);
# the scenarios run ``tuned`` unless told otherwise: the set chosen by the study in
# docs/reproduction.md (w = 0.2, thresholds 30 x the paper's, rate 10 1/s, bound 150).
VARIANTS: dict[str, dict[str, float]] = {
    "paper-literal": {},
    "tuned": {"mf_width": 0.2, "rate": 10.0, "scale_max": 150.0,
              **{f"threshold[{k + 1}]": 30 * t for k, t in enumerate(PAPER_THRESHOLD)}},
}
DEFAULT_VARIANT = "tuned"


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


def scenario(name: str, controller: str = "fuzzy", variant: str = DEFAULT_VARIANT) -> Scenario:
    """The built-in scenario ``paper-a`` or ``paper-b`` with ``controller``
    (``fuzzy``, ``fuzzy-fixed`` or ``pd``); a fuzzy controller gets the parameter set
    ``variant`` (:data:`VARIANTS`; fuzzy-fixed keeps its rate at 0)."""
    if variant not in VARIANTS:
        raise KeyError(f"unknown variant {variant!r}; one of {', '.join(VARIANTS)}")
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r}; built-in: {', '.join(SCENARIOS)}")
    if controller not in CONTROLLERS:
        raise KeyError(f"unknown controller {controller!r}; one of {', '.join(CONTROLLERS)}")
    parameters = {"plant": {**_vector("q_start", start_angles()),
                            **_vector("tau_ext", (0.0, 0.0, 0.0))}, "controller": {},
                  "trajectory": {}}
    if controller in ("fuzzy", "fuzzy-fixed"):
        parameters["controller"].update(VARIANTS[variant])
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
        connections=_wiring(), parameters=parameters)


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
