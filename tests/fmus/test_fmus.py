"""The project's FMUs as real FMI 2.0 binaries: conformance, equality with the
in-process components, complete state save/restore, reset, call discipline, bad input.

Every FMU is compared with the component it wraps, stepped the same way, to 1e-12
(relative to the larger of 1 and the value's magnitude); in practice they agree
to the last bit, since the same Python code runs on both sides.
"""

import dataclasses
import math
import subprocess
import sys
import textwrap

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error
from fmpy.validation import validate_fmu

from puma_cosim.components import controllers, integrators, kinematics, plant, trajectory
from puma_cosim.components.params import DHParams, PlantParams
from puma_cosim.study.scenarios import start_angles

MODELS = ("PumaPlant", "FuzzyController", "PDController", "CircleTrajectory")
V3 = lambda name: [f"{name}[{k}]" for k in (1, 2, 3)]  # noqa: E731
PLANT_OUT = V3("q") + V3("dq") + V3("i") + V3("pos") + V3("vel")
CONTROLLER_IN = V3("pos_ref") + V3("vel_ref") + V3("pos") + V3("vel") + V3("q") + V3("pos_dist")


def close(a, b, tol=1e-12) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return bool(np.all(np.abs(a - b) <= tol * np.maximum(1.0, np.abs(b))))


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validation_finds_no_problem(project_fmus, model):
    assert validate_fmu(str(project_fmus[model])) == []


@pytest.mark.parametrize("model", MODELS)
def test_every_variable_has_a_description_and_every_real_a_defined_unit(project_fmus, model):
    md = fmpy.read_model_description(str(project_fmus[model]))
    defined = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in defined, v.name
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.initialUnknowns] == outputs
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_interface_names_follow_the_design(project_fmus):
    names = {m: {v.name for v in fmpy.read_model_description(str(p)).modelVariables}
             for m, p in project_fmus.items()}
    links = [f"{name}[{k}]" for name in ("mass", "Ixx", "Iyy", "Izz") for k in range(1, 7)]
    assert set(PLANT_OUT + V3("v") + V3("tau_ext") + V3("q_start") + links) <= names["PumaPlant"]
    assert set(CONTROLLER_IN + V3("v") + V3("scale") + V3("dq_err") + V3("threshold")
               + V3("scale_max") + ["A0", "Ku", "rate", "mf_width", "a2", "a3", "d3", "d4"]
               ) <= names["FuzzyController"]
    assert set(V3("v") + V3("dq_err") + V3("Kp") + V3("Kd")) <= names["PDController"]
    assert set(V3("pos_ref") + V3("vel_ref") + V3("pos_dist")) <= names["CircleTrajectory"]


def test_plant_equals_the_in_process_integration(instance):
    q0, h, n, substeps = start_angles(), 1e-3, 300, 3
    fmu = instance("PumaPlant", {**dict(zip(V3("q_start"), q0)), "substeps": substeps})
    p, x = PlantParams(), list(q0) + [0.0] * 6
    assert close(fmu.get(PLANT_OUT[:9]), x)
    for k in range(n):
        t = k * h
        u = [30 * math.sin(7 * t), -20 * math.cos(3 * t), 10.0, 0.5, -0.2, 0.1 * t]
        fmu.set(dict(zip(V3("v") + V3("tau_ext"), u)))
        fmu.slave.doStep(t, h)
        x = integrators.integrate(plant.derivatives, t, x, h, u, p, substeps)
        pos, vel = plant.outputs(x, p)
        assert close(fmu.get(PLANT_OUT), list(x) + list(pos) + list(vel)), k
    assert max(abs(a) for a in x[3:6]) > 0.1  # the arm really moved


