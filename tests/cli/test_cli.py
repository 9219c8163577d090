"""The command line end to end: build, run, validate; bad input gives one line and exit 2."""

import json
import os
import signal
import subprocess
import sys
import time
import zipfile

import pytest

from puma_cosim import cli
from puma_cosim.master.recorders import read_results
from puma_cosim.study.metrics import significant

FIGURES = {"path_3d.png", "task_error.png", "scaling_joint1.png", "scaling_joint2.png",
           "scaling_joint3.png", "voltages.png"}


@pytest.fixture(scope="module")
def built(tmp_path_factory, project_fmus):
    """``puma-cosim build`` output: the four FMUs and paper-a.ssp, paper-b.ssp."""
    out = tmp_path_factory.mktemp("build")
    assert cli.main(["build", "--out", str(out)]) == 0
    return out


@pytest.fixture(autouse=True)
def fmu_cache(scenario_cache, monkeypatch):
    """Scenario runs take their FMUs from a cache; point it at a per-session folder."""
    monkeypatch.setenv("PUMA_COSIM_CACHE", str(scenario_cache))


def test_build_writes_fmus_and_scenario_ssp_files(built):
    names = {p.name for p in built.iterdir()}
    assert {"PumaPlant.fmu", "FuzzyController.fmu", "PDController.fmu",
            "CircleTrajectory.fmu", "paper-a.ssp", "paper-b.ssp"} <= names
    with zipfile.ZipFile(built / "paper-b.ssp") as ssp:
        assert {"SystemStructure.ssd", "resources/PumaPlant.fmu"} <= set(ssp.namelist())
        ssd = ssp.read("SystemStructure.ssd").decode()
    assert "dist_amplitude" in ssd and "q_start[1]" in ssd


