"""An FMU that asks to end the simulation, with the C StatusFmu (tests/fault_fmus).

FMI 2.0.5 section 4.2.3: a doStep answering fmi2Discard, then
``fmi2GetBooleanStatus(fmi2Terminated)`` = true, ends the simulation at
``fmi2LastSuccessfulTime``. StatusFmu does so in its first step from t >= ``end_at``,
ending at the step's end (``end_point`` "step end") or inside it ("inside the step").
The run ends normally (status ``ended``, exit 0) with the last point recorded; fmpy's
``simulate_fmu`` is the reference for a single FMU. The exchange around the end, for
several FMUs under both algorithms, is derived by hand in tests/master/test_exchange.py.
"""
import json
import subprocess
import sys

import fmpy
import numpy as np
import pytest

from puma_cosim.master import RunStatus, Simulation, System
from puma_cosim.master.recorders import Recorder, read_results
from puma_cosim.master.ssp import read_ssp, write_ssp
from puma_cosim.master.validate import validate

QUIET = dict(log=lambda *args: None)


def test_the_run_ends_where_fmpy_ends_it_with_the_same_rows(status_fmu, tmp_path):
    """Stair-like: h = 0.2, the step from t = 1.0 is the last; fmpy records 1.2 too."""
    rec = Recorder(tmp_path / "results.csv")
    result = Simulation(System({"st": status_fmu}, parameters={"st": {"end_at": 0.9}}),
                        0.2, 2.0, observers=[rec], **QUIET).run()
    assert result.status is RunStatus.ENDED and result.ok and result.ended_by == "st"
    assert result.steps == 6 and result.time == 6 * 0.2
    ours = read_results(rec.path)
    theirs = fmpy.simulate_fmu(str(status_fmu), stop_time=2.0, step_size=0.2,
                               output_interval=0.2, start_values={"end_at": 0.9},
                               output=["y"])
    assert np.array_equal(ours["time"], theirs["time"])
    assert np.array_equal(ours["st.y"], theirs["y"])
    assert ours["time"][-1] == 6 * 0.2


def test_an_end_inside_the_step_keeps_the_results_at_the_step_start(status_fmu, tmp_path):
    """``end_point`` given by its item name, as SSP 1.0 writes Enumeration values."""
    rec = Recorder(tmp_path / "results.csv")
    system = System({"st": status_fmu},
                    parameters={"st": {"end_at": 0.9, "end_point": "inside the step"}})
    result = Simulation(system, 0.2, 2.0, observers=[rec], **QUIET).run()
    assert result.status is RunStatus.ENDED and result.time == 5 * 0.2
    assert "ended the simulation at t=1.1 inside the step from t=1.0" in result.message
    assert read_results(rec.path)["time"][-1] == 5 * 0.2


def test_the_cli_ends_with_exit_0_and_says_who_ended_the_run(status_fmu, tmp_path):
    ssp = write_ssp(System({"st": status_fmu}, parameters={"st": {"end_at": 0.9}}),
                    tmp_path / "stair.ssp")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "puma_cosim.cli", "run", str(ssp), "--step", "0.2",
                           "--stop", "2", "--output-interval", "0.2", "--no-figures",
                           "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "instance 'st' ended the simulation at t=1.2" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ended" and summary["ended_by"] == "st"
    assert summary["time_reached_s"] == 6 * 0.2
    assert list(read_results(out / "results.csv")["time"])[-1] == 6 * 0.2


# ----------------------------------------------------------------------------- SSP 1.0 values
def test_enumeration_values_are_item_names_and_round_trip_through_ssp(status_fmu, tmp_path):
    system = System({"st": status_fmu}, parameters={"st": {"end_point": "inside the step"}})
    back = read_ssp(write_ssp(system, tmp_path / "e.ssp"), tmp_path / "unpacked")
    assert back.parameters == {"st": {"end_point": "inside the step"}}
    assert not [p for p in validate(back) if p.severity == "error"]
    # an integer item value is accepted as an extension
    assert not [p for p in validate(back, overrides={"st.end_point": 2}) if p.severity == "error"]


@pytest.mark.parametrize("value, words", [
    ("inside a step", "'inside a step' is not an item of EndPoint: 'step end' (1), "
                      "'inside the step' (2) (did you mean 'inside the step'?)"),
    (7, "7 is not an item of EndPoint"),
    (1.5, "1.5 does not fit type Enumeration"),
])
def test_a_wrong_enumeration_value_is_named_with_the_items(status_fmu, value, words):
    system = System({"st": status_fmu}, parameters={"st": {"end_point": value}})
    errors = [p.message for p in validate(system) if p.severity == "error"]
    assert len(errors) == 1 and words in errors[0], errors


def test_a_constant_is_refused_for_what_it_is(status_fmu):
    errors = [p.message for p in validate(System({"st": status_fmu}, parameters={"st": {"limit": 2.0}}))
              if p.severity == "error"]
    assert errors == ["start value for st.limit: a constant (variability constant) cannot be set"]


def test_a_binding_prefix_is_prepended_to_the_parameter_names(status_fmu, tmp_path):
    """SSP 1.0 ParameterBinding ``prefix``: ``end_`` + ``at`` names the variable end_at."""
    ssd = tmp_path / "SystemStructure.ssd"
    (tmp_path / "resources").mkdir()
    (tmp_path / "resources" / "StatusFmu.fmu").write_bytes(status_fmu.read_bytes())
    ssd.write_text("""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" name="p" version="1.0">
  <ssd:System name="p">
    <ssd:Elements>
      <ssd:Component name="st" source="resources/StatusFmu.fmu">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding prefix="end_">
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="ends">
                <ssv:Parameters>
                  <ssv:Parameter name="at"><ssv:Real value="0.9"/></ssv:Parameter>
                  <ssv:Parameter name="point"><ssv:Enumeration value="step end"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
</ssd:SystemStructureDescription>
""")
    system = read_ssp(ssd)
    assert system.parameters == {"st": {"end_at": 0.9, "end_point": "step end"}}
    result = Simulation(system, 0.2, 2.0, **QUIET).run()
    assert result.status is RunStatus.ENDED and result.time == 6 * 0.2
