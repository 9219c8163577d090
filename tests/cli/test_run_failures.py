"""Failures are clear, contained and keep computed results (issue 8).

Cases (numbers of the issue): 1 kill, interrupt, FMU exception mid-run; 2 NaN and
infinity; 3 a reference outside the workspace; 5 bad CLI numbers; 7 two runs on one
``--out``; 9 atomic whole-file results. Case 4 (malformed SSP) is tests/master/test_ssp_fuzz.py,
case 6 (Discard/Error/Fatal) tests/master/test_fmi_statuses.py. Where the process
itself is the subject (signals, locks, crashes), the CLI runs in a subprocess.
"""
import json
import math
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puma_cosim.components.kinematics import WorkspaceError, inverse_kinematics, shoulder_radius
from puma_cosim.components.params import DHParams
from puma_cosim.components.trajectory import CircleTrajectoryParams, reference
from puma_cosim import cli
from puma_cosim.study import workspace
from puma_cosim.cli.locking import LockError, OutLock
from puma_cosim.master import RunStatus, Simulation
from puma_cosim.master.recorders import Recorder, read_results
from puma_cosim.master.ssp import Connection, System, write_ssp

CLI = [sys.executable, "-m", "puma_cosim.cli"]
LONG = ["--step", "1e-3", "--stop", "1e5", "--output-interval", "1e-3", "--no-figures"]


@pytest.fixture(autouse=True)
def fmu_cache(scenario_cache, monkeypatch):
    """Scenario runs take their FMUs from this cache, built once per session (conftest)."""
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(scenario_cache))


@pytest.fixture(scope="module")
def chain_ssp(tiny_fmus, tmp_path_factory):
    """src (Counter: y = n^2) -> a1 (Affine: y = u + 1), as an SSP file."""
    system = System({"src": tiny_fmus["Counter"], "a1": tiny_fmus["Affine"]},
                    (Connection("src", "y", "a1", "u"),))
    return write_ssp(system, tmp_path_factory.mktemp("ssp") / "chain.ssp")


@pytest.fixture(scope="module")
def faulty_ssp(tiny_fmus, tmp_path_factory):
    """src (Counter) -> f (Faulty: raises, discards or emits NaN on request)."""
    system = System({"src": tiny_fmus["Counter"], "f": tiny_fmus["Faulty"]},
                    (Connection("src", "y", "f", "u"),))
    return write_ssp(system, tmp_path_factory.mktemp("ssp") / "faulty.ssp")