@pytest.mark.parametrize("controller", ["fuzzy", "fuzzy-fixed", "pd"])
def test_run_scenario_writes_results_summary_and_figures(tmp_path, controller, capsys):
    out = tmp_path / "run"
    code = cli.main(["run", "paper-b", "--controller", controller, "--stop", "0.02",
                     "--step", "4e-4", "--output-interval", "4e-4", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["steps"] == 50
    assert summary["controller"] == controller and summary["algorithm"] == "jacobi"
    assert 0 < summary["steady_state_max_error_m"] <= summary["max_error_m"]
    expected = FIGURES if controller != "pd" else FIGURES - {f"scaling_joint{k}.png"
                                                             for k in (1, 2, 3)}
    assert set(summary["figures"]) == expected
    assert all((out / name).stat().st_size > 1000 for name in expected)
    data = read_results(out / "results.csv")
    assert data.dtype.names[0] == "time" and "plant.pos[1]" in data.dtype.names
    assert data["time"][-1] == pytest.approx(0.02, abs=1e-15) and len(data) == 51
    assert "paper-b: 50 steps" in capsys.readouterr().out


def test_run_ssp_file_with_gauss_seidel_order_and_set(built, tmp_path):
    out = tmp_path / "gs"
    code = cli.main(["run", str(built / "paper-a.ssp"), "--algorithm", "gauss-seidel",
                     "--order", "trajectory,plant,controller", "--stop", "0.02",
                     "--step", "1e-3", "--set", "controller.Ku=4", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["order"] == ["trajectory", "plant", "controller"]
    assert summary["overrides"] == {"controller.Ku": 4}


def test_validate_reports_and_exit_codes(built, tmp_path, capsys):
    assert cli.main(["validate", str(built / "paper-a.ssp")]) == 0
    assert "0 error(s)" in capsys.readouterr().out
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(built / "paper-a.ssp") as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(b'endConnector="v[1]"', b'endConnector="volt[1]"')
            dst.writestr(item, data)
    assert cli.main(["validate", str(broken)]) == 2
    assert "volt[1]" in capsys.readouterr().out


@pytest.mark.parametrize("args, words", [
    (["run", "paper-z"], "unknown scenario 'paper-z'"),
    (["run", "missing.ssp"], "missing.ssp: no such file"),
    (["run", "paper-a", "--step", "0"], "must be > 0"),
    (["run", "paper-a", "--step", "nan"], "not a finite number"),
    (["run", "paper-a", "--stop", "abc"], "not a number"),
    (["run", "paper-a", "--step", "3"], "longer than the run"),
    (["run", "paper-a", "--set", "controller.Ku"], "expected instance.variable=value"),
    (["run", "paper-a", "--set", "controller.Kuu=3"], "Kuu"),
    (["run", "paper-a", "--controller", "lqr"], "invalid choice: 'lqr'"),
    (["run", "paper-a", "--algorithm", "gs"], "invalid choice: 'gs'"),
])
def test_bad_input_is_one_line_and_exit_2(args, words, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "puma_cosim.cli", *args, "--out",
                           str(tmp_path / "o")] if args[0] == "run" and "--out" not in args
                          else [sys.executable, "-m", "puma_cosim.cli", *args],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert words in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len([line for line in proc.stderr.splitlines() if "error" in line]) == 1


def test_not_a_zip_is_reported_in_one_line(tmp_path, capsys):
    fake = tmp_path / "fake.ssp"
    fake.write_text("not a zip")
    assert cli.main(["run", str(fake), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "fake.ssp" in err and len(err.strip().splitlines()) == 1


def test_help_names_every_command_and_the_exit_codes():
    text = cli.make_parser().format_help()
    for word in ("build", "run", "validate", "fuzzy-figures", "exit codes", "130"):
        assert word in text


def test_metrics_come_from_every_step_whatever_is_recorded(tmp_path, capsys):
    summaries = []
    for interval in ("1e-4", "7e-4", "3"):
        out = tmp_path / f"every-{interval}"
        assert cli.main(["run", "paper-a", "--stop", "0.05", "--output-interval", interval,
                         "--no-figures", "--out", str(out)]) == 0
        summaries.append(json.loads((out / "summary.json").read_text()))
    keys = ("rms_error_m", "max_error_m", "steady_state_max_error_m", "voltage_step_rms_V",
            "voltage_verdict", "electric_energy_J", "steady_state_window_s", "steps_seen")
    for s in summaries[1:]:     # the same steps; sums split into other blocks round alike
        for k in keys:
            assert s[k] == (pytest.approx(summaries[0][k], rel=1e-12)
                            if isinstance(s[k], (float, list)) else summaries[0][k]), k
    assert summaries[0]["steps_seen"] == 501
    assert summaries[0]["steady_state_window_s"] == [0.025, 0.05]   # a short run's half
    assert summaries[0]["metrics_from"] == "every communication step"
    out = capsys.readouterr().out
    assert "voltages: " in out
    last = summaries[-1]            # significant digits, however small (item: 0.000 mm)
    assert (f"task-space error rms {significant(last['rms_error_m'] * 1e3)} mm, steady state "
            f"max {significant(last['steady_state_max_error_m'] * 1e3)} mm") in out


def test_a_chattering_set_is_labelled_where_it_is_chosen(tmp_path, capsys):
    out = tmp_path / "tuned"
    assert cli.main(["run", "paper-a", "--variant", "tuned", "--stop", "0.01",
                     "--no-figures", "--out", str(out)]) == 0
    assert "'tuned' drives the voltages into a limit cycle" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["variant"] == "tuned" and summary["variant_chatters"]
    help_text = " ".join(subprocess.run([sys.executable, "-m", "puma_cosim.cli", "run", "--help"],
                                        capture_output=True, text=True).stdout.split())
    assert "tuned (chattering at every step" in help_text and "calm (default)" in help_text


# ------------------------------------------------------------------- everyday use
def test_version_and_debug_after_the_command(tmp_path, capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.startswith("puma-cosim ")
    with pytest.raises(Exception, match="shorter than one step"):   # --debug: the traceback
        cli.main(["run", "paper-a", "--stop", "0", "--debug", "--out", str(tmp_path / "o")])


@pytest.mark.parametrize("args, words", [
    (["--order", "plant,controller,trajectory"],
     "--order applies to --algorithm gauss-seidel; it is ignored under jacobi"),
    (["--controller", "pd", "--variant", "extended"],
     "--variant sets the fuzzy controllers' parameters; it is ignored with --controller pd"),
    (["--set", "controller.pos[1]=0.1"],
     "override for controller.pos[1]: a connected input; plant.pos[1] sets it at "
     "initialization, so this value has no effect"),
])
def test_what_has_no_effect_is_said(args, words, tmp_path, capsys):
    assert cli.main(["run", "paper-a", "--stop", "0.002", "--no-figures", *args,
                     "--out", str(tmp_path / "o")]) == 0
    assert words in capsys.readouterr().err


def test_default_folders_are_named_by_what_differs(built, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    ssp = str(built / "paper-a.ssp")
    runs = {(): "paper-a-t0.002",
            ("--algorithm", "gauss-seidel", "--step", "1e-3"): "paper-a-gs-h0.001-t0.002",
            ("--controller", "pd"): "paper-a-pd-t0.002",
            ("--variant", "extended"): "paper-a-extended-t0.002",
            (ssp, "--algorithm", "gauss-seidel", "--step", "1e-3"):
                "paper-a.ssp-gs-h0.001-t0.002"}       # a file is not its namesake scenario
    for args, folder in runs.items():
        system = [] if args[:1] == (ssp,) else ["paper-a"]
        assert cli.main(["run", *system, "--stop", "0.002", "--no-figures", *args]) == 0
        assert (tmp_path / "results" / folder / "summary.json").is_file(), folder
    summary = json.loads((tmp_path / "results" / runs[(ssp, "--algorithm", "gauss-seidel",
                                                       "--step", "1e-3")] / "summary.json"
                          ).read_text())
    assert summary["system"] == str((built / "paper-a.ssp").resolve())
    ignored = (("--order", "plant,controller,trajectory"),        # ignored under Jacobi
               ("--controller", "pd", "--variant", "extended"))   # ignored with pd
    for args, folder in zip(ignored, ("paper-a-t0.002", "paper-a-pd-t0.002")):
        assert cli.main(["run", "paper-a", "--stop", "0.002", "--no-figures", *args]) == 0
    assert cli.main(["run", "paper-a", "--stop", "0.002", "--no-figures",
                     "--set", "controller.rate=20"]) == 0
    hashed = [p.name for p in (tmp_path / "results").iterdir()
              if p.name.startswith("paper-a-t0.002-")]
    assert len(hashed) == 1 and len(hashed[0]) == len("paper-a-t0.002-") + 6
    assert len(list((tmp_path / "results").iterdir())) == 6      # nothing shared a folder


def test_a_file_and_a_scenario_of_one_name_say_so_without_none(built, tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["run", str(built / "paper-a.ssp"), "--stop", "0.002", "--no-figures",
                     "--out", str(out)]) == 0
    capsys.readouterr()
    assert cli.main(["run", "paper-a", "--stop", "0.002", "--no-figures",
                     "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert (f"(system: '{(built / 'paper-a.ssp').resolve()}' instead of 'paper-a', "
            "controller: none instead of 'fuzzy', variant: none instead of 'calm')") in err
    assert "None" not in err


def test_the_build_of_the_fmus_is_said_and_so_is_a_ctrl_c_during_it(tmp_path):
    """A fresh cache: one line says the FMUs are being built; a Ctrl-C then says it
    interrupted that (exit 130); nothing is left in the cache but what it was."""
    env = {**os.environ, "PUMA_COSIM_CACHE": str(tmp_path / "cache")}
    proc = subprocess.Popen([sys.executable, "-m", "puma_cosim.cli", "run", "paper-a",
                             "--out", str(tmp_path / "o")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    first = proc.stderr.readline()
    time.sleep(1.0)                                   # well into the build
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=60)
    assert first.startswith(f"puma-cosim: building the FMUs into {tmp_path / 'cache'}/fmus-")
    assert first.endswith(" (once for these sources, about 30 s)\n")
    assert proc.returncode == 130, rest
    assert rest == ("puma-cosim: interrupted by SIGINT while building the FMUs; nothing was "
                    "kept, the next run builds them again\n")
    assert not [p for p in (tmp_path / "cache").iterdir() if p.name.startswith("fmus-")]
    assert not (tmp_path / "o").exists()


def test_cached_fmus_are_not_announced(tmp_path, capsys):
    assert cli.main(["run", "paper-a", "--stop", "0.002", "--no-figures",
                     "--out", str(tmp_path / "o")]) == 0
    assert "building the FMUs" not in capsys.readouterr().err


def test_the_gauss_seidel_cycle_is_one_info_line(tmp_path, capsys):
    assert cli.main(["run", "paper-a", "--algorithm", "gauss-seidel", "--stop", "0.002",
                     "--no-figures", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == ["[INFO] master: gauss-seidel: plant, controller form a feedback cycle; the "
                   "order trajectory, plant, controller breaks it at 'plant': "
                   "controller.v[1..3] -> plant.v[1..3] hold the source's value of t_n"]


def test_collapse_elements_only_joins_consecutive_element_runs():
    from puma_cosim.cli.common import collapse_elements

    assert collapse_elements("x: a.v[1] -> b.u[1]; a.v[2] -> b.u[2] hold") == \
        "x: a.v[1..2] -> b.u[1..2] hold"
    for text in ("a.v[1] -> b.u[1]; a.v[3] -> b.u[3]", "a.v[1] -> b.u[2]; a.v[2] -> b.u[3]",
                 "a.v[1] -> b.u[1]", "a.x -> b.y; c.x -> d.y"):
        assert collapse_elements(text) == text


@pytest.mark.parametrize("command", [["run", "paper-a"], ["design-pd"], ["design-fuzzy"],
                                     ["fuzzy-figures"], ["compare", "--quick"],
                                     ["sweep", "paper-a", "--grid", "controller.rate=1,2"]])
def test_an_out_that_is_a_file_is_said_so(command, tmp_path, capsys):
    blocker = tmp_path / "README.md"
    blocker.write_text("")
    assert cli.main([*command, "--out", str(blocker)]) == 2
    assert capsys.readouterr().err == (f"puma-cosim: error: --out {blocker}: is a file, not a "
                                       "folder\n")


def test_a_single_fmu_is_pointed_to_fmpy(built, capsys):
    assert cli.main(["run", str(built / "PumaPlant.fmu")]) == 2
    assert capsys.readouterr().err == (
        f"puma-cosim: error: {built / 'PumaPlant.fmu'} is a single FMU: run takes a system (a "
        "scenario or an .ssp file); run an FMU alone in fmpy (fmpy.simulate_fmu, "
        "docs/user-guide.md)\n")


def test_every_out_has_help_and_compare_names_its_controllers_as_run_does():
    from puma_cosim.study import compare, scenarios

    parser = cli.make_parser()
    commands = parser._subparsers._group_actions[0].choices
    for name, command in commands.items():
        out = [a for a in command._actions if "--out" in a.option_strings]
        assert not out or out[0].help, name
    keys = [v.key for v in compare.VARIANTS]
    run_words = {"fuzzy", *scenarios.CONTROLLERS, *scenarios.VARIANTS}
    assert set(keys) <= run_words
    text = " ".join(commands["compare"].format_help().split())
    assert f"only {', '.join(compare.QUICK_VARIANTS)}," in text
    assert ", ".join(keys) in text


def test_another_configurations_results_are_refused_without_force(tmp_path, capsys):
    out = tmp_path / "o"
    base = ["run", "paper-a", "--stop", "0.002", "--no-figures", "--out", str(out)]
    assert cli.main(base) == 0
    first = (out / "results.csv").read_bytes()
    assert cli.main(base) == 0                                     # a rerun replaces its own
    capsys.readouterr()
    assert cli.main(base + ["--set", "controller.rate=20"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (f"puma-cosim: error: --out {out} holds the results of another "
                           "configuration (overrides: {} instead of {'controller.rate': 20}); "
                           "choose another --out, or --force to replace them")
    assert (out / "results.csv").read_bytes() == first
    assert cli.main(base + ["--set", "controller.rate=20", "--force"]) == 0
    assert json.loads((out / "summary.json").read_text())["overrides"] == {
        "controller.rate": 20}


def test_fmpy_like_recording_options(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["run", "paper-a", "--stop", "0.01", "--output-interval", "0.002",
                     "--output-variables", "plant.q[1]", "controller.v[1]",
                     "--output-file", "a.csv", "--out", str(out)]) == 0
    data = read_results(out / "a.csv")
    assert data.dtype.names == ("time", "plant.q[1]", "controller.v[1]")
    assert list(data["time"]) == pytest.approx([0, 0.002, 0.004, 0.006, 0.008, 0.01])
    assert (out / "a.units.json").is_file() and not (out / "results.csv").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["results"] == "a.csv" and summary["output_interval_s"] == 0.002
    assert summary["output_interval_steps"] == 20 and "output_interval" not in summary
    assert not summary.get("figures")          # the recorded columns make none
    assert f"results: {out / 'a.csv'}" in capsys.readouterr().out


def test_the_closing_line_names_the_figures_and_they_say_what_ran(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["run", "paper-b", "--controller", "fuzzy-fixed", "--stop", "0.02",
                     "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"figures: {out / 'path_3d.png'}, {out / 'task_error.png'}" in text


def test_a_run_off_a_terminal_prints_progress_lines(tmp_path):
    from puma_cosim.cli.common import Progress

    class Pipe:
        def __init__(self):
            self.text = ""

        def isatty(self):
            return False

        def write(self, text):
            self.text += text

        def flush(self):
            pass

    pipe = Pipe()
    progress = Progress(1000, "paper-a", 2.0, stream=pipe)
    progress.next_draw = 0.0                    # as 5 s into the run
    progress.observe(None, 500, 1.0000000000000002)
    assert pipe.text.startswith("paper-a: t = 1 s of 2 s (50.0 %), ") and pipe.text.endswith("\n")


def test_design_pd_prints_no_library_warning(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "puma_cosim.cli", "design-pd", "--no-figures",
                           "--out", str(tmp_path / "pd")], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0 and "Warning" not in proc.stderr, proc.stderr
    assert "A negative continuous gain margin is a lower limit" in proc.stdout