def _controller_inputs(k: int, h: float, dh: DHParams) -> list[float]:
    """A smooth, finite input sequence: the arm near the start, the circle as reference."""
    t = k * h
    q = [a + 0.05 * math.sin((j + 1) * 5 * t) for j, a in enumerate(start_angles())]
    dq = [0.25 * (j + 1) * math.cos((j + 1) * 5 * t) for j in range(3)]
    pos_ref, vel_ref = trajectory.reference(t)
    pos = kinematics.wrist_position(q, dh)
    vel = kinematics.wrist_velocity(q, dq, dh)
    dist = (0.005 if 0.1 <= t < 0.15 else 0.0, 0.0, 0.0)
    return [*pos_ref, *vel_ref, *pos, *vel, *q, *dist]


@pytest.mark.parametrize("model", ["FuzzyController", "FuzzyExtended", "PDController"])
def test_controller_equals_the_in_process_component(instance, model):
    h, n = 1e-3, 300
    if model == "FuzzyExtended":
        # the switches beyond the paper, set through FMI like any other start value
        start = {"feedforward": True, "integral": True, "Ki[1]": 500.0, "Ki[3]": 2000.0,
                 "A2_ratio": 0.05, "ff_Kb[2]": 0.15, "ff_gear[1]": 60.0, "v_max": 40.0,
                 "threshold[1]": 0.2, "threshold[2]": 0.2, "threshold[3]": 0.2}
        from puma_cosim.components.params import MotorParams
        motor = MotorParams()
        params = controllers.FuzzyControllerParams(
            feedforward=True, integral=True, Ki=(500.0, 0.0, 2000.0), A2_ratio=0.05,
            v_max=40.0, threshold=(0.2, 0.2, 0.2),
            motor=dataclasses.replace(motor, Kb=(motor.Kb[0], 0.15, motor.Kb[2]),
                                      gear=(60.0, *motor.gear[1:])))
        reference = controllers.FuzzyController(params)
        names = V3("v") + V3("scale") + V3("dq_err")
        model = "FuzzyController"
    elif model == "FuzzyController":
        # thresholds that engage the mechanism, so growth, bound and reset are all exercised
        # and one bound per joint
        start = {"rate": 40.0, "scale_max[1]": 25.0, "scale_max[2]": 14.0,
                 "scale_max[3]": 31.0, "threshold[1]": 0.2,
                 "threshold[2]": 0.2, "threshold[3]": 0.2, "d3": 0.2}
        params = controllers.FuzzyControllerParams(
            rate=40.0, scale_max=(25.0, 14.0, 31.0), threshold=(0.2, 0.2, 0.2),
            dh=DHParams(d3=0.2))
        reference = controllers.FuzzyController(params)
        names = V3("v") + V3("scale") + V3("dq_err")
    else:
        start = {"Kp[1]": 300.0, "Kd[3]": 15.0, "a2": 0.3}
        default = controllers.PDControllerParams()
        reference = controllers.PDController(controllers.PDControllerParams(
            Kp=(300.0, *default.Kp[1:]), Kd=(*default.Kd[:2], 15.0), dh=DHParams(a2=0.3)))
        names = V3("v") + V3("dq_err")
        params = None
    fmu = instance(model, initialize=False)
    fmu.slave.setupExperiment(startTime=0.0)
    fmu.slave.enterInitializationMode()
    fmu.set({**start, **dict(zip(CONTROLLER_IN, _controller_inputs(0, h, DHParams())))})
    fmu.slave.exitInitializationMode()
    out = reference.initialize(*np.reshape(_controller_inputs(0, h, DHParams()), (6, 3)))
    pick = lambda o: list(o.v) + (list(o.scale) if o.scale else []) + list(o.dq_err)  # noqa
    assert close(fmu.get(names), pick(out))
    scales = set()
    for k in range(n):
        u = _controller_inputs(k, h, DHParams())
        fmu.set(dict(zip(CONTROLLER_IN, u)))
        fmu.slave.doStep(k * h, h)
        out = reference.step(h, *np.reshape(u, (6, 3)))
        assert close(fmu.get(names), pick(out)), k
        scales.update(out.scale or ())
    if model == "FuzzyController" and not params.integral:
        # reset, the bounds of joints 2 and 3 and growth seen
        assert {10.0, 14.0, 31.0} <= scales and len(scales) > 10
    if params is not None and params.integral:
        assert any(abs(x) > 1e-3 for x in reference.integral_state)   # it did integrate