def start(args, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(CLI + [str(a) for a in args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def wait_for_rows(path: Path, proc: subprocess.Popen, size=20_000, timeout=30.0) -> None:
    """Wait until ``path`` has grown to ``size`` bytes (the run is well under way)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size >= size:
            return
        if proc.poll() is not None:
            pytest.fail(f"the run ended early: {proc.communicate()}")
        time.sleep(0.02)
    proc.kill()
    pytest.fail(f"{path} did not grow: {proc.communicate()}")


def check_rows(path: Path, step=1e-3) -> np.ndarray:
    """The file parses, time strictly increases, and every row is a whole sample."""
    data = read_results(path)
    assert len(data) > 1
    assert np.all(np.diff(data["time"]) > 0)
    n = np.rint(data["time"] / step)
    assert np.array_equal(n, np.arange(len(data)))             # no row lost or repeated
    assert np.array_equal(data["src.y"], n ** 2)                # no garbled row
    return data


def one_line_error(stderr: str, words: str) -> None:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("puma-cosim") and "error: " in lines[0]
    assert words in lines[0], (words, lines[0])
    assert "Traceback" not in stderr


# ------------------------------------------------------------------- 1 kill, interrupt, raise

def test_sigkill_mid_run_leaves_parsable_results(chain_ssp, tmp_path):
    for attempt, size in enumerate((20_000, 120_000)):  # two moments into the run
        out = tmp_path / f"kill{attempt}"
        proc = start(["run", chain_ssp, *LONG, "--out", out])
        wait_for_rows(out / "results.csv", proc, size)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        data = check_rows(out / "results.csv")
        assert data["time"][-1] < 1e5
        assert not (out / "summary.json").exists()  # no summary claims more than the data
        assert not list(out.glob("*.part"))


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_writes_summary_saying_where_the_run_stopped(chain_ssp, tmp_path, signum,
                                                               code):
    out = tmp_path / "out"
    proc = start(["run", chain_ssp, *LONG, "--out", out])
    wait_for_rows(out / "results.csv", proc)
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == code, stderr
    name = signal.Signals(signum).name
    stopping, closing = stderr.splitlines()      # the first at once, the second at the end
    assert stopping == (f"{name}: stopping at the next recorded row and writing the results "
                        "so far (again: stop at once)")
    assert closing.startswith(f"interrupted by {name} at t = ") and "Traceback" not in stderr
    data = check_rows(out / "results.csv")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    # the summary says where: the time and step of the last recorded row
    assert summary["time_reached_s"] == data["time"][-1]
    assert summary["steps"] == len(data) - 1
    assert summary["message"] == (f"interrupted by {name} at t = {data['time'][-1]:.12g} s "
                                  f"after {len(data) - 1} of 100000000 steps")  # 12 digits
    assert not (out / ".lock").exists()


def test_a_second_interrupt_stops_between_recorded_rows_not_inside_an_fmu(chain_ssp, tmp_path):
    """The first SIGINT stops at the next recorded row (100 s of simulated time away, ~2 s
    of wall here); a second one stops at once, where the master is back from the stepping
    loop: the Python slaves, which run in the CLI's interpreter, never see an exception
    (which would be fmi2Fatal), and the run ends as interrupted, with its results."""
    out = tmp_path / "out"
    proc = start(["run", chain_ssp, "--step", "1e-3", "--stop", "1e5", "--output-interval",
                  "100", "--no-figures", "--out", out])
    wait_for_rows(out / "results.csv", proc, size=60)          # rows t = 0 and 100 s
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)                                             # two signals, not one
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    first, second, line = stderr.splitlines()                   # no [FATAL] line, no traceback
    assert first.startswith("SIGINT: stopping at the next recorded row")
    assert second == "SIGINT again: stopping at once (a third ends the process)"
    assert line.startswith("interrupted by SIGINT at t = ") and line.endswith(
        f"; results so far in {out}"), line
    summary = json.loads((out / "summary.json").read_text())
    data = read_results(out / "results.csv")
    assert summary["status"] == "interrupted" and list(data["time"]) == [0.0, 100.0]
    assert 100.0 < summary["time_reached_s"] < 200.0            # before the next row
    assert summary["message"] == (f"interrupted by SIGINT at t = "
                                  f"{summary['time_reached_s']:.12g} s after "
                                  f"{summary['steps']} of 100000000 steps")


def test_a_second_signal_asks_for_a_stop_at_once_and_gives_a_third_the_default_action():
    from puma_cosim.cli.common import StopOnSignal

    class Sim:
        def __init__(self):
            self.stops = []

        def request_stop(self, reason, every=1):
            self.stops.append((reason, every))

    sim, before = Sim(), signal.getsignal(signal.SIGINT)
    with StopOnSignal(sim, interval=1000) as stop:
        assert signal.getsignal(signal.SIGTERM) == stop._handle
        stop._handle(signal.SIGINT, None)                  # at the next recorded row
        assert stop.signum == signal.SIGINT and sim.stops == [("interrupted by SIGINT", 1000)]
        stop._handle(signal.SIGTERM, None)                 # at the end of the block
        assert sim.stops[1:] == [("interrupted by SIGINT", 1)]
        assert signal.getsignal(signal.SIGINT) == signal.getsignal(signal.SIGTERM) \
            == signal.SIG_DFL
    assert signal.getsignal(signal.SIGINT) == before


def test_fmu_exception_mid_run_keeps_results_up_to_the_fault(faulty_ssp, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(CLI + ["run", str(faulty_ssp), "--step", "1e-3", "--stop", "2",
                                 "--set", "f.error_at=0.5", "--output-interval", "1e-3",
                                 "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    assert "exploded at t=0.5" in proc.stderr and "Traceback (most recent" not in proc.stderr
    data = check_rows(out / "results.csv")
    assert data["time"][-1] == 0.5  # the last good point; the step from 0.5 raised
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "fatal" and summary["time_reached_s"] == 0.5


# ------------------------------------------------------------------- 2 NaN and infinity

def test_nan_exchanged_value_stops_naming_instance_variable_and_time(faulty_ssp, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(CLI + ["run", str(faulty_ssp), "--step", "1e-3", "--stop", "2",
                                 "--set", "f.nan_at=0.25", "--output-interval", "1e-3",
                                 "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    assert "non-finite value at t=0.251: f.y = nan" in proc.stderr
    data = check_rows(out / "results.csv")
    assert data["time"][-1] == 0.25 and np.isfinite(data["f.y"]).all()
    assert json.loads((out / "summary.json").read_text())["status"] == "nonfinite"


@pytest.mark.parametrize("value, words", [
    (1e306, "the plant state turned non-finite (derivative d/dt i[1] is inf"),
    (math.inf, "input v[1] is inf"),
    (math.nan, "input v[1] is nan"),
])
def test_plant_state_or_input_turning_non_finite_stops_at_that_step(value, words, tmp_path,
                                                                    project_fmus):
    def blow_up(sim, n, t):
        if n == 5:
            sim.set("plant.v[1]", value)

    rec = Recorder(tmp_path / "results.csv")
    result = Simulation(System({"plant": project_fmus["PumaPlant"]}), 1e-3, 0.02,
                        manipulators=[blow_up], observers=[rec], log=lambda *m: None).run()
    assert result.status is RunStatus.ERROR and result.steps == 5    # no retry can help
    assert result.message.startswith("instance 'plant': fmi2DoStep returned fmi2Error "
                                     "in the step from t=0.005")
    assert words in result.message and "0.005" in result.message.split(words)[1]
    data = read_results(rec.path)
    assert data["time"][-1] == 0.005 and all(np.isfinite(data[n]).all() for n in data.dtype.names)


# ------------------------------------------------------------------- 3 workspace

@pytest.mark.parametrize("sets, words", [
    (["trajectory.radius=0.9"],
     "at t = 0 s: point (0, 0.9, 0.4013) m is 0.973923 m from the shoulder, beyond the reach"),
    (["trajectory.radius=0.1"], "at t = 0 s: point (0, 0.1, 0.4013) m lies within d3"),
    (["trajectory.centre[1]=0.3", "trajectory.radius=0.15"],
     "at t = 1.494 s: point (0.150027, -0.00282727, 0.4013) m is 0.150053 m from the z0 "
     "axis, which equals d3 = 0.15005 m"),
    (["trajectory.radius=0.7798"], "the elbow singularity (arm stretched)"),
    (["trajectory.radius=0.55", "plant.a2=0.2"],  # the plant's DH lengths count
     "beyond the reach a2 + sqrt(a3^2 + d4^2) = 0.632277 m"),
])
def test_reference_outside_the_workspace_is_refused_before_the_run(sets, words, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["run", "paper-a", "--out", str(out)]
    for item in sets:
        args += ["--set", item]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    one_line_error(err, words)
    assert "refused before the run" in err
    assert not out.exists()  # nothing ran, nothing written


def test_workspace_check_can_be_skipped_and_accepts_the_paper_scenarios(tmp_path, capsys):
    assert cli.main(["run", "paper-b", "--stop", "0.002", "--no-figures",
                     "--out", str(tmp_path / "b")]) == 0
    code = cli.main(["run", "paper-a", "--stop", "0.002", "--no-figures", "--no-workspace-check",
                     "--set", "trajectory.radius=0.9", "--out", str(tmp_path / "a")])
    assert code in (0, 1)
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["steps"] >= 1


def test_check_circle_samples_the_component_reference():
    p = CircleTrajectoryParams(radius=0.15, centre=(0.3, 0.0, 0.4013))
    found = workspace.check_circle(p.radius, p.centre, p.rate, DHParams(),
                                   workspace.sample_times(0.0, 2.0, 1e-4))
    assert found.time == pytest.approx(1.494) and "shoulder singularity" in found.message
    assert found.point == pytest.approx(reference(found.time, p)[0], abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(radius=st.floats(0.0, 1.0), cx=st.floats(-0.5, 0.5), cy=st.floats(-0.5, 0.5),
       cz=st.floats(-0.9, 0.9))
def test_check_circle_agrees_with_inverse_kinematics(radius, cx, cy, cz):
    """No violation => IK reaches every sample away from r = 0; an unreachable-kind
    violation => IK refuses that point."""
    dh, p = DHParams(), CircleTrajectoryParams(radius=radius, centre=(cx, cy, cz))
    times = workspace.sample_times(0.0, 2.0, 1e-2)
    found = workspace.check_circle(p.radius, p.centre, p.rate, dh, times)
    if found is None:
        for t in times:
            q = inverse_kinematics(reference(t, p)[0], dh, "right", "up")
            assert abs(shoulder_radius(q, dh)) >= workspace.SHOULDER_MARGIN * 0.999
    elif "no arm pose" in found.message or "beyond the reach" in found.message:
        with pytest.raises(WorkspaceError):
            inverse_kinematics(found.point, dh)


# ------------------------------------------------------------------- 5 CLI numbers

@pytest.mark.parametrize("args, words", [
    (["--step=-1e-3"], "'-1e-3' must be > 0"),
    (["--step", "-0.001"], "'-0.001' must be > 0"),
    (["--step", "0"], "'0' must be > 0"),
    (["--step", "nan"], "'nan' is not a finite number"),
    (["--stop", "nan"], "'nan' is not a finite number"),
    (["--stop", "inf"], "'inf' is not a finite number"),
    (["--stop", "-1"], "stop time -1.0 s is before start time 0.0 s"),
    (["--stop", "-0.00015"], "stop time -0.00015 s is before start time 0.0 s"),
    (["--stop", "0"], "shorter than one step"),
    (["--step", "5"], "the step 5.0 s is longer than the run from 0.0 s to 2.0 s"),
    (["--step", "3e-4", "--stop", "0.001"], "is not a whole number of 0.0003 s steps"),
    (["--controller", "lqr"], "invalid choice: 'lqr'"),
    (["--output-interval", "0"], "'0' must be > 0"),
    (["--output-interval", "1.5e-4"], "--output-interval 0.00015 s is not a whole multiple of "
                                      "the step 0.0001 s (e.g. 0.0001 or 0.0002)"),
    (["--output-variables", "plant.q[1]", "plant.nope"],
     "--output-variables: plant.nope is not an exchanged output of the system"),
    (["--output-file", "../x.csv"], "--output-file '../x.csv': a file name ending in .csv"),
    (["--set", "controller.rate=-5"], "override for controller.rate: -5 is below its minimum 0 "
                                      "(declared by the FMU)"),
    (["--set", "controller.mf_width=0"], "instance 'controller': fmi2ExitInitializationMode "
                                         "returned fmi2Error during initialization: "
                                         "universe half-widths must be finite and > 0, got 0.0"),
    (["--set", "controller.scale_max=5"], "fmi2ExitInitializationMode returned fmi2Error during "
                                          "initialization: scale_max[1] (5.0) must be >= A0 "
                                          "(10.0)"),
    (["--set", "controller.scale_max[3]=5"], "initialization: scale_max[3] (5.0) must be >= A0"),
    (["--set", "plant.substeps=0"], "override for plant.substeps: 0 is below its minimum 1"),
    (["--set", "controller.Ku"], "--set 'controller.Ku': expected instance.variable=value"),
    (["--set", "=3"], "--set '=3': expected instance.variable=value"),
    (["--set", "Ku=3"], "--set 'Ku=3': expected instance.variable=value"),
    (["--set", "controller.Ku="], "--set 'controller.Ku=': expected instance.variable=value"),
    (["--set", "controller.Ku=nan"], "--set 'controller.Ku=nan': the value must be finite"),
    (["--set", "controller.Ku=abc"], "override for controller.Ku: 'abc' does not fit type Real"),
    (["--set", "ctrl.Ku=3"], "unknown instance 'ctrl'"),
    (["--order", "plant,controller", "--algorithm", "gauss-seidel"],
     "must name each instance once"),
])
def test_bad_numbers_and_names_exit_2_with_one_line(args, words, tmp_path, capsys):
    out = tmp_path / "o"
    try:
        code = cli.main(["run", "paper-a", *args, "--out", str(out)])
    except SystemExit as exc:  # argparse
        code = exc.code
    assert code == 2
    one_line_error(capsys.readouterr().err, words)
    assert not out.exists()


@pytest.mark.parametrize("args, words", [
    (["run", "paper-q"], "unknown scenario 'paper-q' (built-in: paper-a, paper-b)"),
    (["run", "paper-a", "--stop", "-1"], "stop time -1.0 s is before start time 0.0 s"),
    (["run", "paper-a", "--step", "x"], "'x' is not a number"),
])
def test_bad_input_in_a_subprocess_is_one_line(args, words, tmp_path):
    proc = subprocess.run(CLI + args + ["--out", str(tmp_path / "o")], capture_output=True,
                          text=True, cwd=tmp_path, timeout=60)
    assert proc.returncode == 2
    one_line_error(proc.stderr, words)


# ------------------------------------------------------------------- 7 one run per --out

def test_second_run_on_the_same_out_is_refused_and_the_first_is_untouched(chain_ssp, tmp_path):
    out = tmp_path / "out"
    first = start(["run", chain_ssp, *LONG, "--out", out])
    wait_for_rows(out / "results.csv", first)
    assert (out / ".lock").read_text().strip() == str(first.pid)
    second = subprocess.run(CLI + ["run", str(chain_ssp), *LONG, "--out", str(out)],
                            capture_output=True, text=True, timeout=60)
    assert second.returncode == 2
    one_line_error(second.stderr, f"{out} is in use by another run (PID {first.pid}; "
                                  f"lock file {out / '.lock'})")
    first.send_signal(signal.SIGINT)
    assert first.wait(timeout=30) == 130
    check_rows(out / "results.csv")  # one run's rows only, never interleaved
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    assert not (out / ".lock").exists()


def test_stale_lock_of_a_dead_process_is_taken_over(chain_ssp, tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "out"
    out.mkdir()
    (out / ".lock").write_text(f"{dead.pid}\n")
    (out / "results.csv").write_text("time,old\n0,1\n")  # a previous run's leftovers
    code = cli.main(["run", str(chain_ssp), "--step", "0.1", "--stop", "1", "--out", str(out)])
    assert code == 0
    assert len(check_rows(out / "results.csv", step=0.1)) == 11
    assert not (out / ".lock").exists()


def test_out_lock_in_process():
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        with OutLock(Path(folder) / "run") as lock:
            assert lock.held and lock.path.read_text() == f"{os.getpid()}\n"
            with pytest.raises(LockError, match=f"in use by another run \\(PID {os.getpid()}"):
                OutLock(lock.folder).acquire()
        assert not lock.path.exists()
        with OutLock(lock.folder):  # free again
            pass


def test_unwritable_out_is_one_line(chain_ssp, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli.main(["run", str(chain_ssp), "--step", "0.1", "--stop", "1",
                     "--out", str(blocker / "sub")]) == 2
    one_line_error(capsys.readouterr().err, f"--out {blocker / 'sub'}: ")


# ------------------------------------------------------------------- 9 whole files

def test_a_finished_run_leaves_no_part_files(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["run", "paper-a", "--stop", "0.01", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"results.csv", "summary.json", "results.units.json", "path_3d.png"} <= names
    assert not [n for n in names if n.endswith(".part") or n == ".lock"]
    # a second run into the same folder first removes what the first one wrote
    (out / "path_3d.png.part").write_bytes(b"half")
    assert cli.main(["run", "paper-a", "--stop", "0.005", "--no-figures", "--out", str(out),
                     "--force"]) == 0      # another configuration: replaced on request
    assert {p.name for p in out.iterdir()} == {"results.csv", "summary.json",
                                                "results.units.json"}
    assert json.loads((out / "summary.json").read_text())["steps"] == 50


def test_a_full_disk_while_recording_is_one_line_and_the_file_ends_at_a_whole_row(
        chain_ssp, small_disk):
    out = small_disk / "out"
    proc = subprocess.run(CLI + ["run", str(chain_ssp), *LONG, "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"puma-cosim: error: cannot write {out / 'results.csv'}: "
                               "No space left on device; it ends at its last whole row, t = ")
    assert "; the run stopped at t = " in lines[0]
    assert (out / "results.csv").read_bytes().endswith(b"\n")
    data = check_rows(out / "results.csv")
    assert f"t = {float(data['time'][-1])!r} s" in lines[0]     # the row it names is the last
    assert not list(out.glob("*.part")) and not (out / ".lock").exists()


# ------------------------------------------------------------------- FMI 2.0 / SSP 1.0 inputs

def test_an_ssp_without_a_step_says_how_to_give_one(chain_ssp, tmp_path, capsys):
    assert cli.main(["run", str(chain_ssp), "--stop", "1", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys.readouterr().err, "no communication step: none given, none in the "
                   "system's default experiment and not every FMU's DefaultExperiment has a "
                   "stepSize (src: none, a1: none); give one with --step H")


def test_an_fmu_without_a_binary_for_this_platform_is_found_by_validate_and_run(
        tiny_fmus, tmp_path, capsys):
    windows_only = tmp_path / "Affine.fmu"
    with zipfile.ZipFile(tiny_fmus["Affine"]) as zin, zipfile.ZipFile(windows_only, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item))
        zout.writestr("binaries/win64/Affine.dll", b"MZ")
    ssp = write_ssp(System({"a": windows_only}), tmp_path / "w.ssp")
    words = ("instance 'a': Affine.fmu has no binaries/linux64/Affine.so for this platform "
             "(it has binaries for win64)")
    assert cli.main(["validate", str(ssp)]) == 2
    assert words in capsys.readouterr().out
    assert cli.main(["run", str(ssp), "--step", "0.1", "--stop", "1",
                     "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys.readouterr().err, words)


@pytest.mark.parametrize("command", [["build"], ["fuzzy-figures"], ["design-pd"],
                                     ["design-fuzzy"], ["compare", "--quick"],
                                     ["run", "paper-a"]])
def test_a_read_only_out_is_one_line_before_any_work(read_only, command):
    proc = subprocess.run(CLI + command + ["--out", str(read_only / "x")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    one_line_error(proc.stderr, f"--out {read_only / 'x'}: Read-only file system")


def test_a_read_only_fmu_cache_is_one_line(read_only, tmp_path):
    proc = subprocess.run(CLI + ["run", "paper-a", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PUMA_COSIM_CACHE": str(read_only / "cache")})
    assert proc.returncode == 2
    one_line_error(proc.stderr, f"cannot write the FMU cache {read_only / 'cache'}: Read-only "
                   "file system; set PUMA_COSIM_CACHE to a writable folder")
