"""FMI 2.0 status rules (issue 8, case 6): Discard, Error and Fatal from a C test FMU.

``tests/fault_fmus/status_fmu.c`` is compiled with gcc and zipped with
``StatusFmu.xml`` into ``StatusFmu.fmu`` by the fixture below. It fails with the status
``fail_status`` (2 Discard, 3 Error, 4 Fatal) in the first doStep from ``t >= fail_at``
(or in fmi2ExitInitializationMode when ``fail_in = 1``), logs why through the logger
callback, and appends the name of every FMI call it receives to ``call_log``. pythonfmu
cannot return fmi2Error, hence C.

What the FMI 2.0 standard allows after each status (section 2.1.3 and the
co-simulation state machine, section 4.2.4), and what the master must therefore do:

* Discard from doStep: the step failed but the instance is usable: ask whether it wants
  to end the simulation (fmi2Terminated; tests/master/test_requested_end.py), terminate,
  free.
* Error: "the simulation cannot be continued with this FMU instance": only
  fmi2FreeInstance (or fmi2Reset) on it; the other instances are terminated and freed.
* Fatal: "the model computations are irreparably corrupted for all FMU instances":
  no further call on any instance, not even fmi2FreeInstance.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from puma_cosim.master import RunStatus, Simulation
from puma_cosim.master.recorders import Recorder, read_results
from puma_cosim.master.ssp import Connection, System, write_ssp

STATUS = {"discard": 2, "error": 3, "fatal": 4}
FMI_NAME = {"discard": "fmi2Discard", "error": "fmi2Error", "fatal": "fmi2Fatal"}
# calls the failing instance may receive after its failed call, per FMI 2.0
AFTER_FAILURE = {"discard": ["fmi2GetBooleanStatus", "fmi2Terminate", "fmi2FreeInstance"],
                 "error": ["fmi2FreeInstance"], "fatal": []}
QUIET = dict(log=lambda *args: None)


def calls(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def after_failure(lines: list[str]) -> list[str]:
    failed = [i for i, line in enumerate(lines) if line.endswith("FAILED")]
    assert len(failed) == 1, lines
    return lines[failed[0] + 1:]


def system(tiny_fmus, status_fmu, tmp_path, status, fail_in=0, fail_at=0.3):
    """src (Counter) -> good (StatusFmu, never fails) -> bad (StatusFmu, fails)."""
    logs = {name: tmp_path / f"{name}.calls" for name in ("good", "bad")}
    return System(
        {"src": tiny_fmus["Counter"], "good": status_fmu, "bad": status_fmu},
        (Connection("src", "y", "good", "u"), Connection("good", "y", "bad", "u")),
        {"good": {"call_log": str(logs["good"])},
         "bad": {"call_log": str(logs["bad"]), "fail_at": fail_at,
                 "fail_status": STATUS[status], "fail_in": fail_in}}), logs


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("status", ["discard", "error", "fatal"])
def test_do_step_failure_follows_the_fmi_rules(tiny_fmus, status_fmu, tmp_path, status,
                                               algorithm):
    sys_, logs = system(tiny_fmus, status_fmu, tmp_path, status)
    rec = Recorder(tmp_path / "results.csv")
    logged = []
    result = Simulation(sys_, 0.1, 1.0, algorithm=algorithm, observers=[rec],
                        log=lambda *m: logged.append(m)).run()
    assert result.status is RunStatus(status)
    assert (result.time, result.steps) == (0.30000000000000004, 3)  # last good point
    # the user sees the instance, the call, the status, the time and the FMU's message
    for words in ("instance 'bad'", "fmi2DoStep", FMI_NAME[status],
                  "t=0.30000000000000004", "status_fmu: fmi2DoStep fails on purpose at t=0.3"):
        assert words in result.message, (words, result.message)
    assert any(m[0] == "bad" and "fails on purpose" in m[3] for m in logged)
    # the failing instance received only what the standard allows after the failure
    assert after_failure(calls(logs["bad"])) == AFTER_FAILURE[status]
    # the healthy instance: no step after the failure; terminated and freed unless Fatal
    good = calls(logs["good"])
    assert good.count("fmi2DoStep") == 4  # t_0..t_3; it steps before bad in both algorithms
    tail = good[good.index("fmi2DoStep") :]
    if status == "fatal":
        assert "fmi2Terminate" not in tail and "fmi2FreeInstance" not in tail
    else:
        assert tail[-2:] == ["fmi2Terminate", "fmi2FreeInstance"]
    # rows up to the last good time, none after
    assert list(read_results(rec.path)["time"]) == [0.0, 0.1, 0.2, 0.30000000000000004]


def test_error_in_exit_initialization_mode(tiny_fmus, status_fmu, tmp_path):
    sys_, logs = system(tiny_fmus, status_fmu, tmp_path, "error", fail_in=1)
    result = Simulation(sys_, 0.1, 1.0, **QUIET).run()
    assert result.status is RunStatus.ERROR and result.steps == 0
    assert "instance 'bad': fmi2ExitInitializationMode returned fmi2Error" in result.message
    assert "during initialization" in result.message
    assert "fails on purpose" in result.message
    assert after_failure(calls(logs["bad"])) == ["fmi2FreeInstance"]
    # 'good' left initialization mode before 'bad' failed: it may be terminated
    assert calls(logs["good"])[-2:] == ["fmi2Terminate", "fmi2FreeInstance"]


@pytest.mark.parametrize("status", ["discard", "error", "fatal"])
def test_cli_shows_the_fmu_message_and_keeps_results(tiny_fmus, status_fmu, tmp_path, status):
    sys_, logs = system(tiny_fmus, status_fmu, tmp_path, status)
    path = write_ssp(sys_, tmp_path / "status.ssp")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "puma_cosim.cli", "run", str(path), "--step", "0.1",
                           "--stop", "1", "--output-interval", "0.1", "--no-figures",
                           "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "status_fmu: fmi2DoStep fails on purpose at t=0.3" in proc.stderr
    assert f"({status})" in proc.stderr and "instance 'bad'" in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == status and summary["time_reached_s"] == 0.30000000000000004
    assert "fails on purpose" in summary["message"]
    assert list(read_results(out / "results.csv")["time"])[-1] == 0.30000000000000004
    assert not (out / ".lock").exists()