def test_trajectory_outputs_the_reference_at_the_end_of_each_step(instance):
    h, n = 1e-2, 200
    fmu = instance("CircleTrajectory", {"dist_amplitude": 0.005, "radius": 0.2,
                                        "centre[3]": 0.5})
    p = trajectory.CircleTrajectoryParams(radius=0.2, centre=(0.0, 0.0, 0.5),
                                          dist_amplitude=0.005)
    names = V3("pos_ref") + V3("vel_ref") + V3("pos_dist")
    pulses = 0
    for k in range(n):
        fmu.slave.doStep(k * h, h)
        pos, vel = trajectory.reference(k * h + h, p)
        dist = trajectory.disturbance(k * h + h, p)
        assert close(fmu.get(names), [*pos, *vel, *dist]), k
        pulses += dist[0] > 0
    assert pulses == 10      # [1.2, 1.3) at h = 10 ms


def _drive(fmu, model: str, t0: float, h: float, n: int) -> list[list[float]]:
    """Step ``n`` times from t0 with inputs that depend on time; all outputs per step."""
    outputs = [v.name for v in fmu.md.modelVariables if v.causality == "output"]
    inputs = [v.name for v in fmu.md.modelVariables if v.causality == "input"]
    rows = []
    for k in range(n):
        t = t0 + k * h
        if model == "PumaPlant":
            fmu.set({"v[1]": 20 * math.sin(9 * t), "v[2]": 5.0, "tau_ext[3]": 0.3})
        elif inputs:
            fmu.set(dict(zip(CONTROLLER_IN, _controller_inputs(round(t / h), h, DHParams()))))
        fmu.slave.doStep(t, h)
        rows.append(fmu.get(outputs))
    return rows


FAST_SCALING = {"rate": 40.0, "threshold[1]": 0.3, "threshold[2]": 0.3, "threshold[3]": 0.3}


@pytest.mark.parametrize("model", MODELS)
def test_save_step_restore_step_gives_identical_outputs(instance, model):
    starts = FAST_SCALING if model == "FuzzyController" else {}
    fmu, h = instance(model, starts), 1e-3
    _drive(fmu, model, 0.0, h, 40)
    state = fmu.slave.getFMUstate()
    first = _drive(fmu, model, 40 * h, h, 60)
    fmu.slave.setFMUstate(state)
    again = _drive(fmu, model, 40 * h, h, 60)
    assert first == again
    serialized = fmu.slave.serializeFMUstate(state)
    fmu.slave.freeFMUstate(state)
    fmu.slave.setFMUstate(fmu.slave.deSerializeFMUstate(serialized))
    assert _drive(fmu, model, 40 * h, h, 60) == first
    if model == "FuzzyController":
        assert len({round(r[3], 9) for r in first}) > 5  # the scaling state did change


@pytest.mark.parametrize("model", MODELS)
def test_reset_gives_a_fresh_instance(instance, model):
    h = 1e-3
    fresh = instance(model)
    expected = _drive(fresh, model, 0.0, h, 30)
    used = instance(model, FAST_SCALING if model == "FuzzyController" else {"q_start[2]": 0.3}
                    if model == "PumaPlant" else {})
    _drive(used, model, 0.0, h, 30)
    used.slave.reset()
    used.start()
    assert _drive(used, model, 0.0, h, 30) == expected


@pytest.mark.parametrize("model", MODELS)
def test_wrong_do_steps_are_refused_with_a_message(instance, model):
    """The native shim refuses wrong doSteps with fmi2Error (status 3) and a message naming
    the function, the instance and the values; fmi2SetFMUstate leaves the error state."""
    def refused(fmu, t, h, words):
        fmu.log.clear()
        with pytest.raises(FMICallException) as info:
            fmu.slave.doStep(t, h)
        assert "status 3" in str(info.value)                 # fmi2Error
        assert any(words in text and "fmi2DoStep" in text and f"'{fmu.name}'" in text
                   for _, text in fmu.log), fmu.log
        with pytest.raises(FMICallException, match="status 3"):   # now in the error state
            fmu.slave.doStep(t, 1e-3)

    early = instance(model, initialize=False)
    early.name = early.slave.instanceName
    refused(early, 0.0, 1e-3, "before the initialization mode was left")
    fmu = instance(model)
    fmu.name = fmu.slave.instanceName
    start = fmu.slave.getFMUstate()
    refused(fmu, 0.0, 0.0, "h = 0 must be positive")
    fmu.slave.setFMUstate(start)                              # leaves the error state
    refused(fmu, 0.0, -1e-3, "h = -0.001 must be positive")
    fmu.slave.setFMUstate(start)
    refused(fmu, 0.5, 1e-3, "t = 0.5 differs from the FMU's own time 0")
    fmu.slave.setFMUstate(start)
    fmu.slave.doStep(0.0, 1e-3)                               # usable again
    after_one = fmu.slave.getFMUstate()
    refused(fmu, 0.0, 1e-3, "t = 0 differs from the FMU's own time 0.001")
    fmu.slave.setFMUstate(after_one)
    fmu.slave.terminate()
    refused(fmu, 1e-3, 1e-3, "after fmi2Terminate")
    fmu.slave.setFMUstate(start)                              # the time is restored with the state
    fmu.slave.doStep(0.0, 1e-3)
    for state in (start, after_one):
        fmu.slave.freeFMUstate(state)


def refused_with_error(fmu, t: float, h: float = 1e-3) -> None:
    """fmi2DoStep(t, h) answers fmi2Error: no retry of the step could succeed."""
    with pytest.raises(FMICallException) as caught:
        fmu.slave.doStep(t, h)
    assert caught.value.status == fmi2Error


def test_non_finite_plant_input_is_refused_named_and_the_state_can_be_restored(instance):
    fmu = instance("PumaPlant", dict(zip(V3("q_start"), start_angles())))
    fmu.slave.doStep(0.0, 1e-3)
    before, saved = fmu.get(PLANT_OUT), fmu.slave.getFMUstate()
    fmu.set({"v[2]": math.nan})
    refused_with_error(fmu, 1e-3)
    assert any("v[2]" in text and "t = 0.001" in text for _, text in fmu.log), fmu.log
    assert fmu.get(PLANT_OUT) == before          # getters still answer, the state kept
    fmu.slave.setFMUstate(saved)                 # FMI 2.0.5 2.1.3: restart from a state
    fmu.set({"v[2]": 0.0, "tau_ext[1]": math.inf})
    refused_with_error(fmu, 1e-3)
    assert any("tau_ext[1]" in text for _, text in fmu.log)
    fmu.slave.setFMUstate(saved)
    fmu.set({"tau_ext[1]": 0.0})
    fmu.slave.doStep(1e-3, 1e-3)
    fmu.slave.freeFMUstate(saved)


def test_plant_state_that_blows_up_is_refused(instance):
    fmu = instance("PumaPlant", {"La[1]": 1e-12})    # electrically far too stiff for RK4
    fmu.set({"v[1]": 50.0})
    k = 0
    while k < 100:                                     # |1 - h Ra/La| ~ 1e9 per step
        try:
            fmu.slave.doStep(k * 1e-3, 1e-3)
        except FMICallException as refused:
            assert refused.status == fmi2Error
            break
        k += 1
    assert 0 < k < 100
    assert any("non-finite" in text for _, text in fmu.log), fmu.log
    assert all(math.isfinite(v) for v in fmu.get(PLANT_OUT))


def test_non_finite_controller_input_is_refused_and_named(instance):
    fmu = instance("FuzzyController")
    fmu.set(dict(zip(CONTROLLER_IN, _controller_inputs(0, 1e-3, DHParams()))))
    fmu.slave.doStep(0.0, 1e-3)
    before = fmu.get(V3("v"))
    fmu.set({"pos[2]": math.nan})
    refused_with_error(fmu, 1e-3)
    assert any("pos[2]" in text and "nan" in text for _, text in fmu.log), fmu.log
    assert fmu.get(V3("v")) == before


def test_status_queries_answer_as_fmi_2_0_5_says(instance):
    """fmi2LastSuccessfulTime and fmi2Terminated are answered; a status the FMU cannot
    give is fmi2Discard (section 2.1.3), the instance staying usable."""
    from ctypes import byref, c_int

    from fmpy.fmi2 import fmi2DoStepStatus, fmi2LastSuccessfulTime, fmi2Terminated

    fmu = instance("CircleTrajectory")
    fmu.slave.doStep(0.0, 1e-3)
    assert fmu.slave.getRealStatus(fmi2LastSuccessfulTime) == 1e-3
    assert not fmu.slave.getBooleanStatus(fmi2Terminated)
    with pytest.raises(FMICallException) as caught:
        fmu.slave.fmi2GetStatus(fmu.slave.component, fmi2DoStepStatus, byref(c_int()))
    assert caught.value.status == 2
    assert any("status kind 0 is not available" in text for _, text in fmu.log)
    fmu.slave.doStep(1e-3, 1e-3)                       # still initialized


@pytest.mark.parametrize("model, variable", [("PumaPlant", "v[1]"),
                                             ("FuzzyController", "pos[1]")])
def test_a_nan_input_stops_fmpys_simulate_fmu_with_the_message(project_fmus, model, variable):
    """fmpy retries a discarded step that does not ask to terminate, for ever; our
    refusal is fmi2Error, so it stops at once and says why (in a subprocess, timed)."""
    code = textwrap.dedent(f"""
        import numpy as np, fmpy
        signal = np.array([(0.0, 0.0), (0.0045, 0.0), (0.0046, np.nan), (1.0, np.nan)],
                          dtype=[("time", float), ("{variable}", float)])
        fmpy.simulate_fmu({str(project_fmus[model])!r}, stop_time=0.02, step_size=1e-3,
                          input=signal, output=["{'q[1]' if model == 'PumaPlant' else 'v[1]'}"],
                          logger=lambda c, name, status, category, message:
                              print("LOG", status, message.decode()))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode != 0
    assert "fmi2DoStep failed with status 3" in proc.stderr, proc.stderr[-2000:]
    assert f"LOG 3 input {variable} is nan at t = " in proc.stdout, proc.stdout[-2000:]
    assert proc.stdout.count(f"input {variable} is nan") == 1


def test_plant_runs_in_fmpy_simulate_fmu(project_fmus):
    q0 = start_angles()
    result = fmpy.simulate_fmu(
        str(project_fmus["PumaPlant"]), stop_time=0.2, step_size=1e-3, output_interval=1e-3,
        start_values={**dict(zip(V3("q_start"), q0)), "v[2]": 5.0}, output=["q[2]", "pos[3]"])
    assert len(result) == 201 and result["q[2]"][0] == pytest.approx(q0[1], abs=1e-15)
    assert result["q[2]"][-1] > q0[1]


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_runs_in_libcosim(project_fmus, model):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    execution = CosimExecution.from_step_size(step_size=int(1e6))   # 1 ms in ns
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(project_fmus[model]),
                                                      instance_name="x"))
    assert index == 0
    assert execution.simulate_until(target_time=int(5e7))           # 50 steps
    assert execution.status().current_time == int(5e7)
